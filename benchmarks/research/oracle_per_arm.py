# Research diagnostic: docs/research/depth.md and docs/research/demo-runs.md (pose-oracle floors per arm).
"""The pose oracles of `dirigent sim difficulty` per arm for one person left out: the mean pose, the MLP on
the exact 2D keypoints alone and the MLP on 2D + depth, each arm's mean absolute end-effector error and mean
signed error (bias) per axis, so that a run's per-arm errors (`benchmarks/research/person_bias.py`) can be
read against
what perfect 2D perception of that person allows.

    .venv/bin/python benchmarks/research/oracle_per_arm.py --data outputs/demo/data --participant
    participant-09

With `--test-data DIR` the oracles train on DATA's people other than `--participant` (what a run trained on
that split saw) and are scored on every person of DIR instead, e.g. the new people that
`benchmarks/new_person.py` records (`--test-data outputs/new_person/data`): the floor for a body from
another phenotype seed. `--test-data` may be given more than once.

With `--extra-train DIR` (repeatable) every frame of DIR joins the oracles' training frames, e.g. the 150
bodies of `benchmarks/pretrain_bodies.py` (`--extra-train outputs/pretrain/data`): what perfect perception
reaches once many bodies were seen. The mean pose stays that of DATA's training people (the demo's reference).

Writes OUT/oracle_per_arm.json and prints it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("outputs/demo/data"))
    ap.add_argument("--participant", default="participant-09", help="the person left out")
    ap.add_argument("--out", type=Path, default=Path("outputs/oracle_per_arm"))
    ap.add_argument("--test-data", type=Path, action="append", default=None,
                    help="score on every person of this dataset (repeatable)")  # fmt: skip
    ap.add_argument("--extra-train", type=Path, action="append", default=[],
                    help="also train the oracles on every frame of this dataset (repeatable)")  # fmt: skip
    args = ap.parse_args(argv)

    from dirigent.data.meta import dataset_robot, load_meta
    from dirigent.sim.difficulty import OracleConfig, load_labels
    from dirigent.utils.device import cpu_info

    robot = dataset_robot(load_meta(args.data))
    labels = load_labels(args.data, robot)
    train = np.flatnonzero(labels.participant != args.participant)
    if len(train) == len(labels.participant) and args.test_data is None:
        names = sorted(set(labels.participant.tolist()))
        ap.error(f"{args.data}: no frames of {args.participant!r}; participants: {names}")
    tests = args.test_data or []
    held = labels if not tests else concat([load_labels(d, robot) for d in tests], [str(d) for d in tests])
    people = [args.participant] if args.test_data is None else sorted(set(held.participant))
    test = np.flatnonzero(np.isin(held.participant, people))
    mean_pose = labels.ee[train].mean(0)
    if args.extra_train:
        sources = [str(args.data)] + [str(d) for d in args.extra_train]
        labels = concat([labels] + [load_labels(d, robot) for d in args.extra_train], sources)
        train = np.flatnonzero(labels.participant != args.participant)
    trained_on = set(labels.participant[train].tolist())
    preds = predict(labels, train, held, test, OracleConfig(), mean_pose)  # each oracle fitted once
    result: dict = {"data": str(args.data), "trained_without": args.participant, "people": {}}
    if args.extra_train:
        result["extra_train"] = [str(d) for d in args.extra_train]
        result["train_people"] = len(trained_on)
    if args.test_data is not None:
        result["test_data"] = [str(d) for d in args.test_data]
    for person in people:
        rows = held.participant[test] == person
        truth = held.ee[test][rows]
        result["people"][person] = {
            "frames": int(rows.sum()),
            **{name: arm_errors(pred[rows] - truth, robot.arms) for name, pred in preds.items()},
        }
        if person in trained_on:  # a seen person: not a floor for a new body
            result["people"][person]["in_training"] = True
    result["cpu"], result["date"] = cpu_info(), time.strftime("%Y-%m-%d")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "oracle_per_arm.json"
    path.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    print(path)
    return 0


def concat(parts: list, sources: list | None = None) -> object:
    """One Labels of several datasets' (participant names must differ between them)."""
    from dirigent.sim.difficulty import Labels

    if len(parts) == 1:
        return parts[0]
    sources = sources or [f"dataset {i}" for i in range(len(parts))]
    names = [set(p.participant.tolist()) for p in parts]
    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            if a & names[j]:
                raise SystemExit(
                    f"{sources[i]} and {sources[j]} share participant names {sorted(a & names[j])[:3]}: "
                    "the oracles could not tell them apart"
                )
    per_frame = [f.name for f in dataclasses.fields(Labels) if f.name not in ("arm_idx", "hand_idx")]
    arrays = {f: np.concatenate([getattr(p, f) for p in parts]) for f in per_frame}
    return Labels(**arrays, arm_idx=parts[0].arm_idx, hand_idx=parts[0].hand_idx)


def predict(labels, train: np.ndarray, held, test: np.ndarray, cfg, mean_pose=None) -> dict[str, np.ndarray]:
    """End-effector positions [N, arms, 3] of `held`'s `test` rows: the mean pose (of `train`, unless given)
    and the two oracles fitted on `train` (2D keypoints; 2D + depth)."""
    from dirigent.sim.difficulty import features, fit_predict

    shape = held.ee[test].shape
    mean_pose = labels.ee[train].mean(0) if mean_pose is None else mean_pose
    preds = {"mean_pose": np.broadcast_to(mean_pose, shape)}
    for depth, name in ((False, "oracle_2d"), (True, "oracle_2d_depth")):
        x, xt = features(labels, train, depth), features(held, test, depth)
        preds[name] = fit_predict(x, labels.ee[train].reshape(len(train), -1), xt, cfg).reshape(shape)
    return preds


def arm_errors(err_m: np.ndarray, arms) -> dict:
    """Per-arm mean absolute error and bias (mm) of signed errors [N, arms, 3] in metres."""
    err = err_m * 1000
    out: dict = {
        arm: {
            "mae_mm": dict(zip("xyz", np.abs(err[:, i]).mean(0).round(1).tolist(), strict=True)),
            "bias_mm": dict(zip("xyz", err[:, i].mean(0).round(1).tolist(), strict=True)),
        }
        for i, arm in enumerate(arms)
    }
    out["both_arms_mae_mm"] = dict(zip("xyz", np.abs(err).mean((0, 1)).round(1).tolist(), strict=True))
    return out


if __name__ == "__main__":
    sys.exit(main())
