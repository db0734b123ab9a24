"""`dirigent sim difficulty DATA`: mean-pose and pose-oracle floors of a simulated dataset."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args, field_docs


@dataclasses.dataclass
class DifficultyConfig:
    data: Path = Path("data/sim")
    """Dataset folder written by `dirigent sim record` (it needs the exact keypoints)."""
    holdout: str | None = None
    """Participant held out as the unseen person (default: the last one, the paper's fold 10)."""
    out: Path | None = None
    """Folder for difficulty.json, .md and .png (default: DATA/difficulty)."""
    per_participant: bool = True
    """Also leave every other participant out in turn (one oracle fit each)."""
    steps: int = 2000
    """Training steps of each oracle MLP (more overfit the training people)."""
    seed: int = 0
    """Seed of the oracle's initialisation and batches."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", type=Path, metavar="DATA", help=field_docs(DifficultyConfig)["data"])
    add_dataclass_arguments(parser, DifficultyConfig, skip=("data",))


def run(args: argparse.Namespace) -> int:
    cfg = dataclass_from_args(DifficultyConfig, args)
    from dirigent.data.errors import DatasetError
    from dirigent.utils.io import write_json_atomic, write_text_atomic

    from .difficulty import OracleConfig, figure, load_labels, measure, table

    try:
        labels = load_labels(cfg.data)
        result = measure(
            labels, cfg.holdout, cfg.per_participant, OracleConfig(steps=cfg.steps, seed=cfg.seed)
        )
    except (ValueError, FileNotFoundError, DatasetError) as e:
        print(f"dirigent sim difficulty: {e}", file=sys.stderr)
        return 2
    out = cfg.out if cfg.out is not None else Path(cfg.data) / "difficulty"
    out.mkdir(parents=True, exist_ok=True)
    result["data"] = str(cfg.data)
    write_json_atomic(out / "difficulty.json", result)
    text = table(result)
    write_text_atomic(out / "difficulty.md", f"# Difficulty of {cfg.data}\n\n" + text)
    figure(result, out / "difficulty.png")
    print(text)
    print(f"wrote {out / 'difficulty.json'}, {out / 'difficulty.md'} and {out / 'difficulty.png'}")
    return 0
