# Research diagnostic: docs/research/depth.md and docs/research/demo-runs.md.
"""How much of a run's error on one person is a constant offset: per arm and axis, the mean signed
end-effector error (bias), the mean absolute error, the error left after removing the bias,
and the correlation of predicted and true positions.

    .venv/bin/python benchmarks/research/person_bias.py --run outputs/demo/run --participant participant-09

Every frame of the person goes through `Imitator.from_pretrained(RUN)` (one frame at a time, as a user runs
it). A large bias with a small remainder means the model tracks the person's motion but misplaces their whole
workspace (what a per-person offset would fix); a small bias with a low correlation means it does not track
them. Writes OUT/person_bias.json and prints it.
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
    ap.add_argument("--data", type=Path, default=None, help="dataset (default: the run's)")
    ap.add_argument("--participant", default=None, help="default: the dataset's last participant")
    ap.add_argument("--out", type=Path, default=None, help="default: RUN")
    args = ap.parse_args(argv)

    import torch

    from dirigent.data import load_meta
    from dirigent.inference import Imitator
    from dirigent.training.config import load_train_config
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    meta = load_meta(args.data or load_train_config(args.run).data)
    person = args.participant or meta.participants[-1]
    idx = np.flatnonzero(meta.frame_participant == person)
    if not len(idx):
        print(f"person_bias: {meta.root} has no frames of {person!r} ({meta.participants})", file=sys.stderr)
        return 2
    imitator = Imitator.from_pretrained(args.run)
    fk = imitator.policy.robot.forward_kinematics
    preds = np.stack([imitator(meta.image(int(i))) for i in idx]).astype(np.float32)
    true = np.stack(meta.read_column("action"))[idx].astype(np.float32)
    with torch.no_grad():
        p_pred = fk(torch.from_numpy(preds)).position.double().numpy()
        p_true = fk(torch.from_numpy(true)).position.double().numpy()
    err = (p_pred - p_true) * 1000  # [N, arms, 3] mm
    arms = {}
    for a, name in enumerate(imitator.policy.robot.arms):
        e, bias = err[:, a], err[:, a].mean(axis=0)
        corr = [float(np.corrcoef(p_pred[:, a, k], p_true[:, a, k])[0, 1]) for k in range(3)]
        arms[name] = {
            "bias_mm": dict(zip("xyz", bias.round(1).tolist(), strict=True)),
            "mae_mm": dict(zip("xyz", np.abs(e).mean(0).round(1).tolist(), strict=True)),
            "mae_without_bias_mm": dict(zip("xyz", np.abs(e - bias).mean(0).round(1).tolist(), strict=True)),
            "true_sd_mm": dict(zip("xyz", (p_true[:, a].std(0) * 1000).round(1).tolist(), strict=True)),
            "pred_sd_mm": dict(zip("xyz", (p_pred[:, a].std(0) * 1000).round(1).tolist(), strict=True)),
            "correlation": dict(zip("xyz", np.round(corr, 2).tolist(), strict=True)),
        }
    result = {"run": str(args.run), "data": str(meta.root), "participant": person, "frames": int(len(idx)),
              "arms": arms, "cpu": cpu_info(), "date": time.strftime("%Y-%m-%d")}  # fmt: skip
    out = args.out or args.run
    write_json_atomic(out / "person_bias.json", result)
    print(json.dumps(arms, indent=1))
    print(f"{out / 'person_bias.json'} ({len(idx)} frames of {person})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
