"""A tiny learnable dataset (the action is a function of the image) and the flags of a tiny, fast, exact run.

Imported by tests/training (on sys.path) and, by file path, by tests/evaluation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dirigent.data import DatasetWriter
from dirigent.robots import load_robot

EPISODES = [("p1", "diri"), ("p1", "wave"), ("p2", "diri"), ("p2", "wave")]
LENGTH = 20

# fp32, no channels_last, no workers: deterministic; 16 px images and no 32x32 attention keep steps ~50 ms.
TINY = [
    "--preset", "tiny", "--model.image-size", "16", "--model.attention-32", "false",
    "--model.precision", "fp32", "--model.channels-last", "false",
    "--num-workers", "0", "--cache", "false", "--val-frames", "8", "--log-every", "2",
    "--calibrate-empty", "0",  # the end-of-run hold calibration without rendering empty rooms (seconds)
]  # fmt: skip
# The same for the HoRoPose-style baseline (32 px: the smallest image it takes).
BASELINE_TINY = [
    "--model-kind", "baseline", "--preset", "tiny", "--baseline.image-size", "32",
    "--baseline.precision", "fp32", "--baseline.channels-last", "false",
    "--num-workers", "0", "--cache", "false", "--val-frames", "8", "--log-every", "2",
]  # fmt: skip


def write_learnable_dataset(root: Path, seed: int = 0, people: tuple[str, str] = ("p1", "p2")) -> Path:
    """4 episodes x 20 frames, 2 participants, 2 tasks, 32x32 PNGs. Two smooth signals u, v in [0, 1] drive
    the right and left arm joints, and are drawn as the brightness of the image's left and right halves."""
    robot = load_robot("nicol")
    low, high = (t.numpy().astype(np.float64) for t in robot.limits)
    mid, half = (low + high) / 2, (high - low) / 2
    is_right = np.isin(np.arange(len(low)), robot.arm_joint_indices("right"))
    rng = np.random.default_rng(seed)
    with DatasetWriter(root, robot, fps=10, image_format="png") as w:
        for e, (participant, task) in enumerate(EPISODES):
            participant = people[["p1", "p2"].index(participant)]
            t = np.arange(LENGTH) / LENGTH
            u = 0.5 + 0.45 * np.sin(2 * np.pi * (t + rng.random()))
            v = 0.5 + 0.45 * np.cos(2 * np.pi * (t + rng.random()))
            frames, actions = [], []
            for i in range(LENGTH):
                img = np.zeros((32, 32, 3), dtype=np.uint8)
                img[:, :16] = int(255 * u[i])
                img[:, 16:, 1] = int(255 * v[i])
                img[4:8, 4:28, 2] = 40 * e  # a per-episode mark (the "person")
                frames.append(img)
                s = np.where(is_right, u[i], v[i])
                actions.append(mid + half * 0.6 * (2 * s - 1))
            w.add_episode(
                frames,
                np.asarray(actions, np.float32),
                np.arange(LENGTH) / 10.0,
                participant,
                f"{participant}_{task}_{e}",
                task,
            )
    return root
