"""A trained run on people built from another phenotype seed: never seen, not even among the default ten.

    .venv/bin/pip install -e ".[participants]"      # Anny, for `dirigent sim build-participants`
    .venv/bin/python benchmarks/new_person.py --run outputs/demo/run --seed 7 --count 2
    .venv/bin/python benchmarks/new_person.py --run nicol-sim --run outputs/demo/run \
        --reference outputs/demo/run --seed SEED --count 2    # several runs on the same people

Builds `--count` people with `dirigent sim build-participants --seed SEED` (body shape, colours, stance and
imitation habits all drawn from that seed), records them imitating NICOL with the run's recording settings
(`--recordings` x `--seconds` at `--camera-fps`, `--resolution` px, `--shadows`), predicts every frame with
`Imitator.from_pretrained(RUN)` (what a user runs, one frame at a time) and compares the end-effector error
per axis with the mean-pose reference (the training frames' mean end-effector positions of `--reference`,
by default of the run itself; a shipped model such as nicol-sim needs one). Writes OUT/new_person.json (one
entry per run when `--run` is given more than once) and prints the table.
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
    ap.add_argument("--run", action="append", default=None, help="run folder or shipped name (repeatable)")
    ap.add_argument(
        "--reference", type=Path, default=None, help="run whose training frames give the mean pose"
    )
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
    runs = args.run or ["outputs/demo/run"]
    reference = args.reference or Path(runs[0])
    if not (reference / SPLIT_FILE).is_file():
        ap.error(
            f"--reference {reference}: not a training run (no {SPLIT_FILE}); name the run of the mean pose"
        )
    ref_cfg = load_train_config(reference)
    if args.shadows is None:  # a run trained on shadowed frames is scored on shadowed frames
        rec = Path(ref_cfg.data) / "meta" / "sim_record.json"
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
    true = np.stack(meta.read_column("action")).astype(np.float32)
    # The mean-pose reference: the reference run's own training frames' mean end-effector positions.
    train_meta = load_meta(ref_cfg.data)
    test = np.asarray(read_json(reference / SPLIT_FILE)["test_indices"])
    train_idx = np.setdiff1d(np.arange(train_meta.n_frames), test)
    results = {}
    for run in runs:
        imitator = Imitator.from_pretrained(run)
        robot = imitator.policy.robot
        t0 = time.perf_counter()
        preds = np.stack([imitator(meta.image(i)) for i in range(meta.n_frames)])
        seconds = time.perf_counter() - t0
        fk = robot.forward_kinematics
        with torch.no_grad():
            p_pred = fk(torch.from_numpy(preds).float()).position.numpy()
            p_true = fk(torch.from_numpy(true)).position.numpy()
            actions = np.stack(train_meta.read_column("action"))[train_idx]
            mean = fk(torch.tensor(actions).float()).position.numpy().mean(axis=0)
        low, high = (t.numpy() for t in robot.limits)

        def norm(q: np.ndarray, low: np.ndarray = low, high: np.ndarray = high) -> np.ndarray:
            return 2 * (q - low) / (high - low) - 1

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
        people_rows = list(rows.values())
        average = {
            key: {a: float(np.mean([r[key][a] for r in people_rows])) for a in "xyz"}
            for key in ("ours_mm", "mean_pose_mm")
        }
        average["ratio"] = {a: average["ours_mm"][a] / average["mean_pose_mm"][a] for a in "xyz"}
        results[str(run)] = {
            "run": str(run),
            "reference": str(reference),
            "seed": args.seed,
            "people": rows,
            "average": average,
            "frames_per_s": meta.n_frames / seconds,
            "cpu": cpu_info(),
            "date": time.strftime("%Y-%m-%d"),
        }
        print(f"{run}: " + json.dumps(rows, indent=1))
        cells = [f"{average['ours_mm'][a]:.0f} mm ({average['ratio'][a]:.2f}x)" for a in "xyz"]
        print("average x / y / z: " + " / ".join(cells))
    result = results[str(runs[0])] if len(runs) == 1 else results
    write_json_atomic(args.out / "new_person.json", result)
    print(f"{args.out / 'new_person.json'} ({meta.n_frames} frames)")
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("new_person", result, command_line(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
