"""`dirigent sim build-participants`: make new simulated people from the Anny body model (optional extra)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args


@dataclasses.dataclass
class BuildParticipantsConfig:
    out: Path = Path("participants")
    """Folder for the participant-XX.npz files."""
    count: int = 10
    """How many people."""
    seed: int = 0
    """Random seed for body shape, colours, stance and imitation habits (seed 0 = the shipped defaults)."""
    prefix: str = "participant"
    """File and participant name prefix."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, BuildParticipantsConfig)


def build(cfg: BuildParticipantsConfig) -> list[Path]:
    from dirigent.utils.progress import progress

    from .anny_build import build_participant, load_anny, random_specs
    from .participants import save_participant

    if cfg.count < 1:
        raise ValueError(f"count must be >= 1, got {cfg.count}")
    model = load_anny()
    paths = []
    for spec in progress(random_specs(cfg.count, cfg.seed, cfg.prefix), desc="participants", unit="person"):
        person = build_participant(spec, model)
        paths.append(save_participant(person, Path(cfg.out) / f"{spec.name}.npz"))
    return paths


def run(args: argparse.Namespace) -> int:
    cfg = dataclass_from_args(BuildParticipantsConfig, args)
    try:
        paths = build(cfg)
    except ImportError as e:
        print(f"dirigent sim build-participants: {e}", file=sys.stderr)
        return 2
    total = sum(p.stat().st_size for p in paths)
    print(f"wrote {len(paths)} participants to {cfg.out} ({total / 1e6:.2f} MB)")
    return 0
