# Research diagnostic: docs/research/depth.md (Where the depth stops; Four more).
"""Can the frames show a new body's arm depth? The person's own elbow and wrist depths (relative to the
shoulders, along the camera's axis) as a run's auxiliary depth head reads them from the pixels, against a
small MLP on the person's exact 2D keypoints and a constant, on held-out frames of the seen people and on
the unseen person.

    .venv/bin/python benchmarks/research/depth_readout.py --run RUN

RUN must be trained with `--model.aux-depth W` (W > 0) on a simulated dataset (its exact keypoint depths
are the targets). This separates perception from imitation: the robot's depth x is the person's hand depth
passed through their imitation error, so if the pixels do not give a new body's own hand depth, no read-out
of x from them can. Writes OUT/depth_readout.json and prints a table (mm: mean absolute error; r:
correlation of read and true depth).

With `--test-data DIR` (repeatable) the unseen people are instead every person of DIR the run did not train on
(e.g. the demo's data or the people of `benchmarks/new_person.py`), so that a run trained on other bodies only
(`--split random` over `benchmarks/pretrain_bodies.py`'s people) can be read on people it never saw.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")

POINTS = ("left_elbow", "right_elbow", "left_wrist", "right_wrist")  # AUX_DEPTH_POINTS' order


def aux_readout(policy, root: Path, idx: np.ndarray, batch_size: int = 64) -> np.ndarray:
    """[N, 4] relative depths (m) of frames `idx` read by the policy's auxiliary head (EMA weights)."""
    import torch

    from dirigent.data import DiriDataset
    from dirigent.models.policy import AUX_DEPTH_SCALE_M
    from dirigent.training.config import dataset_kwargs

    ds = DiriDataset(root, idx, **dataset_kwargs(policy.cfg, training=False))
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=False, num_workers=0)
    out = []
    net = policy.network  # not the bf16 inference copy: the auxiliary head reads float32 features
    with torch.no_grad():
        for batch in loader:
            with policy.autocast():
                feats = net.encode_condition(policy.condition_image(batch))
            out.append(net.predict_aux_depth(feats).float().cpu().numpy())
    return np.concatenate(out) * AUX_DEPTH_SCALE_M


def relative_depth(labels, rows: np.ndarray) -> np.ndarray:
    """[N, 4] true relative depths (m): elbows and wrists minus the shoulders' mean depth."""
    from dirigent.models.policy import AUX_DEPTH_POINTS, SHOULDERS

    d = labels.depth[rows]
    return d[:, list(AUX_DEPTH_POINTS)] - d[:, list(SHOULDERS)].mean(1, keepdims=True)


def scores(pred: np.ndarray, true: np.ndarray) -> dict:
    """Per point: mean absolute error (mm) and correlation; and their means."""
    mae = np.abs(pred - true).mean(0) * 1000
    r = [float(np.corrcoef(pred[:, k], true[:, k])[0, 1]) if pred[:, k].std() > 0 else 0.0 for k in range(4)]
    return {
        "mae_mm": dict(zip(POINTS, mae.round(1).tolist(), strict=True)),
        "r": dict(zip(POINTS, np.round(r, 2).tolist(), strict=True)),
        "mean_mae_mm": round(float(mae.mean()), 1),
        "mean_r": round(float(np.mean(r)), 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=Path("outputs/demo/run"))
    ap.add_argument("--participant", default=None, help="the unseen person (default: the split's)")
    ap.add_argument("--frames", type=int, default=600, help="frames per group at most (evenly spaced)")
    ap.add_argument("--out", type=Path, default=None, help="default: RUN")
    ap.add_argument("--test-data", type=Path, action="append", default=None,
                    help="read every person of this dataset as unseen (repeatable)")  # fmt: skip
    args = ap.parse_args(argv)

    from dirigent.data import load_meta, make_split
    from dirigent.inference import Imitator
    from dirigent.sim.difficulty import OracleConfig, features, fit_predict, load_labels
    from dirigent.training.config import load_train_config
    from dirigent.training.loop import evenly_spaced
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    cfg = load_train_config(args.run)
    policy = Imitator.from_pretrained(args.run).policy
    if getattr(policy.cfg, "aux_depth", 0.0) <= 0:
        print(f"depth_readout: {args.run} has no auxiliary depth head; train with --model.aux-depth 1",
              file=sys.stderr)  # fmt: skip
        return 2
    meta = load_meta(cfg.data)
    labels = load_labels(meta.root, policy.robot)
    train, test = make_split(meta, cfg.split, cfg.seed)
    seen = set(meta.frame_participant[train])
    # (name, labels, dataset root, rows): the seen people's held-out frames, then the unseen people
    groups: list[tuple[str, object, Path, np.ndarray]] = []
    if args.test_data is None:
        person = args.participant or next((p for p in meta.participants if p not in seen), None)
        if person is None:
            print(f"depth_readout: every person of {meta.root} is in the run's training frames; give "
                  "--participant or --test-data", file=sys.stderr)  # fmt: skip
            return 2
        groups.append(
            ("seen people (held-out frames)", labels, meta.root, test[meta.frame_participant[test] != person])
        )
        groups.append(
            (f"unseen ({person})", labels, meta.root, np.flatnonzero(meta.frame_participant == person))
        )
    else:
        held = test[np.isin(meta.frame_participant[test], sorted(seen))]
        groups.append(("seen people (held-out frames)", labels, meta.root, held))
        for d in args.test_data:
            other = load_labels(d, policy.robot)
            for p in sorted(set(other.participant.tolist())):
                if p in seen:
                    print(
                        f"depth_readout: {d}: skipping {p}, who is in the run's training frames",
                        file=sys.stderr,
                    )
                    continue
                groups.append((f"unseen ({p})", other, Path(d), np.flatnonzero(other.participant == p)))
    groups = [(k, lab, root, evenly_spaced(v, args.frames)) for k, lab, root, v in groups if len(v)]
    y_train = relative_depth(labels, train)
    every = np.concatenate([features(lab, idx, False) for _, lab, _, idx in groups])
    mlp = fit_predict(features(labels, train, False), y_train, every, OracleConfig())  # fitted once for all
    result: dict = {}
    start = 0
    for name, lab, root, idx in groups:
        true, pred_2d = relative_depth(lab, idx), mlp[start : start + len(idx)]
        start += len(idx)
        result[name] = {
            "frames": int(len(idx)),
            "true_sd_mm": dict(zip(POINTS, (true.std(0) * 1000).round(1).tolist(), strict=True)),
            "image network (aux head)": scores(aux_readout(policy, root, idx), true),
            "MLP on exact 2D keypoints": scores(pred_2d, true),
            "constant (training mean)": scores(np.broadcast_to(y_train.mean(0), true.shape), true),
        }
    print("| frames | read by | mean abs. error (mm) | r | " + " | ".join(POINTS) + " |")
    print("| --- | --- | --- | --- | " + " | ".join("---" for _ in POINTS) + " |")
    for name, g in result.items():
        for how in ("image network (aux head)", "MLP on exact 2D keypoints", "constant (training mean)"):
            s = g[how]
            cells = " | ".join(f"{s['mae_mm'][p]:.0f}" for p in POINTS)
            print(f"| {name} | {how} | {s['mean_mae_mm']:.1f} | {s['mean_r']:.2f} | {cells} |")
    out = args.out or args.run
    unseen = [k[len("unseen (") : -1] for k in result if k.startswith("unseen (")]
    doc = {"run": str(args.run), "data": str(meta.root), "unseen": unseen, "groups": result,
           "cpu": cpu_info(), "date": time.strftime("%Y-%m-%d")}  # fmt: skip
    write_json_atomic(out / "depth_readout.json", doc)
    print(f"{out / 'depth_readout.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
