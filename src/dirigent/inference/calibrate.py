"""The familiarity calibration of a run: the statistics that tell `dirigent imitate` when to hold.

Fits on up to `frames` of the run's training frames, sets the threshold from people left out of the fit
(see `confidence.fit_familiarity`), then measures what would be held: the run's validation and test frames
(seen and unseen people, which should be followed), empty rooms (given by the caller: `dirigent calibrate`
and `dirigent train` render them with `dirigent.sim.empty_rooms`, so this package needs no simulator) and a
real photograph of a person without arms in view (matplotlib's sample portrait), which should be held.
Writes RUN/confidence/familiarity.safetensors, familiarity.json and calibration.json.

The command line (`dirigent calibrate`) is `dirigent.training.calibrate_cli`; `dirigent train` runs the same
at the end of a run (`--no-calibrate` to skip).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from dirigent.inference.confidence import fit_familiarity, pool_features
from dirigent.utils.io import write_json_atomic

BATCH = 64
CONFIDENCE_DIR = "confidence"
REPORT_NAME = "calibration.json"
CHECK_FRAMES = 600
"""At most this many frames per group measured after the fit (validation, seen and unseen test people)."""

RoomMaker = Callable[..., list[np.ndarray]]
"""(count, resolution, robot=ROBOT) -> that many uint8 [resolution, resolution, 3] frames of empty rooms seen
from the robot's eye camera (`dirigent.sim.empty_rooms`)."""


def _pooled(imitator: Any, images: list[np.ndarray]) -> np.ndarray:
    out = [
        pool_features(imitator.condition_features(images[i : i + BATCH]))
        for i in range(0, len(images), BATCH)
    ]
    return np.concatenate(out) if out else np.zeros((0, 0))


def weights_step(run: Path) -> int | None:
    """The training step of the weights `Imitator.from_pretrained(run)` loads (None: not a training run's
    checkpoint), recorded with the fit so a calibration of earlier weights can be told apart."""
    from dirigent.inference.imitator import resolve_checkpoint

    try:
        state = resolve_checkpoint(run).parent / "training_state" / "training_state.json"
        return int(json.loads(state.read_text())["training_state"]["step"])
    except (FileNotFoundError, OSError, ValueError, KeyError, TypeError):
        return None


def sample_photo() -> np.ndarray:
    """matplotlib's sample portrait (a real photo: head and shoulders, no arms in view)."""
    from matplotlib import cbook
    from PIL import Image

    with cbook.get_sample_data("grace_hopper.jpg") as fh:
        return np.asarray(Image.open(fh).convert("RGB"))


def calibrate(
    run: Path,
    data: Path | None = None,
    frames: int = 3000,
    empty: int = 24,
    seed: int = 0,
    rooms: RoomMaker | None = None,
    check: int = CHECK_FRAMES,
) -> dict:
    """Fit and write RUN/confidence; returns the report (also RUN/confidence/calibration.json).

    `empty` rooms made by `rooms` are measured (none without `rooms`); `check` caps the frames per measured
    group of people."""
    from dirigent.data import load_meta
    from dirigent.inference.imitator import Imitator

    if frames < 2 or empty < 0 or check < 1:
        raise ValueError(
            f"calibration: frames must be >= 2, empty >= 0, check >= 1 (got {frames}, {empty}, {check})"
        )
    split_path = run / "split.json"
    if not split_path.is_file():
        raise FileNotFoundError(
            f"{split_path}: not found; calibrate needs a run folder from `dirigent train`"
        )
    imitator = Imitator.from_pretrained(run, device="cpu")
    if getattr(imitator.policy.cfg, "condition", None) != "rgb" or not hasattr(
        imitator.policy, "condition_image"
    ):
        raise ValueError(f"{run}: the hold's familiarity needs a DIRIGENt model that takes RGB frames")
    split = json.loads(split_path.read_text())
    meta = load_meta(data or Path(split["dataset"]["root"]))
    if meta.n_frames != split["dataset"]["n_frames"]:
        raise ValueError(
            f"{meta.root}: {meta.n_frames} frames, the run was trained on {split['dataset']['n_frames']}"
        )
    test = np.asarray(split["test_indices"], dtype=np.int64)
    val = np.asarray(split.get("val_indices", []), dtype=np.int64)
    train = np.setdiff1d(np.arange(meta.n_frames), np.concatenate([test, val]))
    rng = np.random.default_rng(seed)
    if not len(val):  # runs from before validation frames: hold back a part of the training frames
        val = rng.choice(train, min(500, len(train) // 5), replace=False)
        train = np.setdiff1d(train, val)
    fit = np.sort(rng.choice(train, min(frames, len(train)), replace=False))
    size = imitator.image_size
    load = lambda idx: [meta.image(int(i), size) for i in idx]  # noqa: E731
    fam = fit_familiarity(_pooled(imitator, load(fit)), meta.frame_participant[fit])
    fam.info.update(run=str(run), data=str(meta.root), weights_step=weights_step(run))
    out = fam.save(run / CONFIDENCE_DIR)
    report: dict[str, Any] = {"threshold": fam.threshold, "groups": {}}

    def group(name: str, pooled: np.ndarray, want: str) -> None:
        d = fam.distance(pooled)
        held = d > fam.threshold
        report["groups"][name] = {
            "frames": int(len(d)),
            "held_fraction": float(held.mean()),
            "want": want,
            "distance_min": float(d.min()),
            "distance_median": float(np.median(d)),
            "distance_max": float(d.max()),
        }

    unseen = [
        p
        for p in meta.participants
        if p in set(meta.frame_participant[test]) and p not in set(meta.frame_participant[train])
    ]
    is_unseen = np.isin(meta.frame_participant[test], unseen)
    pick = lambda idx: np.sort(rng.choice(idx, min(check, len(idx)), replace=False)) if len(idx) else idx  # noqa: E731
    if len(val):
        group("validation frames (training people)", _pooled(imitator, load(pick(val))), "follow")
    if (~is_unseen).any():
        group("test frames, seen people", _pooled(imitator, load(pick(test[~is_unseen]))), "follow")
    if is_unseen.any():
        group("test frames, unseen person", _pooled(imitator, load(pick(test[is_unseen]))), "follow")
    if empty and rooms is not None:
        shown = rooms(empty, meta.image(0).shape[0], robot=imitator.policy.robot)  # the run's robot's eye
        group("empty rooms (simulator)", _pooled(imitator, shown), "hold")
    group("real photo, no arms in view", _pooled(imitator, [sample_photo()]), "hold")
    write_json_atomic(out / REPORT_NAME, report)
    return report


def print_report(report: dict, folder: Path, file: TextIO = sys.stdout) -> None:
    """The report as a table: per group of frames, how many would be held."""
    print(f"hold threshold (feature distance): {report['threshold']:.2f} -> {folder}", file=file)
    print(f"  {'frames':<36} {'n':>5} {'held':>7}  want    distance min / median / max", file=file)
    for name, g in report["groups"].items():
        print(
            f"  {name:<36} {g['frames']:>5} {100 * g['held_fraction']:>6.1f}%  {g['want']:<6}  "
            f"{g['distance_min']:.1f} / {g['distance_median']:.1f} / {g['distance_max']:.1f}",
            file=file,
        )
