"""The pose oracles of `dirigent sim difficulty` per arm for one person left out: the mean pose, the MLP on
the exact 2D keypoints alone and the MLP on 2D + depth, each arm's mean absolute end-effector error and mean
signed error (bias) per axis, so that a run's per-arm errors (`benchmarks/person_bias.py`) can be read against
what perfect 2D perception of that person allows.

    .venv/bin/python benchmarks/oracle_per_arm.py --data outputs/demo/data --participant participant-09

Writes OUT/oracle_per_arm.json and prints it.
"""

from __future__ import annotations

import argparse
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
    args = ap.parse_args(argv)

    from dirigent.data.meta import load_meta
    from dirigent.robots import load_robot
    from dirigent.sim.difficulty import OracleConfig, features, fit_predict, load_labels
    from dirigent.utils.device import cpu_info

    robot = load_robot(load_meta(args.data).robot)
    labels = load_labels(args.data, robot)
    test = np.flatnonzero(labels.participant == args.participant)
    train = np.flatnonzero(labels.participant != args.participant)
    if not len(test):
        ap.error(
            f"{args.data}: no frames of {args.participant!r}; participants: {sorted(set(labels.participant))}"
        )
    cfg = OracleConfig()
    preds = {"mean_pose": np.broadcast_to(labels.ee[train].mean(0), labels.ee[test].shape)}
    for depth, name in ((False, "oracle_2d"), (True, "oracle_2d_depth")):
        x, xt = features(labels, train, depth), features(labels, test, depth)
        flat = fit_predict(x, labels.ee[train].reshape(len(train), -1), xt, cfg)
        preds[name] = flat.reshape(len(test), -1, 3)
    result: dict = {"data": str(args.data), "participant": args.participant, "frames": int(len(test))}
    for name, pred in preds.items():
        err = (pred - labels.ee[test]) * 1000
        result[name] = {
            arm: {
                "mae_mm": dict(zip("xyz", np.abs(err[:, i]).mean(0).round(1).tolist(), strict=True)),
                "bias_mm": dict(zip("xyz", err[:, i].mean(0).round(1).tolist(), strict=True)),
            }
            for i, arm in enumerate(robot.arms)
        }
        result[name]["both_arms_mae_mm"] = dict(
            zip("xyz", np.abs(err).mean((0, 1)).round(1).tolist(), strict=True)
        )
    result["cpu"], result["date"] = cpu_info(), time.strftime("%Y-%m-%d")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "oracle_per_arm.json"
    path.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
