"""A trained run on people built from another phenotype seed: never seen, not even among the default ten.

    .venv/bin/pip install -e ".[participants]"      # Anny, for `dirigent sim build-participants`
    .venv/bin/python benchmarks/new_person.py --run outputs/demo/run --seed 7 --count 2

Builds `--count` people with `dirigent sim build-participants --seed SEED` (body shape, colours, stance and
imitation habits all drawn from that seed), records them imitating NICOL with the run's recording settings
(`--recordings` x `--seconds` at `--camera-fps`, `--resolution` px, `--shadows`), predicts every frame with
`Imitator.from_pretrained(RUN)` (what a user runs, one frame at a time) and compares the end-effector error
per axis with the mean-pose reference (the run's training frames' mean end-effector positions). Writes
OUT/new_person.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=Path("outputs/demo/run"))
    ap.add_argument("--out", type=Path, default=Path("outputs/new_person"))
    ap.add_argument("--seed", type=int, default=7, help="phenotype seed of the new people (0: the defaults)")
    ap.add_argument("--count", type=int, default=2)
    ap.add_argument("--recordings", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--camera-fps", type=float, default=15.0, help="camera rate (Hz)")
    ap.add_argument("--resolution", type=int, default=128, help="camera image size (px)")
    ap.add_argument(
        "--shadows",
        choices=("true", "false"),
        default=None,
        help="render shadows (default: as in the run's data)",
    )
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/new_person/")
    args = ap.parse_args(argv)

    import torch

    from dirigent.cli import main as cli
    from dirigent.data import load_meta
    from dirigent.inference import Imitator
    from dirigent.training.config import load_train_config
    from dirigent.training.loop import SPLIT_FILE
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import read_json, write_json_atomic

    people, data = args.out / "participants", args.out / "data"
    run_cfg = load_train_config(args.run)
    if args.shadows is None:  # a run trained on shadowed frames is scored on shadowed frames
        rec = Path(run_cfg.data) / "meta" / "sim_record.json"
        args.shadows = str(bool(rec.exists() and read_json(rec).get("shadows", False))).lower()
    if not any(people.glob("*.npz")):
        rc = cli(["sim", "build-participants", "--out", str(people), "--count", str(args.count),
                  "--seed", str(args.seed), "--prefix", f"newperson-s{args.seed}"])  # fmt: skip
        if rc:
            return rc
    rc = cli(["sim", "record", "--out", str(data), "--participants", str(args.count), "--participants-dir",
              str(people), "--recordings", str(args.recordings), "--seconds", str(args.seconds),
              "--camera-fps", str(args.camera_fps), "--resolution", str(args.resolution),
              "--seed", str(args.seed), "--shadows", args.shadows])  # fmt: skip
    if rc:
        return rc
    meta = load_meta(data)
    imitator = Imitator.from_pretrained(args.run)
    robot = imitator.policy.robot
    t0 = time.perf_counter()
    preds = np.stack([imitator(meta.image(i)) for i in range(meta.n_frames)])
    seconds = time.perf_counter() - t0
    true = np.stack(meta.read_column("action")).astype(np.float32)
    fk = robot.forward_kinematics
    with torch.no_grad():
        p_pred = fk(torch.from_numpy(preds).float()).position.numpy()
        p_true = fk(torch.from_numpy(true)).position.numpy()
    # The mean-pose reference: the run's own training frames' mean end-effector positions.
    train_meta = load_meta(run_cfg.data)
    test = np.asarray(read_json(args.run / SPLIT_FILE)["test_indices"])
    train_idx = np.setdiff1d(np.arange(train_meta.n_frames), test)
    with torch.no_grad():
        train_pos = fk(torch.tensor(np.stack(train_meta.read_column("action"))[train_idx]).float()).position
    mean = train_pos.numpy().mean(axis=0)
    low, high = (t.numpy() for t in robot.limits)
    norm = lambda q: 2 * (q - low) / (high - low) - 1  # noqa: E731
    arm = sorted(i for a in robot.arms for i in robot.arm_joint_indices(a))
    rows = {}
    for person in meta.participants:
        m = meta.frame_participant == person
        ours = np.abs(p_pred[m] - p_true[m]).reshape(-1, 3).mean(0) * 1000
        ref = np.abs(mean - p_true[m]).reshape(-1, 3).mean(0) * 1000
        rows[person] = {
            "frames": int(m.sum()),
            "ours_mm": dict(zip("xyz", ours.round(1).tolist(), strict=True)),
            "mean_pose_mm": dict(zip("xyz", ref.round(1).tolist(), strict=True)),
            "ratio": dict(zip("xyz", (ours / ref).round(2).tolist(), strict=True)),
            "arm_joint_mse": float(((norm(preds[m]) - norm(true[m]))[:, arm] ** 2).mean()),
        }
    result = {
        "run": str(args.run),
        "seed": args.seed,
        "people": rows,
        "frames_per_s": meta.n_frames / seconds,
        "cpu": cpu_info(),
        "date": time.strftime("%Y-%m-%d"),
    }
    write_json_atomic(args.out / "new_person.json", result)
    print(json.dumps(rows, indent=1))
    print(f"{args.out / 'new_person.json'} ({meta.n_frames} frames, {result['frames_per_s']:.1f} frames/s)")
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("new_person", result, command_line(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
