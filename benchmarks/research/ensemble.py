# Research diagnostic: docs/research/depth.md (Four ideas for the unseen person's depth axis).
"""Is a run's error on an unseen person variance (what averaging removes) or shared by every run? Per run,
the end-effector error per axis on every frame of the person, with the mirror test-time average (the frame
and its mirror image, the second prediction mirrored back: `training.augment.mirror_actions`), and the error
of the mean of all runs' predictions (an ensemble of independently trained runs).

    .venv/bin/python benchmarks/research/ensemble.py --runs outputs/demo/run outputs/demo_cpu_zen1/run

Each run's `checkpoints/last` model (its EMA weights where it has them: what `dirigent eval` measures), one
denoising step from seeded noise. The runs must share the dataset (default: the first run's). Writes
OUT/ensemble.json and prints a table (mm).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, nargs="+", required=True)
    ap.add_argument("--data", type=Path, default=None, help="dataset (default: the first run's)")
    ap.add_argument("--participant", default=None, help="default: the dataset's last participant")
    ap.add_argument("--out", type=Path, default=Path("outputs/ensemble"))
    args = ap.parse_args(argv)

    import torch

    from dirigent.data import load_meta
    from dirigent.data.reader import DiriDataset
    from dirigent.models import DirigentPolicy
    from dirigent.training.augment import mirror_actions
    from dirigent.training.config import load_train_config
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    data = args.data or load_train_config(args.runs[0]).data
    meta = load_meta(data)
    person = args.participant or meta.participants[-1]
    idx = np.flatnonzero(meta.frame_participant == person)
    if not len(idx):
        print(f"ensemble: {meta.root} has no frames of {person!r} ({meta.participants})", file=sys.stderr)
        return 2

    def mm(pos: torch.Tensor, true: torch.Tensor) -> dict[str, float]:
        err = (pos - true).abs().mean(dim=(0, 1)) * 1000
        return {a: round(float(err[k]), 1) for k, a in enumerate("xyz")}

    rows: dict[str, dict[str, float]] = {}
    plain_preds, true = [], None
    for run in args.runs:
        policy = DirigentPolicy.from_pretrained(run / "checkpoints" / "last" / "pretrained_model").eval()
        fk = policy.robot.forward_kinematics
        ds = DiriDataset(data, idx, meta=meta, image_size=policy.cfg.image_size)
        gen = torch.Generator().manual_seed(0)
        plain, both, truth = [], [], []
        for s in range(0, len(ds), 64):
            batch = torch.utils.data.default_collate([ds[i] for i in range(s, min(s + 64, len(ds)))])
            with torch.no_grad():
                p = policy.predict({"image": batch["image"]}, generator=gen)
                m = mirror_actions(
                    policy.predict({"image": batch["image"].flip(-1)}, generator=gen), policy.robot
                )
                plain.append(fk(p).position)
                both.append(fk((p + m) / 2).position)
                truth.append(fk(batch["action"].float()).position)
        true = torch.cat(truth)
        plain_preds.append(torch.cat(plain))
        rows[str(run)] = mm(plain_preds[-1], true)
        rows[f"{run} + mirror average"] = mm(torch.cat(both), true)
    assert true is not None
    rows[f"mean of the {len(args.runs)} runs"] = mm(torch.stack(plain_preds).mean(0), true)
    result = {
        "participant": person,
        "frames": int(len(idx)),
        "data": str(data),
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu_info(),
        "axis_error_mm": rows,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(args.out / "ensemble.json", result)
    print(f"{person}, {len(idx)} frames; end-effector error (mm)   x      y      z")
    for name, e in rows.items():
        print(f"  {name:55s} {e['x']:6.1f} {e['y']:6.1f} {e['z']:6.1f}")
    print(args.out / "ensemble.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
