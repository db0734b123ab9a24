"""meta/stats.json: min/max/mean/std (and count) of every numeric per-frame feature."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dirigent.data import format as fmt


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
    return stats
