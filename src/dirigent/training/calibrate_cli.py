"""`dirigent calibrate --run RUN`: fit when `dirigent imitate` holds still (unfamiliar scenes).

`dirigent train` runs the same at the end of every run (`--calibrate-frames`, `--calibrate-empty`,
`--no-calibrate`); this command refits a run by hand (e.g. a run from before that, or with more frames). The
fit is `dirigent.inference.calibrate`; the empty rooms it measures come from the simulator
(`dirigent.sim.empty_rooms`), which is why the command lives here and not in `dirigent.inference`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO


def calibrate_run(
    run: Path,
    data: Path | None = None,
    frames: int = 3000,
    empty: int = 24,
    seed: int = 0,
    file: TextIO | None = sys.stdout,
) -> dict:
    """Fit RUN/confidence with `empty` simulated empty rooms measured; print the table to `file`."""
    from dirigent.inference.calibrate import CHECK_FRAMES, CONFIDENCE_DIR, calibrate, print_report
    from dirigent.sim.empty_rooms import empty_rooms

    # Fewer fit frames (a cheap calibration, e.g. in tests) measure fewer frames after the fit as well.
    check = min(CHECK_FRAMES, max(frames // 5, 8))
    report = calibrate(run, data, frames=frames, empty=empty, seed=seed, rooms=empty_rooms, check=check)
    if file is not None:
        print_report(report, run / CONFIDENCE_DIR, file=file)
    return report


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, type=Path, help="a run folder from `dirigent train`")
    parser.add_argument(
        "--data", type=Path, default=None, help="its dataset (default: the one in split.json)"
    )
    parser.add_argument("--frames", type=int, default=3000, help="training frames to fit on")
    parser.add_argument("--empty", type=int, default=24, help="empty simulated rooms to test (0: none)")
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    try:
        calibrate_run(args.run, args.data, args.frames, args.empty, args.seed)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"dirigent calibrate: error: {e}", file=sys.stderr)
        return 2
    return 0
