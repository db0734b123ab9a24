"""The paper's trajectory figure: label vs prediction of the end-effector position over consecutive frames
of one held-out episode, each axis normalised to [0, 1]."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirigent.evaluation.metrics import AXES
from dirigent.utils.io import atomic_path


def pick_segment(episode_index: np.ndarray, frame_index: np.ndarray, max_frames: int = 2400) -> np.ndarray:
    """Positions (into the evaluated frames) of one episode's frames in frame order, at most `max_frames`.

    The episode with the most evaluated frames is chosen (ties: the lowest index), so a person split shows a
    whole held-out episode and a random split the densest one.
    """
    if len(episode_index) == 0:
        raise ValueError("no frames to plot")
    episodes, counts = np.unique(episode_index, return_counts=True)
    ep = episodes[np.argmax(counts)]
    rows = np.flatnonzero(episode_index == ep)
    rows = rows[np.argsort(frame_index[rows], kind="stable")]
    return rows[:max_frames]


def normalise_unit(label: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale both by the label's min/max along axis 0 to [0, 1] (a constant label maps to 0.5)."""
    lo, hi = label.min(axis=0), label.max(axis=0)
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    shift = np.where(hi - lo > 1e-12, lo, lo - 0.5)
    return (label - shift) / span, (pred - shift) / span


def trajectory_figure(
    arrays: dict[str, Any],
    arm_names: list[str],
    path: str | Path,
    title: str = "",
    max_frames: int = 2400,
) -> dict[str, Any]:
    """Draw label vs prediction (x, y, z rows; one column per arm) to a PNG; returns what was drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    rows = pick_segment(arrays["episode_index"], arrays["frame_index"], max_frames)
    frames = arrays["frame_index"][rows]
    true_pos, pred_pos = arrays["true_pos"][rows], arrays["pred_pos"][rows]
    n_arms = len(arm_names)
    fig, axes = plt.subplots(3, n_arms, figsize=(4.2 * n_arms + 1, 6.4), sharex=True, squeeze=False)
    marker = "." if len(rows) < 200 or np.any(np.diff(frames) > 1) else None
    for j, arm in enumerate(arm_names):
        label, pred = normalise_unit(true_pos[:, j], pred_pos[:, j])
        for i, axis in enumerate(AXES):
            ax = axes[i][j]
            ax.plot(frames, label[:, i], color="#1f4e79", lw=1.4, marker=marker, ms=3, label="label")
            ax.plot(
                frames, pred[:, i], color="#d9822b", lw=1.1, ls="--", marker=marker, ms=3, label="prediction"
            )
            lo, hi = min(-0.1, float(pred[:, i].min()) - 0.05), max(1.1, float(pred[:, i].max()) + 0.05)
            ax.set_ylim(max(lo, -1.0), min(hi, 2.0))
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(f"{axis} (normalised)")
            if i == 0:
                ax.set_title(f"{arm} end effector")
            if i == 2:
                ax.set_xlabel("frame")
                ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0][0].legend(loc="upper right", fontsize=8)
    episode = int(arrays["episode_index"][rows[0]])
    fig.suptitle(title or f"episode {episode}: label vs prediction")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return {
        "path": str(path),
        "episode_index": episode,
        "n_frames": int(len(rows)),
        "first_frame": int(frames[0]),
        "last_frame": int(frames[-1]),
    }
