"""`check_dataset`: validate a dataset folder against its info.json and the robot model."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from PIL import Image

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.stats import column_array

LIMIT_TOLERANCE = 1e-4  # radians; float32 storage of values that sit exactly on a limit
QUICK_IMAGES_PER_EPISODE = 3
UPGRADE = "run `dirigent data upgrade DIR`"


@dataclasses.dataclass
class CheckReport:
    root: Path
    problems: list[str] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)
    """What is fine but worth knowing (an older layout, a robot copy that differs from the built-in)."""
    episodes: int = 0
    frames: int = 0
    participants: list[str] = dataclasses.field(default_factory=list)
    tasks: list[str] = dataclasses.field(default_factory=list)
    images_checked: int = 0
    action_names: list[str] = dataclasses.field(default_factory=list)
    action_min: np.ndarray | None = None
    action_max: np.ndarray | None = None
    limits: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self, max_problems: int = 50) -> str:
        lines = [
            f"dataset {self.root}",
            f"  episodes: {self.episodes}   frames: {self.frames}   images checked: {self.images_checked}",
            f"  participants ({len(self.participants)}): {', '.join(self.participants)}",
            f"  tasks ({len(self.tasks)}): {', '.join(self.tasks)}",
        ]
        if self.action_min is not None and self.action_max is not None:
            lines.append(f"  {'action':<24} {'min':>9} {'max':>9} {'low':>9} {'high':>9}")
            for i, name in enumerate(self.action_names):
                lo, hi = (
                    (self.limits[0][i], self.limits[1][i]) if self.limits is not None else (np.nan, np.nan)
                )
                out = (
                    " OUT OF LIMITS"
                    if (self.action_min[i] < lo - LIMIT_TOLERANCE)
                    or (self.action_max[i] > hi + LIMIT_TOLERANCE)
                    else ""
                )
                lo_hi = f"{self.action_min[i]:>9.4f} {self.action_max[i]:>9.4f} {lo:>9.4f} {hi:>9.4f}"
                lines.append(f"  {name:<24} {lo_hi}{out}")
        lines += [f"  note: {n}" for n in self.notes]
        if self.problems:
            lines.append(f"PROBLEMS ({len(self.problems)}):")
            lines += [f"  {p}" for p in self.problems[:max_problems]]
            if len(self.problems) > max_problems:
                lines.append(f"  ... and {len(self.problems) - max_problems} more")
        else:
            lines.append("OK: no problems found")
        return "\n".join(lines)


def _expected_type(name: str, feature: dict[str, Any]) -> pa.DataType | None:
    """Arrow type a data-file column must have: index columns are scalars, the others fixed-size lists."""
    if feature["dtype"] == "image":
        return fmt.IMAGE_STRUCT
    base = {"float32": pa.float32(), "int64": pa.int64()}.get(feature["dtype"])
    if base is None or name in fmt.INDEX_COLUMNS:
        return base
    return pa.list_(base, int(feature["shape"][0]))


def check_dataset(root: str | os.PathLike, quick: bool = False, seed: int = 0) -> CheckReport:
    """Run every check; problems are collected, not raised (a dataset that cannot be read at all is one)."""
    report = CheckReport(root=Path(root))
    try:
        _check(report, quick, np.random.default_rng(seed))
    except DatasetError as e:
        report.problems.append(str(e))
    return report


def _check(report: CheckReport, quick: bool, rng: np.random.Generator) -> None:
    root = report.root
    info = fmt.read_info(root)
    fmt.require_current_layout(root, info)
    problems = report.problems
    key = info["image_key"]
    feats = info["features"]
    episodes = fmt.read_episodes(root)
    report.episodes = len(episodes)
    if not episodes:
        raise DatasetError(f"{root}: the dataset is empty (no episodes in {fmt.EPISODES_PATH})")
    report.participants = sorted({ep["participant"] for ep in episodes}, key=fmt.natural_key)
    tasks_table = fmt.read_parquet(root / fmt.TASKS_PATH, "tasks")
    tasks = [str(t) for t in tasks_table.column("task").to_pylist()]
    report.tasks = tasks
    pandas_meta = json.loads((tasks_table.schema.metadata or {}).get(b"pandas", b"{}"))
    if pandas_meta.get("index_columns") != ["task"]:
        problems.append(
            f"{root / fmt.TASKS_PATH}: not indexed by the task string (pandas index_columns "
            f"{pandas_meta.get('index_columns')}; lerobot reads tasks.iloc[i].name); {UPGRADE}"
        )
    missing_ep = [f.name for f in fmt.EPISODES_SCHEMA if f.name not in episodes[0]]
    if missing_ep:
        problems.append(f"{root / fmt.EPISODES_PATH}: columns {missing_ep} missing; {UPGRADE}")
    for field in ("data_files_size_in_mb", "video_files_size_in_mb"):
        if field not in info:
            problems.append(f"{root / fmt.INFO_PATH}: missing field {field!r}; {UPGRADE}")

    names = list(feats["action"]["names"])
    report.action_names = names
    n = len(names)
    if feats["action"]["shape"] != [n]:
        problems.append(f"{root / fmt.INFO_PATH}: action shape {feats['action']['shape']} but {n} names")
    moved = fmt.fields_to_move(root)
    if moved:  # accepted: a dataset written before meta/dirigent.json
        report.notes.append(
            f"{root / fmt.INFO_PATH}: fields {moved} are not lerobot's (it warns and drops them when it "
            f"rewrites info.json); `dirigent data upgrade DIR` moves them to {fmt.DIRIGENT_PATH}"
        )
    if not info.get("robot"):
        report.notes.append(
            f"{root}: no copy of the robot in {fmt.ROBOT_PATH} (written before robots travelled with their "
            f"data): the built-in robot {info['robot_type']!r} is used"
        )
    try:
        from dirigent.data.meta import dataset_robot

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            robot = dataset_robot(root)
        report.notes += [str(w.message) for w in caught]
        if list(robot.action_names) != names:
            problems.append(
                f"{root / fmt.INFO_PATH}: action names differ from robot {robot.name!r}'s "
                f"{list(robot.action_names)}"
            )
        else:
            low, high = robot.limits
            report.limits = (np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64))
    except (KeyError, FileNotFoundError, ValueError) as e:
        problems.append(f"{root / fmt.INFO_PATH}: unknown robot {info['robot_type']!r}: {e}")

    expected_cols = {name: _expected_type(name, f) for name, f in feats.items()}
    ext = feats[key]["info"]["format"]
    shape = feats[key]["shape"]
    amin = np.full(n, np.inf)
    amax = np.full(n, -np.inf)
    next_index = 0
    for ep in episodes:
        e = ep["episode_index"]
        path = root / fmt.data_relpath(e)
        where = f"{path}"
        if ep["dataset_from_index"] != next_index:
            problems.append(
                f"{root / fmt.EPISODES_PATH}: episode {e} starts at index {ep['dataset_from_index']}, "
                f"expected {next_index} (indices not contiguous)"
            )
        next_index = ep["dataset_from_index"] + ep["length"]
        if ep["task"] not in tasks or tasks.index(ep["task"]) != ep["task_index"]:
            problems.append(
                f"{root / fmt.EPISODES_PATH}: episode {e} task {ep['task']!r} not in tasks.parquet"
            )
        try:
            table = fmt.read_parquet(path, "data")
        except DatasetError as err:
            problems.append(str(err))
            continue
        missing = [c for c in expected_cols if c not in table.column_names]
        unexpected = [c for c in table.column_names if c not in expected_cols]
        if missing or unexpected:
            problems.append(f"{where}: columns missing {missing}, not in info.json {unexpected}")
            continue
        for c, want in expected_cols.items():
            have = table.schema.field(c).type
            if want is not None and have != want:
                problems.append(f"{where}: column {c!r} is {have}, info.json says {want}")
        if any(p.startswith(f"{where}: column ") for p in problems):
            continue
        if len(table) != ep["length"]:
            problems.append(f"{where}: {len(table)} rows, the episodes table says {ep['length']}")
            continue
        L = len(table)
        cols = {c: column_array(table, c) for c in fmt.INDEX_COLUMNS}
        if not (cols["episode_index"] == e).all():
            problems.append(f"{where}: row {_first(cols['episode_index'] != e)}: episode_index is not {e}")
        if not (cols["frame_index"] == np.arange(L)).all():
            problems.append(
                f"{where}: row {_first(cols['frame_index'] != np.arange(L))}: frame_index not 0..{L - 1}"
            )
        want_index = np.arange(ep["dataset_from_index"], ep["dataset_from_index"] + L)
        if not (cols["index"] == want_index).all():
            problems.append(f"{where}: row {_first(cols['index'] != want_index)}: index not contiguous")
        if not (cols["task_index"] == ep["task_index"]).all():
            problems.append(
                f"{where}: row {_first(cols['task_index'] != ep['task_index'])}: task_index differs"
            )
        ts = cols["timestamp"]
        if not np.isfinite(ts).all():
            problems.append(f"{where}: row {_first(~np.isfinite(ts))}: timestamp is not finite")
        elif L > 1 and not (np.diff(ts) > 0).all():
            problems.append(f"{where}: row {_first(np.diff(ts) <= 0) + 1}: timestamps not increasing")
        for c in [c for c, f in feats.items() if f["dtype"] == "float32" and c != "timestamp"]:
            v = column_array(table, c).reshape(L, -1)
            bad = ~np.isfinite(v)
            if bad.any():
                r, k = np.argwhere(bad)[0]
                label = names[k] if c == "action" else f"column {k}"
                problems.append(f"{where}: row {r}: {c} {label} is {v[r, k]} ({int(bad.any(1).sum())} rows)")
            elif c == "action":
                amin = np.minimum(amin, v.min(0))
                amax = np.maximum(amax, v.max(0))
        images = table.column(key).combine_chunks()
        data, names_col = images.field("bytes").to_pylist(), images.field("path").to_pylist()
        rows = range(L)
        if quick:
            picks = {0, L - 1} | set(rng.integers(0, L, QUICK_IMAGES_PER_EPISODE).tolist())
            rows = sorted(picks)
        want_format = {"jpg": "JPEG", "png": "PNG"}[ext]
        for r in rows:
            want_name = fmt.frame_name(r, ext)
            if names_col[r] != want_name:
                problems.append(f"{where}: row {r}: image name {names_col[r]!r}, expected {want_name!r}")
            report.images_checked += 1
            if not data[r]:
                problems.append(f"{where}: row {r}: image bytes missing (episode {e}, frame {r})")
                continue
            try:
                with Image.open(io.BytesIO(data[r])) as img:
                    img.load()
                    got = [img.height, img.width, len(img.getbands())]
                    got_format = img.format
            except (OSError, SyntaxError, ValueError) as err:
                problems.append(f"{where}: row {r}: cannot decode image (episode {e}, frame {r}): {err}")
                continue
            if shape is not None and got != shape:
                problems.append(f"{where}: row {r}: image is {got}, info.json says {shape}")
            if got_format != want_format:
                problems.append(f"{where}: row {r}: image is {got_format}, info.json says {ext}")
        report.frames += L

    for what, have in (("total_episodes", len(episodes)), ("total_frames", report.frames)):
        if info.get(what) != have:
            problems.append(f"{root / fmt.INFO_PATH}: {what} is {info.get(what)}, the data has {have}")
    if np.isfinite(amin).all():
        report.action_min, report.action_max = amin, amax
        if report.limits is not None:
            low, high = report.limits
            out = [
                f"{names[i]} [{amin[i]:.4f}, {amax[i]:.4f}] outside [{low[i]:.4f}, {high[i]:.4f}]"
                for i in range(n)
                if amin[i] < low[i] - LIMIT_TOLERANCE or amax[i] > high[i] + LIMIT_TOLERANCE
            ]
            if out:
                problems.append("actions outside the robot's limits: " + "; ".join(out))
    stats_path = root / fmt.STATS_PATH
    if not stats_path.exists():
        problems.append(f"{stats_path}: missing (the writer was not finalized)")
    else:
        stats = json.loads(stats_path.read_text())
        if key not in stats:
            problems.append(f"{stats_path}: no entry for the camera {key!r}; {UPGRADE}")
        count = stats.get("action", {}).get("count", [None])[0]
        if count != report.frames:
            problems.append(
                f"{stats_path}: computed over {count} frames, the data has {report.frames} (stale)"
            )


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])
