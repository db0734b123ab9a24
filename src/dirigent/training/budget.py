"""Run `dirigent train` within a time budget that survives interruptions (used by the demo and the study).

A first call starts the run with `--time-budget MIN`; a later call on the same run folder resumes it with what
is left of the budget (the run's `train_seconds`), or does nothing when the run finished or spent its budget.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dirigent.training.checkpoint import STATE, STATE_FILE, resolve_checkpoint
from dirigent.utils.io import read_json


def training_state(run: Path) -> dict | None:
    """The training state of the run's last checkpoint, or None before its first checkpoint."""
    try:
        ckpt = resolve_checkpoint(run, "last")
    except FileNotFoundError:
        return None
    path = ckpt / STATE / STATE_FILE
    return read_json(path).get("training_state", {}) if path.exists() else {}


def train_within_budget(
    argv: list[str], run: Path, minutes: float | None, cli: Callable[[list[str]], None]
) -> None:
    """`cli(["train", *argv, "--out", run, "--time-budget", MIN])`, or its `--resume` with the budget left.

    `argv` holds the other `dirigent train` flags; `minutes=None` trains without a time budget (resuming an
    unfinished run all the same).
    """
    base = ["train", *argv, "--out", str(run)]
    state = training_state(run)
    if state is None:
        cli(base + ([] if minutes is None else ["--time-budget", f"{minutes:g}"]))
        return
    if state.get("finished"):
        return
    if minutes is None:
        cli([*base, "--resume"])
        return
    left = minutes - float(state.get("train_seconds", 0.0)) / 60
    if left > 0.25:  # less than 15 s left: the budget is spent
        cli([*base, "--time-budget", f"{left:.2f}", "--resume"])
