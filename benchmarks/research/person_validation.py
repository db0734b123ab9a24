# Research diagnostic: docs/research/depth.md (Four ideas: validation on a held-back person).
"""Does a validation on a held-back training person predict the unseen person's error, and does the checkpoint
it selects beat the last one? For a run trained with `--val-person` and `--save-every-epoch`: per epoch the
validation person's end-effector error (history.json), and the test split's unseen person and seen people per
axis (each epoch's checkpoint through `evaluate`); then `best` (lowest validation error) against `last`.

    dirigent train --data DATA --split person=participant-09+random --preset small --recipe cpu --epochs 7 \\
        --batch-size 16 --out RUN --val-person auto --save-every-epoch true --save-best true
    .venv/bin/python benchmarks/research/person_validation.py --run RUN

Writes RUN/person_validation.json and .png (validation vs unseen-person error per epoch). A run trained
without `--val-person` gets the same curve, its validation on held-back frames of the training people, with
the unseen person's mean-pose reference as lines.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True)
    ap.add_argument(
        "--max-frames", type=int, default=None, help="held-out frames per evaluation (default all)"
    )
    args = ap.parse_args(argv)

    from dirigent.data import load_meta
    from dirigent.demo import _aggregate, _mean_pose_groups
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.training.config import load_train_config
    from dirigent.training.loop import SPLIT_FILE
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import read_json, write_json_atomic

    cfg = load_train_config(args.run)
    meta = load_meta(cfg.data)
    split = read_json(args.run / SPLIT_FILE)
    owner = np.asarray(meta.frame_participant)
    test = np.asarray(split["test_indices"], dtype=np.int64)
    val_person = str(owner[split["val_indices"][0]]) if cfg.val_person else None
    trained = set(owner[np.setdiff1d(np.arange(meta.n_frames), test)])
    unseen = [p for p in meta.participants if p not in trained]
    seen = [p for p in meta.participants if p in trained and p != val_person]
    history = read_json(args.run / "history.json")
    if not unseen:
        print(f"person_validation: {args.run}'s test split holds no unseen person", file=sys.stderr)
        return 2
    mean_pose = {
        k.split(": ", 1)[1]: {a: 1000 * v for a, v in g["axis_error_m"].items()}
        for k, g in _mean_pose_groups(meta, args.run, unseen[0]).items()
    }

    def groups(checkpoint: str) -> dict[str, Any]:
        m = evaluate(args.run, checkpoint=checkpoint, max_frames=args.max_frames, write=False, figures=False)
        out = {}
        for name, people in (("unseen", unseen), ("seen", seen)):
            g = _aggregate(m["per_participant"], people)
            out[name] = None if g is None else {a: 1000 * v for a, v in g["axis_error_m"].items()}
        return out

    epochs = []
    for row in history:
        name = f"epoch-{row['epoch'] + 1:03d}"
        if not (args.run / "checkpoints" / name).exists():
            continue
        epochs.append(
            {
                "epoch": row["epoch"] + 1,
                "step": row["step"],
                "val_ee_error_mm": 1000 * row["val_ee_error_m"],
                **groups(name),
            }
        )
        u = epochs[-1]["unseen"]
        print(
            f"epoch {epochs[-1]['epoch']}: validation ({val_person or 'held-back frames'}) "
            f"{epochs[-1]['val_ee_error_mm']:.0f} mm, "
            f"unseen x/y/z {u['x']:.0f} / {u['y']:.0f} / {u['z']:.0f} mm",
            file=sys.stderr,
        )
    result = {
        "run": str(args.run),
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu_info(),
        "validation_person": val_person,
        "unseen": unseen,
        "mean_pose_mm": mean_pose,
        "epochs": epochs,
    }
    for k in ("best", "last"):
        if (args.run / "checkpoints" / k).exists():
            result[k] = {"checkpoint": k, **groups(k)}
    if len(epochs) > 2:
        v = [e["val_ee_error_mm"] for e in epochs]
        t = [np.mean(list(e["unseen"].values())) for e in epochs]
        result["correlation_val_unseen"] = float(np.corrcoef(v, t)[0, 1])
    write_json_atomic(args.run / "person_validation.json", result)
    figure(result, args.run / "person_validation.png")
    for k in ("best", "last"):
        if k not in result:
            continue
        u = result[k]["unseen"]
        print(f"{k}: unseen x/y/z {u['x']:.0f} / {u['y']:.0f} / {u['z']:.0f} mm")
    print(args.run / "person_validation.json")
    return 0


def figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    from dirigent.utils.device import cpu_label

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [e["epoch"] for e in result["epochs"]]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(
        ep,
        [e["val_ee_error_mm"] for e in result["epochs"]],
        "o-",
        label=f"validation: {result['validation_person'] or 'held-back frames of the seen people'} (mean)",
    )
    ref = next((v for k, v in result.get("mean_pose_mm", {}).items() if k.startswith("unseen")), None)
    for a, colour in zip("xyz", ("C1", "C2", "C3"), strict=True):
        ax.plot(ep, [e["unseen"][a] for e in result["epochs"]], ".--", color=colour, label=f"unseen {a}")
        if ref is not None:
            ax.axhline(ref[a], color=colour, lw=0.8, alpha=0.5, label=f"unseen {a}: mean pose")
    if ref is not None:
        ax.axhline(0.6 * ref["x"], color="C1", lw=0.8, ls=":", label="unseen x: 0.6x the mean pose")
    ax.set_xlabel("epoch")
    ax.set_ylabel("end-effector error (mm)")
    what = "held-back person" if result["validation_person"] else "validation"
    ax.set_title(f"{what} vs unseen person, {cpu_label(result['cpu'])}", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
