"""`dirigent eval`: evaluate a trained run with the paper's metrics.

dirigent eval --run RUN [--data DIR] [--split SPEC] [--steps 1|50] [--checkpoint last] [--max-frames N]
"""

from __future__ import annotations

import argparse
import sys

from dirigent.evaluation.evaluate import EvalConfig
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Evaluate a run on its held-out split: joint MSE (normalised), Cartesian MSE, per-axis end-effector "
        "distance, per arm and per participant, beside the paper's Table 1. Writes RUN/metrics.json, "
        "RUN/metrics.md, RUN/figures/trajectory.png and RUN/report.html."
    )
    add_dataclass_arguments(parser, EvalConfig)


def run(args: argparse.Namespace) -> int:
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.evaluation.report import comparison_rows

    cfg = dataclass_from_args(EvalConfig, args)
    if cfg.run is None:
        print("dirigent eval: --run is required", file=sys.stderr)
        return 2
    try:
        m = evaluate(
            cfg.run,
            cfg.data,
            split=cfg.split,
            steps=cfg.steps,
            checkpoint=cfg.checkpoint,
            batch_size=cfg.batch_size,
            max_frames=cfg.max_frames,
            device=cfg.device,
            precision=cfg.precision,
            num_workers=cfg.num_workers,
            cache=cfg.cache,
            seed=cfg.seed,
            figures=cfg.figures,
            out=cfg.out,
        )
    except (FileNotFoundError, ValueError) as e:
        print(f"dirigent eval: {e}", file=sys.stderr)
        return 1
    print(f"{m['n_frames']} frames, split {m['split']}, {m['steps']} step(s), {m['frames_per_s']} frames/s")
    print(f"{'':44s} {'joint':>9s} {'cart.':>9s} {'x (m)':>7s} {'y (m)':>7s} {'z (m)':>7s}")
    for name, vals in comparison_rows(m):
        print(f"{name[:44]:44s} {vals[0]:9.4g} {vals[1]:9.4g} {vals[2]:7.4f} {vals[3]:7.4f} {vals[4]:7.4f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dirigent eval")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
