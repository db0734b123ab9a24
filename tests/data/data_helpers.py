"""Tiny datasets written through the real writer (32x32 smooth random frames, NICOL actions)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from dirigent.data import DatasetWriter

KEYPOINTS = "observation.human_keypoints"


def smooth_frames(rng: np.random.Generator, n: int, size: int = 32) -> list[np.ndarray]:
    """Random low-frequency images: JPEG keeps them within a few grey levels."""
    out = []
    for _ in range(n):
        small = Image.fromarray(rng.integers(0, 256, (4, 4, 3), dtype=np.uint8))
        out.append(np.asarray(small.resize((size, size), Image.Resampling.BILINEAR)))
    return out


def random_actions(robot, rng: np.random.Generator, n: int) -> np.ndarray:
    low, high = (t.numpy() for t in robot.limits)
    return rng.uniform(low, high, (n, len(low))).astype(np.float32)


EPISODES = [  # participant, recording, task, length
    ("p1", "p1_run1", "diri", 4),
    ("p1", "p1_run2", "diri", 3),
    ("p2", "p2_run1", "diri", 5),
    ("p2", "p2_run2", "wave", 4),
    ("p10", "p10_run1", "wave", 3),
]


def write_dataset(
    root: Path,
    robot,
    seed: int = 0,
    image_format: str = "jpg",
    episodes=EPISODES,
    keypoints: bool = True,
    finalize: bool = True,
) -> dict:
    """Write `episodes`; returns what was written (frames, actions, timestamps, keypoints per episode)."""
    rng = np.random.default_rng(seed)
    written: dict = {"frames": [], "actions": [], "timestamps": [], "keypoints": []}
    w = DatasetWriter(root, robot, fps=10, image_format=image_format)
    for participant, recording, task, length in episodes:
        frames = smooth_frames(rng, length)
        actions = random_actions(robot, rng, length)
        ts = 100.0 + np.arange(length) / 10.0
        kp = rng.random((length, 51)).astype(np.float32)
        extra = {KEYPOINTS: kp} if keypoints else None
        w.add_episode(frames, actions, ts, participant, recording, task, extra=extra)
        for k, v in zip(written, (frames, actions, ts, kp), strict=True):
            written[k].append(v)
    if finalize:
        w.finalize()
    else:
        w.close()
    return written
