"""`dirigent calibrate --run RUN`: fit the familiarity statistics that tell `dirigent imitate` when to hold.

Fits on up to `--frames` of the run's training frames, sets the threshold from people left out of the fit
(see `confidence.fit_familiarity`), then measures what would be held: the run's validation and test frames
(seen and unseen people, which should be followed), `--empty` empty rooms rendered by the simulator (the
person hidden) and a real photograph of a person without arms in view (matplotlib's sample portrait), which
should be held. Writes
RUN/confidence/familiarity.safetensors, familiarity.json and calibration.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.inference.confidence import fit_familiarity, pool_features
from dirigent.utils.io import write_json_atomic

BATCH = 64


def _pooled(imitator: Any, images: list[np.ndarray]) -> np.ndarray:
    out = [
        pool_features(imitator.condition_features(images[i : i + BATCH]))
        for i in range(0, len(images), BATCH)
    ]
    return np.concatenate(out) if out else np.zeros((0, 0))


def empty_rooms(count: int, resolution: int, seed: int = 100) -> list[np.ndarray]:
    """Frames of the simulator's rooms from NICOL's eye with nobody in them (each a new random room)."""
    from dirigent.robots import load_robot
    from dirigent.sim.participants import load_participants
    from dirigent.sim.scene import SceneRenderer, scene_style

    people = load_participants(None, 10)
    cam = load_robot("nicol").camera_pose().double().numpy()
    pose = {"l": np.zeros(6), "r": np.zeros(6)}
    frames = []
    for k in range(count):
        style = scene_style("random", np.random.default_rng(seed + k))
        renderer = SceneRenderer(people[k % len(people)], style, cam, resolution)
        frames.append(renderer.render(pose, person_visible=False))
    return frames


def sample_photo() -> np.ndarray:
    """matplotlib's sample portrait (a real photo: head and shoulders, no arms in view)."""
    from matplotlib import cbook
    from PIL import Image

    with cbook.get_sample_data("grace_hopper.jpg") as fh:
        return np.asarray(Image.open(fh).convert("RGB"))


def calibrate(
    run: Path, data: Path | None = None, frames: int = 3000, empty: int = 24, seed: int = 0
) -> dict:
    from dirigent.data import load_meta
    from dirigent.inference.imitator import Imitator

    imitator = Imitator.from_pretrained(run, device="cpu")
    split_path = run / "split.json"
    if not split_path.is_file():
        raise FileNotFoundError(
            f"{split_path}: not found; calibrate needs a run folder from `dirigent train`"
        )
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
    fam.info.update(run=str(run), data=str(meta.root))
    out = fam.save(run / "confidence")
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
    pick = lambda idx: np.sort(rng.choice(idx, min(600, len(idx)), replace=False)) if len(idx) else idx  # noqa: E731
    group("validation frames (training people)", _pooled(imitator, load(pick(val))), "follow")
    if (~is_unseen).any():
        group("test frames, seen people", _pooled(imitator, load(pick(test[~is_unseen]))), "follow")
    if is_unseen.any():
        group("test frames, unseen person", _pooled(imitator, load(pick(test[is_unseen]))), "follow")
    if empty:
        group(
            "empty rooms (simulator)", _pooled(imitator, empty_rooms(empty, meta.image(0).shape[0])), "hold"
        )
    group("real photo, no arms in view", _pooled(imitator, [sample_photo()]), "hold")
    write_json_atomic(out / "calibration.json", report)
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
        report = calibrate(args.run, args.data, args.frames, args.empty, args.seed)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"dirigent calibrate: error: {e}", file=sys.stderr)
        return 2
    print(f"hold threshold (feature distance): {report['threshold']:.2f} -> {args.run / 'confidence'}")
    print(f"  {'frames':<32} {'n':>5} {'held':>7}  want    distance min / median / max")
    for name, g in report["groups"].items():
        print(
            f"  {name:<32} {g['frames']:>5} {100 * g['held_fraction']:>6.1f}%  {g['want']:<6}  "
            f"{g['distance_min']:.1f} / {g['distance_median']:.1f} / {g['distance_max']:.1f}"
        )
    return 0
