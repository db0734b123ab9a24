"""`import_recording`: one recording (camera frames + a joint log) -> one synchronised episode."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from dirigent.data.errors import DatasetError
from dirigent.data.sync import synchronize
from dirigent.data.writer import DatasetWriter


@dataclasses.dataclass
class ImportReport:
    """What happened to every frame and joint row of one recording."""

    recording: str
    episode_index: int | None = None
    frames_total: int = 0
    frames_kept: int = 0
    frames_no_joint_sample: int = 0
    """Dropped: farther than `tolerance` from every joint sample."""
    frames_bad: int = 0
    """Skipped with skip_bad: unreadable/missing image, bad capture time or bad extra values."""
    joint_rows_total: int = 0
    joint_rows_bad: int = 0
    """Skipped with skip_bad: non-finite values or a timestamp going backwards."""
    joint_duplicates: int = 0
    """Joint samples averaged with a previous one of the same timestamp."""
    skipped_existing: bool = False
    problems: list[str] = dataclasses.field(default_factory=list)
    """The first few skipped items, with their reasons."""

    @property
    def frames_dropped(self) -> int:
        return self.frames_total - self.frames_kept

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["frames_dropped"] = self.frames_dropped
        return d

    def summary(self) -> str:
        if self.skipped_existing:
            return f"recording {self.recording!r}: already in the dataset, skipped"
        lines = [
            f"recording {self.recording!r} -> episode {self.episode_index}",
            f"  frames: {self.frames_total} read, {self.frames_kept} kept, {self.frames_dropped} dropped "
            f"({self.frames_no_joint_sample} without a joint sample within tolerance, {self.frames_bad} bad)",
            f"  joint rows: {self.joint_rows_total} read, {self.joint_rows_bad} bad skipped, "
            f"{self.joint_duplicates} duplicate timestamps averaged",
        ]
        lines += [f"  skipped: {p}" for p in self.problems[:10]]
        if len(self.problems) > 10:
            lines.append(f"  ... and {len(self.problems) - 10} more")
        return "\n".join(lines)


def reorder_joints(joint_names: Sequence[str], action_names: Sequence[str], source: str) -> np.ndarray:
    """Column order that maps a log's joint columns onto the robot's action order."""
    names = list(joint_names)
    dups = sorted({n for n in names if names.count(n) > 1})
    if dups:
        raise DatasetError(f"{source}: duplicate joint column(s) {dups}")
    unknown = [n for n in names if n not in action_names]
    missing = [n for n in action_names if n not in names]
    if unknown or missing:
        parts = []
        if unknown:
            parts.append(f"unknown joint name(s) {unknown}")
        if missing:
            parts.append(f"missing joint(s) {missing}")
        raise DatasetError(f"{source}: " + "; ".join(parts) + f" (robot joints: {list(action_names)})")
    return np.array([names.index(n) for n in action_names], dtype=np.int64)


def _readable(path: Path) -> str | None:
    """None if the image decodes, else the reason."""
    if not path.exists():
        return "file not found"
    try:
        with Image.open(path) as img:
            img.load()
    except (OSError, SyntaxError, ValueError) as e:
        return f"unreadable ({e})"
    return None


def import_recording(
    writer: DatasetWriter,
    frames: Sequence[np.ndarray | str | os.PathLike] | Iterable[np.ndarray],
    frame_times: np.ndarray,
    joint_times: np.ndarray,
    joint_values: np.ndarray,
    joint_names: Sequence[str],
    participant: str,
    recording: str,
    task: str,
    tolerance: float = 0.05,
    extra: Mapping[str, np.ndarray] | None = None,
    *,
    skip_bad: bool = False,
    frames_source: str = "frames",
    joints_source: str = "joint log",
    joint_row_base: int = 0,
) -> ImportReport:
    """Synchronise a recording and write it as one episode of `writer`.

    frames: one per entry of `frame_times` (arrays or image paths; an iterator is consumed lazily).
    joint_values: [M, J] in the columns named by `joint_names`; reordered to the robot's action order.
    extra: per-frame features aligned with `frames` (name -> [F, D]).
    Bad rows/frames raise a DatasetError naming them, or with `skip_bad=True` are skipped and counted.
    A recording already in the dataset is skipped (`report.skipped_existing`).
    """
    report = ImportReport(recording=recording)
    if writer.has_episode(recording):
        report.skipped_existing = True
        return report
    order = reorder_joints(joint_names, writer.action_names, joints_source)
    ft = np.asarray(frame_times, dtype=np.float64).reshape(-1)
    jt = np.asarray(joint_times, dtype=np.float64).reshape(-1)
    jv = np.asarray(joint_values, dtype=np.float64)
    if jv.ndim != 2 or jv.shape[1] != len(order) or len(jv) != len(jt):
        raise DatasetError(
            f"{joints_source}: joint values must be [{len(jt)}, {len(order)}], got {list(jv.shape)}"
        )
    jv = jv[:, order]
    report.frames_total = len(ft)
    report.joint_rows_total = len(jt)

    good_rows = _check_joint_rows(
        jt, jv, writer.action_names, skip_bad, report, joints_source, joint_row_base
    )
    jt, jv = jt[good_rows], jv[good_rows]
    if len(jt) == 0:
        raise DatasetError(f"{joints_source}: no usable joint rows ({report.joint_rows_bad} bad)")

    frame_list = list(frames) if isinstance(frames, Sequence) else None
    if frame_list is not None and len(frame_list) != len(ft):
        raise DatasetError(f"{frames_source}: {len(frame_list)} frames but {len(ft)} capture times")
    good = np.ones(len(ft), dtype=bool)
    extras = {k: np.asarray(v, dtype=np.float32).reshape(len(ft), -1) for k, v in (extra or {}).items()}

    def bad_frame(i: int, why: str) -> None:
        if not skip_bad:
            raise DatasetError(f"{frames_source}: frame {i}: {why}")
        good[i] = False
        report.frames_bad += 1
        report.problems.append(f"frame {i}: {why}")

    last = -np.inf
    for i, t in enumerate(ft):
        if not np.isfinite(t):
            bad_frame(i, f"capture time is {t}")
        elif t <= last:
            bad_frame(i, f"capture time {float(t)} is not after the previous frame's {float(last)}")
        else:
            last = t
    for name, values in extras.items():
        for i in np.flatnonzero(~np.isfinite(values).all(1)):
            if good[i]:
                bad_frame(int(i), f"extra {name!r} is not finite")
    if skip_bad and frame_list is not None:
        for i, f in enumerate(frame_list):
            if good[i] and not isinstance(f, np.ndarray) and (why := _readable(Path(f))) is not None:
                bad_frame(i, f"{f}: {why}")

    candidates = np.flatnonzero(good)
    sync = synchronize(ft[candidates], jt, jv, tolerance, source=joints_source, row_base=joint_row_base)
    report.joint_duplicates = sync.duplicates
    report.frames_no_joint_sample = sync.n_dropped
    for j in sync.dropped[:5]:
        report.problems.append(
            f"frame {int(candidates[j])}: nearest joint sample {sync.distance[j]:.3f} s away "
            f"(> {tolerance} s)"
        )
    kept = candidates[sync.kept]
    report.frames_kept = len(kept)
    if len(kept) == 0:
        raise DatasetError(
            f"{frames_source}: recording {recording!r}: no frame left after synchronisation "
            f"({report.frames_no_joint_sample} farther than {tolerance} s from the joint log, "
            f"{report.frames_bad} bad)"
        )
    source = frame_list if frame_list is not None else frames
    episode_extra = {k: v[kept] for k, v in extras.items()}
    report.episode_index = writer.add_episode(
        _select(source, kept),
        sync.values.astype(np.float32),
        ft[kept],
        participant=participant,
        recording=recording,
        task=task,
        extra=episode_extra or None,
        report={k: v for k, v in report.as_dict().items() if k not in ("problems", "episode_index")},
    )
    return report


def _check_joint_rows(
    jt: np.ndarray,
    jv: np.ndarray,
    names: Sequence[str],
    skip_bad: bool,
    report: ImportReport,
    source: str,
    row_base: int,
) -> np.ndarray:
    """Mask of usable joint rows; without skip_bad the first bad row raises."""
    good = np.ones(len(jt), dtype=bool)
    last = -np.inf
    for i in range(len(jt)):
        why = None
        if not np.isfinite(jt[i]):
            why = f"timestamp is {jt[i]}"
        elif not np.isfinite(jv[i]).all():
            c = int(np.flatnonzero(~np.isfinite(jv[i]))[0])
            why = f"joint {names[c]!r} is {jv[i, c]}"
        elif jt[i] < last:
            why = f"timestamp {float(jt[i])} goes backwards (previous {float(last)})"
        if why is None:
            last = jt[i]
            continue
        if not skip_bad:
            raise DatasetError(f"{source}: row {i + row_base}: {why}")
        good[i] = False
        report.joint_rows_bad += 1
        report.problems.append(f"{source} row {i + row_base}: {why}")
    return good


def _select(frames: Iterable[Any], kept: np.ndarray) -> Iterator[Any]:
    """Yield only the kept frames, consuming an iterator lazily."""
    want = iter(kept.tolist())
    nxt = next(want, None)
    for i, f in enumerate(frames):
        if nxt is None:
            break
        if i == nxt:
            yield f
            nxt = next(want, None)
