# Research diagnostic: docs/reference/simulator.md (Simulated EMIL recordings: NICO's motion range).
"""NICO's motion range in simulated EMIL recordings against the paper's (21.89 / 31.29 / 25.64 cm in x, y, z).

    .venv/bin/python benchmarks/research/emil_range.py [--recordings 30 --seconds 16]

Simulates (without rendering) the recordings `dirigent sim record --robot nico` writes at these settings,
computes the tool-centre point by FK from the recorded joint values and prints max - min per axis.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", type=int, default=30, help="per task")
    ap.add_argument("--seconds", type=float, default=16.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from dirigent.robots import load_robot
    from dirigent.sim.emil import PAPER_RANGE_CM, TASKS, simulate_emil
    from dirigent.sim.recording import StreamConfig, recording_seed

    robot = load_robot("nico")
    points = []
    for task in TASKS:
        for r in range(args.recordings):
            seed = recording_seed(args.seed, TASKS.index(task), r)
            rec = simulate_emil(robot, task, seed, args.seconds, StreamConfig(camera_fps=30.0))
            q = torch.from_numpy(rec.joint_values.astype(np.float32))
            with torch.no_grad():
                points.append(robot.forward_kinematics(q).position[:, 0].numpy())
    p = np.concatenate(points)
    ours = {a: float(100 * np.ptp(p[:, i])) for i, a in enumerate("xyz")}
    result = {
        "recordings_per_task": args.recordings,
        "seconds": args.seconds,
        "samples": int(len(p)),
        "range_cm": ours,
        "paper_cm": PAPER_RANGE_CM,
        "ratio": {a: ours[a] / PAPER_RANGE_CM[a] for a in ours},
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    for a in "xyz":
        print(
            f"{a}: {ours[a]:6.2f} cm (paper {PAPER_RANGE_CM[a]:.2f}, ratio {ours[a] / PAPER_RANGE_CM[a]:.3f})"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
