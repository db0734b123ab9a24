"""Learning curves: held-out error of seen people and of an unseen person against steps and CPU minutes.

    .venv/bin/python benchmarks/learning_curve.py --out outputs/lc --variants paper cpu --steps 3000
    ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 .venv/bin/python benchmarks/learning_curve.py ...
        (an AMX or AVX-512 machine run as an AVX2 one; the CPU and ISA are recorded either way)

Each variant is a model preset + a training recipe + overrides (`VARIANTS`). The variants train in chunks of
`--eval-every` steps, interleaved (A to step 250, B to step 250, A to 500, ...), each chunk resuming the
variant's run exactly, so a slow spell of the machine hits all of them alike; after every chunk the
variant's checkpoint (EMA weights where the recipe has EMA) is evaluated on `--eval-frames` evenly spaced
held-out frames: held-out frames of the seen people and frames of the unseen person, per axis (mm),
arm-joint MSE and hand MSE. Minutes are training time only (the run's `train_seconds`), not evaluation.

The data default to the demo's: 10 simulated people x 2 recordings x 20 s at 128 px (recorded into
OUT/data unless --data is given); split `person=<last>+random`. The mean-pose reference and the pose-oracle
floor (`dirigent sim difficulty`) of the same split are drawn as lines. Writes OUT/learning_curve.json and
OUT/learning_curve.png; rerunning continues where it stopped (finished chunks are kept).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")

# name: (preset, recipe, TrainConfig overrides ("model.<field>" for model fields))
VARIANTS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "paper": ("paper", "paper", {}),
    "cpu": ("cpu", "cpu", {}),
    "cpu-preset-paper-recipe": ("cpu", "paper", {}),
    "paper-preset-cpu-recipe": ("paper", "cpu", {}),
    "cpu-no-augment": ("cpu", "cpu", {"augment": "none", "mirror": False}),
    "cpu-no-mirror": ("cpu", "cpu", {"mirror": False}),
    "cpu-colour": ("cpu", "cpu", {"augment": "colour"}),
    "cpu-shift": ("cpu", "cpu", {"augment": "shift"}),
    "cpu-colour-no-mirror": ("cpu", "cpu", {"augment": "colour", "mirror": False}),
    "cpu-no-ema": ("cpu", "cpu", {"ema_decay": 0.0}),
    "cpu-uniform-noise": ("cpu", "cpu", {"model.top_noise_fraction": 0.0}),
    "cpu-limits-norm": ("cpu", "cpu", {"normalization": "limits"}),
    "cpu-constant-lr": ("cpu", "cpu", {"lr_schedule": "constant", "lr": 1e-4, "warmup_steps": 0}),
    "cpu-batch6": ("cpu", "cpu", {"batch_size": 6}),
    "cpu-no-clip": ("cpu", "cpu", {"grad_clip": 0.0}),
    "small": ("small", "cpu", {}),
    "small-aux-depth": ("small", "cpu", {"model.aux_depth": 1.0}),
    "small128": ("small128", "cpu", {}),
    "small-hue": ("small", "cpu", {"augment": "hue"}),
    "small-hue-aux-depth": ("small", "cpu", {"augment": "hue", "model.aux_depth": 1.0}),
    "small128-aux-depth": ("small128", "cpu", {"model.aux_depth": 1.0}),
    "small-spatial": ("small-spatial", "cpu", {}),
    "small-spatial-keypoints": ("small-spatial", "cpu", {"model.aux_keypoints": 1.0}),
    "small-head-dropout": ("small", "cpu", {"model.head_dropout": 0.5}),
    "small-adamw": ("small", "cpu", {"optimizer": "adamw", "weight_decay": 0.05}),
}


def train_config(name: str, data: Path, run: Path, split: str, steps: int, seed: int) -> Any:
    from dirigent.models import DirigentConfig
    from dirigent.training.config import TrainConfig
    from dirigent.training.recipes import apply_recipe

    preset, recipe, overrides = VARIANTS[name]
    cfg = apply_recipe(TrainConfig(model=DirigentConfig.preset(preset)), recipe)
    cfg = dataclasses.replace(cfg, preset=preset, data=data, out=run, split=split, seed=seed, epochs=10_000)
    model = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("model.")}
    top = {k: v for k, v in overrides.items() if not k.startswith("model.")}
    cfg = dataclasses.replace(
        cfg, schedule_steps=steps, save_every_steps=0, val_frames=0, num_workers=0, **top
    )
    if model:
        cfg.model = dataclasses.replace(cfg.model, **model)
    return cfg


def group_metrics(metrics: dict[str, Any], people: list[str]) -> dict[str, Any] | None:
    """The demo's frame-weighted aggregate over `people`, with the axes in mm."""
    from dirigent.demo import _aggregate

    out = _aggregate(metrics["per_participant"], people)
    if out is not None:
        out["axis_mm"] = {a: 1000 * v for a, v in out.pop("axis_error_m").items()}
    return out


def references(data: Path, run: Path, unseen: str) -> dict[str, Any]:
    from dirigent.data import load_meta
    from dirigent.demo import _mean_pose_groups, _oracle_groups

    meta = load_meta(data)
    out: dict[str, Any] = {}
    rows = {**_mean_pose_groups(meta, run, unseen), **_oracle_groups(data, meta, run, unseen)}
    for name, row in rows.items():
        group = "unseen" if "unseen" in name else "seen"
        kinds = [k for k in ("mean pose", "pose-oracle floor") if k in name]
        if not kinds:  # e.g. the demo report's pose oracle on 2D keypoints only: not one of these lines
            continue
        out[f"{kinds[0]}: {group}"] = {k: 1000 * v for k, v in row["axis_error_m"].items() if k in "xyz"}
    return out


def figure(result: dict[str, Any], path: Path, x_axes: tuple[str, ...] = ("minutes", "step")) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(x_axes), 2, figsize=(13, 3.8 * len(x_axes)), sharey="row", squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, group in enumerate(("seen", "unseen")):
        for row, xkey in enumerate(x_axes):
            ax = axes[row, col]
            for k, (name, points) in enumerate(result["variants"].items()):
                xs = [p[xkey] for p in points if p.get(group)]
                ys = [np.mean(list(p[group]["axis_mm"].values())) for p in points if p.get(group)]
                ax.plot(xs, ys, "o-", color=colours[k % len(colours)], label=name, ms=3)
            for name, ref in result["references"].items():
                if name.split(": ")[-1] == group:
                    style = "--" if name.startswith("mean pose") else ":"
                    ax.axhline(np.mean(list(ref.values())), color="0.4", ls=style, label=name.split(":")[0])
            ax.set_xlabel("training minutes" if xkey == "minutes" else "optimizer steps")
            ax.set_ylabel("end-effector error, mean of x/y/z (mm)")
            ax.set_title(f"{'seen people, held-out frames' if group == 'seen' else 'unseen person'}")
            ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    cpu = result["cpu"]
    fig.suptitle(f"Learning curves on {cpu['model']} ({cpu['isa']}, {cpu['cores']} cores), {result['date']}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/learning_curve"))
    ap.add_argument("--data", type=Path, default=None, help="dataset (default: record the demo's into OUT)")
    ap.add_argument(
        "--variants",
        nargs="+",
        default=["paper", "cpu"],
        help=f"variant names, each optionally NAME:STEPS (its own step budget); from {sorted(VARIANTS)}",
    )
    ap.add_argument("--steps", type=int, default=3000, help="optimizer steps per variant (the lr horizon)")
    ap.add_argument("--minutes", type=float, default=None, help="also stop a variant after this many minutes")
    ap.add_argument("--chunks", type=int, default=6, help="evaluations per variant (evenly spaced in steps)")
    ap.add_argument("--eval-frames", type=int, default=600, help="held-out frames per evaluation")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--replot", action="store_true", help="only redraw OUT/learning_curve.png from its JSON")
    ap.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        default=[],
        help="with --replot: first add the variants of these learning_curve.json files (same data and split)",
    )
    ap.add_argument(
        "--x-axis", nargs="+", default=["minutes", "step"], choices=["minutes", "step"], help="with --replot"
    )
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/learning_curve/")
    args = ap.parse_args(argv)
    if args.replot:
        from dirigent.utils.io import read_json, write_json_atomic

        result = read_json(args.out / "learning_curve.json")
        for other_path in args.merge:
            other = read_json(other_path)
            if (other["data"], other["split"]) != (result["data"], result["split"]):
                ap.error(f"{other_path}: other data or split than {args.out / 'learning_curve.json'}")
            result["variants"].update(other["variants"])
            result["definitions"].update(other["definitions"])
            result.setdefault("merged_from", []).append(str(other_path))
        if args.merge:
            write_json_atomic(args.out / "learning_curve.json", result)
        figure(result, args.out / "learning_curve.png", tuple(args.x_axis))
        return 0
    budgets: dict[str, int] = {}
    for spec in args.variants:
        name, _, steps = spec.partition(":")
        if name not in VARIANTS:
            ap.error(f"unknown variant {name!r}; choose from {sorted(VARIANTS)}")
        budgets[name] = int(steps) if steps else args.steps

    from dirigent.cli import main as cli  # noqa: I001
    from dirigent.data import load_meta
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.training.budget import training_state
    from dirigent.training.loop import train
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import read_json, write_json_atomic

    out = args.out
    data = args.data or out / "data"
    if args.data is None:
        rec = ["sim", "record", "--out", str(data), "--participants", "10", "--recordings", "2"]
        rc = cli([*rec, "--seconds", "20", "--resolution", "128", "--seed", str(args.seed)])
        if rc:
            return rc
    meta = load_meta(data)
    unseen = meta.participants[-1]
    seen = [p for p in meta.participants if p != unseen]
    split = f"person={unseen}+random"
    result_path = out / "learning_curve.json"
    result: dict[str, Any] = read_json(result_path) if result_path.exists() else {"variants": {}}
    result.update(
        cpu=cpu_info(),
        date=time.strftime("%Y-%m-%d"),
        data=str(data),
        split=split,
        eval_frames=args.eval_frames,
        minutes_cap=args.minutes,
    )
    defs = result.setdefault("definitions", {})
    for v, steps in budgets.items():
        defs[v] = {"preset": VARIANTS[v][0], "recipe": VARIANTS[v][1], "steps": steps, **VARIANTS[v][2]}
    for k in range(1, args.chunks + 1):
        for name, steps in budgets.items():
            target = round(steps * k / args.chunks)
            run = out / "runs" / name
            points = result["variants"].setdefault(name, [])
            if any(p["step"] >= target for p in points):
                continue
            state = training_state(run)
            if args.minutes and state and state.get("train_seconds", 0) / 60 >= args.minutes:
                continue
            cfg = train_config(name, data, run, split, steps, args.seed)
            left = None if not args.minutes else args.minutes - (state or {}).get("train_seconds", 0) / 60
            cfg = dataclasses.replace(cfg, resume=state is not None, max_steps=target, time_budget=left)
            res = train(cfg)
            m = evaluate(run, max_frames=args.eval_frames, seed=args.seed, write=False, figures=False)
            point = {
                "step": res.state.step,
                "minutes": res.state.train_seconds / 60,
                "samples_per_s": res.state.samples_seen / max(res.state.train_seconds, 1e-9),
                "seen": group_metrics(m, seen),
                "unseen": group_metrics(m, [unseen]),
            }
            points.append(point)
            u = point["unseen"]["axis_mm"] if point["unseen"] else {}
            print(
                f"{name:28s} step {point['step']:5d} {point['minutes']:6.1f} min "
                f"{point['samples_per_s']:5.1f} samples/s  unseen x/y/z "
                + " / ".join(f"{u[a]:.0f}" for a in "xyz" if a in u)
                + " mm",
                file=sys.stderr,
                flush=True,
            )
            if "references" not in result:
                result["references"] = references(data, run, unseen)
            write_json_atomic(result_path, result)
            figure(result, out / "learning_curve.png")
    write_json_atomic(result_path, result)
    figure(result, out / "learning_curve.png")
    print(f"{result_path}\n{out / 'learning_curve.png'}")
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("learning_curve", result, command_line(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
