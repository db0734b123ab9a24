"""meta/stats.json: min/max/mean/std (and count) of every numeric per-frame feature, and of the camera.

The camera entry is lerobot's: per-channel statistics of pixel values in [0, 1], shaped [3, 1, 1], over a
sample of each episode's frames (lerobot's sample size), with quantiles q01 .. q99.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dirigent.data import format as fmt
from dirigent.data.images import decode_image, read_episode_images

IMAGE_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)


def column_array(table: pa.Table, name: str) -> np.ndarray:
    """A numeric column as numpy: scalars -> [N], fixed-size lists -> [N, D]."""
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        width = col.type.list_size
        return col.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
    return col.to_numpy(zero_copy_only=False)


def compute_stats(root: Path) -> dict[str, dict[str, Any]]:
    """One pass over the data files, accumulated in float64 (population std, as LeRobot)."""
    info = fmt.read_info(root)
    episodes = fmt.read_episodes(root)
    key = info["image_key"]
    names = [n for n, f in info["features"].items() if n != key and f["dtype"] in ("float32", "int64")]
    acc: dict[str, dict[str, np.ndarray]] = {}
    for ep in episodes:
        table = pq.read_table(root / fmt.data_relpath(ep["episode_index"]), columns=names)
        for name in names:
            v = column_array(table, name).astype(np.float64)
            v = v.reshape(len(v), -1)
            a = acc.setdefault(
                name,
                {
                    "min": np.full(v.shape[1], np.inf),
                    "max": np.full(v.shape[1], -np.inf),
                    "mean": np.zeros(v.shape[1]),
                    "m2": np.zeros(v.shape[1]),
                    "n": np.zeros(1),
                },
            )
            a["min"] = np.minimum(a["min"], v.min(0))
            a["max"] = np.maximum(a["max"], v.max(0))
            # Chan et al.'s pairwise update: no cancellation for large-offset columns such as `index`.
            n_a, n_b = a["n"][0], float(len(v))
            mean_b = v.mean(0)
            delta = mean_b - a["mean"]
            total = n_a + n_b
            a["mean"] = a["mean"] + delta * (n_b / total)
            a["m2"] = a["m2"] + ((v - mean_b) ** 2).sum(0) + delta * delta * (n_a * n_b / total)
            a["n"][0] = total
    stats: dict[str, dict[str, Any]] = {}
    for name, a in acc.items():
        n = float(a["n"][0])
        mean = a["mean"]
        var = a["m2"] / n
        stats[name] = {
            "min": a["min"].tolist(),
            "max": a["max"].tolist(),
            "mean": mean.tolist(),
            "std": np.sqrt(var).tolist(),
            "count": [int(n)],
        }
    stats[key] = image_stats(root, key, episodes)
    return stats


def sample_indices(length: int) -> np.ndarray:
    """Frames of an episode to sample, as lerobot's compute_stats: length**0.75 clipped to [100, 10000]."""
    n = max(min(100, length), min(int(length**0.75), 10_000))
    return np.round(np.linspace(0, length - 1, n)).astype(int)


def image_stats(root: Path, key: str, episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-channel stats of sampled frames from exact 256-bin histograms (pixels are uint8)."""
    hist = np.zeros((3, 256), dtype=np.int64)
    count = 0
    for ep in episodes:
        path = root / fmt.data_relpath(ep["episode_index"])
        frames = read_episode_images(path, key)
        for i in sample_indices(len(frames)):
            img = decode_image(frames[i], None, f"{path}: row {i}")
            if max(img.shape[:2]) >= 300:  # lerobot's auto_downsample_height_width
                step = int(max(img.shape[:2]) / 150)
                img = img[::step, ::step]
            for c in range(3):
                hist[c] += np.bincount(img[..., c].reshape(-1), minlength=256)
            count += 1
    values = np.arange(256, dtype=np.float64) / 255.0
    total = hist.sum(1, keepdims=True).astype(np.float64)
    mean = (hist * values).sum(1) / total[:, 0]
    var = (hist * (values[None] - mean[:, None]) ** 2).sum(1) / total[:, 0]
    cdf = np.cumsum(hist, 1) / total

    def per_channel(v: np.ndarray) -> list:
        return np.asarray(v, dtype=np.float64).reshape(3, 1, 1).tolist()

    out: dict[str, Any] = {
        "min": per_channel([values[np.flatnonzero(h)[0]] for h in hist]),
        "max": per_channel([values[np.flatnonzero(h)[-1]] for h in hist]),
        "mean": per_channel(mean),
        "std": per_channel(np.sqrt(var)),
        "count": [count],
    }
    for q in IMAGE_QUANTILES:
        out[f"q{round(q * 100):02d}"] = per_channel([values[np.searchsorted(cdf[c], q)] for c in range(3)])
    return out
