"""Align a joint log with camera frames recorded at their own rate."""

from __future__ import annotations

import dataclasses

import numpy as np

from dirigent.data.errors import DatasetError


@dataclasses.dataclass
class SyncResult:
    """Joint values at the kept frames' capture times."""

    values: np.ndarray
    """[K, J] float64 values linearly interpolated at frame_times[kept]."""
    kept: np.ndarray
    """[K] int64 indices (into frame_times) of the frames that have a joint sample within tolerance."""
    dropped: np.ndarray
    """[F-K] int64 indices of the frames farther than tolerance from every joint sample."""
    distance: np.ndarray
    """[F] seconds from each frame to its nearest joint sample."""
    duplicates: int
    """Joint samples merged because they shared a timestamp with the previous one."""

    @property
    def n_kept(self) -> int:
        return len(self.kept)

    @property
    def n_dropped(self) -> int:
        return len(self.dropped)


def synchronize(
    frame_times: np.ndarray,
    joint_times: np.ndarray,
    joint_values: np.ndarray,
    tolerance: float,
    *,
    source: str = "joint log",
    row_base: int = 0,
) -> SyncResult:
    """Interpolate `joint_values` [M, J] (sampled at `joint_times` [M]) at each of `frame_times` [F].

    A frame farther than `tolerance` seconds from its nearest joint sample is dropped (and counted); frames
    just outside the log's time span but within tolerance take the first/last value. Samples that share a
    timestamp are averaged into one. Joint timestamps that go backwards raise a DatasetError naming the row
    (`row_base` is added to the 0-based sample number, e.g. 2 for a CSV line with a header).
    """
    if tolerance < 0:
        raise DatasetError(f"tolerance must be >= 0, got {tolerance}")
    ft = np.asarray(frame_times, dtype=np.float64).reshape(-1)
    jt = np.asarray(joint_times, dtype=np.float64).reshape(-1)
    jv = np.asarray(joint_values, dtype=np.float64)
    if jv.ndim == 1:
        jv = jv[:, None]
    if jv.ndim != 2 or len(jv) != len(jt):
        raise DatasetError(f"{source}: {len(jt)} timestamps but joint values of shape {list(jv.shape)}")
    if len(jt) == 0:
        raise DatasetError(f"{source}: no joint samples")
    for arr, what in ((jt, "timestamp"), (jv, "value")):
        bad = np.argwhere(~np.isfinite(arr))
        if len(bad):
            raise DatasetError(f"{source}: row {int(bad[0][0]) + row_base}: joint {what} is not finite")
    bad = np.flatnonzero(~np.isfinite(ft))
    if len(bad):
        raise DatasetError(f"frame {int(bad[0])}: capture time is {ft[bad[0]]}")
    step = np.diff(jt)
    back = np.flatnonzero(step < 0)
    if len(back):
        i = int(back[0]) + 1
        raise DatasetError(
            f"{source}: row {i + row_base}: joint timestamp {float(jt[i])} goes backwards "
            f"(previous row: {float(jt[i - 1])})"
        )
    dup = step == 0
    duplicates = int(dup.sum())
    if duplicates:
        group = np.concatenate([[0], np.cumsum(~dup)])
        counts = np.bincount(group).astype(np.float64)
        sums = np.zeros((len(counts), jv.shape[1]))
        np.add.at(sums, group, jv)
        jv = sums / counts[:, None]
        jt = jt[np.concatenate([[True], ~dup])]

    right = np.clip(np.searchsorted(jt, ft), 0, len(jt) - 1)
    left = np.clip(right - 1, 0, len(jt) - 1)
    distance = np.minimum(np.abs(ft - jt[left]), np.abs(jt[right] - ft))
    keep = distance <= tolerance + 1e-9  # capture times printed to microseconds
    kept = np.flatnonzero(keep)
    values = np.stack([np.interp(ft[kept], jt, jv[:, j]) for j in range(jv.shape[1])], axis=1)
    return SyncResult(
        values=values.reshape(len(kept), jv.shape[1]),
        kept=kept.astype(np.int64),
        dropped=np.flatnonzero(~keep).astype(np.int64),
        distance=distance,
        duplicates=duplicates,
    )
