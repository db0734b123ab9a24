"""`DatasetWriter`: append episodes to a LeRobotDataset v3.0 folder, atomically and resumably.

An episode counts only once its data file (frames embedded) and its row in the episodes table are both
written; each is written under a temporary name and renamed, and the episodes table is renamed last (the
commit). Re-opening a folder removes what an interrupted episode left behind and appends after the last
committed episode.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.stats import compute_stats
from dirigent.utils.io import atomic_path, write_json_atomic


class RobotLike(Protocol):
    name: str
    action_names: list[str]


def resolve_robot(robot: RobotLike | str) -> RobotLike:
    if isinstance(robot, str):
        from dirigent.robots import load_robot

        try:
            return load_robot(robot)
        except (KeyError, FileNotFoundError, ValueError) as e:
            raise DatasetError(f"unknown robot {robot!r}: {e}") from None
    return robot


FrameSource = Iterable[np.ndarray | str | os.PathLike]


class DatasetWriter:
    """Write episodes of (frame, action) pairs. Use as a context manager or call `finalize()`."""

    _lock_fh = None

    def __init__(
        self,
        root: str | os.PathLike,
        robot: RobotLike | str,
        fps: float,
        camera: str = "left_eye",
        image_format: str = "jpg",
    ) -> None:
        self.root = Path(root)
        self.robot = resolve_robot(robot)
        self.action_names = list(self.robot.action_names)
        if image_format not in fmt.IMAGE_FORMATS:
            raise DatasetError(f"image_format must be one of {fmt.IMAGE_FORMATS}, got {image_format!r}")
        if not fps or fps <= 0:
            raise DatasetError(f"fps must be positive, got {fps!r}")
        self.fps = float(fps)
        self.camera = camera
        self.image_key = fmt.image_key(camera)
        self.image_format = image_format
        self.image_shape: list[int] | None = None
        self.extras: dict[str, int] | None = None
        self.recovered: list[str] = []
        self.robot_record: dict[str, Any] | None = None
        """meta/dirigent.json's record of the robot's copy in meta/robot/ (dirigent.robots.bundle)."""
        (self.root / "meta").mkdir(parents=True, exist_ok=True)
        self.episodes: list[dict[str, Any]] = []
        self._lock()
        try:
            if (self.root / fmt.INFO_PATH).exists():
                self._open_existing()
            self._clean_partial()
            self._copy_robot()
            self._write_info()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ opening
    def _lock(self) -> None:
        self._lock_fh = open(self.root / "meta" / ".writer.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(self._lock_fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_fh.close()
            self._lock_fh = None
            raise DatasetError(f"{self.root}: another DatasetWriter has this dataset open") from None

    def _open_existing(self) -> None:
        info = fmt.read_info(self.root)
        fmt.require_current_layout(self.root, info)
        path = self.root / fmt.INFO_PATH
        checks = [
            ("robot_type", info["robot_type"], self.robot.name),
            ("fps", float(info["fps"]), self.fps),
            ("camera", info["camera"], self.camera),
            ("image format", info["features"][info["image_key"]]["info"]["format"], self.image_format),
            ("action names", info["features"]["action"]["names"], self.action_names),
        ]
        for what, have, want in checks:
            if have != want:
                raise DatasetError(f"{path}: existing dataset has {what} {have!r}, writer was given {want!r}")
        self.image_shape = info["features"][self.image_key]["shape"]
        self.robot_record = info.get("robot")
        self.episodes = fmt.read_episodes(self.root)
        if self.episodes:
            self.extras = fmt.extra_features(info)
        for ep in self.episodes:
            data = self.root / fmt.data_relpath(ep["episode_index"])
            if not data.exists():
                raise DatasetError(
                    f"{self.root}: committed episode {ep['episode_index']} ({ep['recording']!r}) is missing "
                    f"{data}; the dataset is damaged"
                )

    def _clean_partial(self) -> None:
        """Remove files of episodes that were being written when a previous run stopped."""
        n = len(self.episodes)
        data_root = self.root / "data"
        if data_root.is_dir():
            for f in sorted(data_root.glob("chunk-*/*")):
                stem = f.name
                ok = stem.startswith("file-") and stem.endswith(".parquet") and stem[5:-8].isdigit()
                ok = ok and f.parent.name[6:].isdigit()
                idx = int(f.parent.name[6:]) * fmt.CHUNKS_SIZE + int(stem[5:-8]) if ok else None
                if idx is None or idx >= n:
                    self.recovered.append(str(f.relative_to(self.root)))
                    f.unlink()
        for f in (self.root / "meta").rglob(".*.tmp"):
            f.unlink()
        if self.recovered:
            print(
                f"{self.root}: removed {len(self.recovered)} leftover file(s) of an interrupted episode: "
                + ", ".join(self.recovered[:5]),
                file=sys.stderr,
            )

    def _copy_robot(self) -> None:
        """Write meta/robot/, the copy of the robot the dataset is recorded for (every robot, built-in ones
        too: docs/architecture.md), or check that the copy already there is of the writer's robot."""
        if getattr(self.robot, "spec", None) is None:  # a stand-in with names only: nothing to copy
            return
        from dirigent.robots import bundle

        dest = self.root / fmt.ROBOT_PATH
        try:
            have = self.robot_record
            if have and have.get("bundle"):
                want = bundle.content_sha(bundle.bundle_files(self.robot))
                if want != have.get("sha256"):
                    raise DatasetError(
                        f"{self.root / fmt.DIRIGENT_PATH}: the dataset's copy of robot {self.robot.name!r} "
                        f"({fmt.ROBOT_PATH}, sha256 {str(have.get('sha256'))[:12]}) is another version than "
                        f"the writer's ({self.robot.spec.path}, sha256 {want[:12]}); write into a new folder"
                    )
                bundle.check_bundle(self.root / have["bundle"], have.get("sha256"), have.get("files"))
                return
            bundle.write_bundle(self.robot, dest)
        except bundle.BundleError as e:
            raise DatasetError(str(e)) from None
        self.robot_record = bundle.bundle_record(dest, self.root)

    # ------------------------------------------------------------------ queries
    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    @property
    def num_frames(self) -> int:
        return self.episodes[-1]["dataset_to_index"] if self.episodes else 0

    def has_episode(self, recording: str) -> bool:
        """True if a committed episode came from `recording` (recorders skip it on resume)."""
        return any(ep["recording"] == recording for ep in self.episodes)

    def tasks(self) -> list[str]:
        """Task names; the position is the task_index (order of first appearance)."""
        seen: dict[str, int] = {}
        for ep in self.episodes:
            seen.setdefault(ep["task"], len(seen))
        return list(seen)

    # ------------------------------------------------------------------ writing
    def add_episode(
        self,
        frames: FrameSource,
        actions: np.ndarray,
        timestamps: np.ndarray,
        participant: str,
        recording: str,
        task: str,
        extra: Mapping[str, np.ndarray] | None = None,
        report: Mapping[str, Any] | None = None,
    ) -> int:
        """Write one episode and return its episode_index.

        frames: HxWx3 uint8 arrays or image file paths (copied when already in the dataset's format).
        actions: [T, n_actions] in the robot's action order; timestamps: [T] seconds, strictly increasing
        (stored relative to the first frame; the absolute start goes to the episode row).
        extra: optional per-frame float features, name -> [T, D]. report: what an importer wants kept with
        the episode (e.g. {"frames_dropped": 3}).
        """
        if self._lock_fh is None:
            raise DatasetError(f"{self.root}: writer is closed")
        where = f"{self.root}: episode {len(self.episodes)} (recording {recording!r})"
        for name, value in (("participant", participant), ("recording", recording), ("task", task)):
            if not isinstance(value, str) or not value:
                raise DatasetError(f"{where}: {name} must be a non-empty string, got {value!r}")
        if self.has_episode(recording):
            raise DatasetError(f"{where}: recording {recording!r} is already in the dataset")
        actions = self._check_actions(actions, where)
        length = len(actions)
        ts = self._check_timestamps(timestamps, length, where)
        extras = self._check_extra(extra or {}, length, where)
        ep = len(self.episodes)
        tasks = self.tasks()
        task_index = tasks.index(task) if task in tasks else len(tasks)
        start = self.num_frames

        encoded, shape = self._encode_frames(frames, length, where)
        if self.image_shape is not None and shape != self.image_shape:
            raise DatasetError(f"{where}: frames are {shape}, the dataset's are {self.image_shape}")
        names = [fmt.frame_name(i, self.image_format) for i in range(length)]

        cols: dict[str, pa.Array] = {
            "timestamp": pa.array((ts - ts[0]).astype(np.float32)),
            "frame_index": pa.array(np.arange(length, dtype=np.int64)),
            "episode_index": pa.array(np.full(length, ep, dtype=np.int64)),
            "index": pa.array(np.arange(start, start + length, dtype=np.int64)),
            "task_index": pa.array(np.full(length, task_index, dtype=np.int64)),
            "action": _fixed_list(actions),
            self.image_key: pa.StructArray.from_arrays(
                [pa.array(encoded, pa.binary()), pa.array(names, pa.string())], fields=list(fmt.IMAGE_STRUCT)
            ),
        }
        for name, values in extras.items():
            cols[name] = _fixed_list(values)
        schema = fmt.frame_schema(
            len(self.action_names), self.image_key, {k: v.shape[1] for k, v in extras.items()}
        )
        table = pa.Table.from_arrays(list(cols.values()), schema=schema)
        data_path = self.root / fmt.data_relpath(ep)
        with atomic_path(data_path) as tmp:
            write_data_file(table, tmp, self.image_key)

        chunk, file = fmt.chunk_file(ep)
        report = dict(report or {})
        row = {
            "episode_index": ep,
            "length": length,
            "dataset_from_index": start,
            "dataset_to_index": start + length,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "tasks": [task],
            "task_index": task_index,
            "task": task,
            "participant": participant,
            "recording": recording,
            "start_time": float(ts[0]),
            "frames_dropped": int(report.get("frames_dropped", 0)),
            "report": json.dumps(report, sort_keys=True, default=_json_default),
        }
        self.image_shape = shape
        self.extras = {k: v.shape[1] for k, v in extras.items()}
        self._commit(self.episodes + [row])
        return ep

    def _check_actions(self, actions: np.ndarray, where: str) -> np.ndarray:
        a = np.asarray(actions)
        n = len(self.action_names)
        if a.ndim != 2 or a.shape[1] != n:
            raise DatasetError(
                f"{where}: actions must be [T, {n}] ({self.robot.name}), got shape {list(a.shape)}"
            )
        if len(a) == 0:
            raise DatasetError(f"{where}: episode has no frames")
        a = a.astype(np.float32)
        bad = ~np.isfinite(a)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise DatasetError(
                f"{where}: action row {r}, {self.action_names[c]!r} is {a[r, c]} "
                f"({int(bad.any(1).sum())} bad rows)"
            )
        return a

    def _check_timestamps(self, timestamps: np.ndarray, length: int, where: str) -> np.ndarray:
        ts = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        if len(ts) != length:
            raise DatasetError(f"{where}: {len(ts)} timestamps for {length} actions")
        bad = np.flatnonzero(~np.isfinite(ts))
        if len(bad):
            raise DatasetError(f"{where}: timestamp of frame {bad[0]} is {ts[bad[0]]}")
        back = np.flatnonzero(np.diff(ts) <= 0)
        if len(back):
            i = back[0] + 1
            raise DatasetError(f"{where}: timestamps not increasing at frame {i} ({ts[i]} after {ts[i - 1]})")
        return ts

    def _check_extra(self, extra: Mapping[str, np.ndarray], length: int, where: str) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for name, values in extra.items():
            if name in fmt.RESERVED or name == self.image_key or not name:
                raise DatasetError(f"{where}: extra feature name {name!r} is reserved")
            v = np.asarray(values, dtype=np.float32)
            v = v.reshape(len(v), -1) if v.ndim != 2 else v
            if len(v) != length:
                raise DatasetError(f"{where}: extra {name!r} has {len(v)} rows for {length} frames")
            bad = ~np.isfinite(v)
            if bad.any():
                r, c = np.argwhere(bad)[0]
                raise DatasetError(f"{where}: extra {name!r} row {r}, column {c} is {v[r, c]}")
            out[name] = v
        if self.extras is not None:
            have = {k: v.shape[1] for k, v in out.items()}
            if have != self.extras:
                raise DatasetError(f"{where}: extra features {have} differ from the dataset's {self.extras}")
        return out

    def _encode_frames(self, frames: FrameSource, length: int, where: str) -> tuple[list[bytes], list[int]]:
        ext = self.image_format
        encoded: list[bytes] = []
        shape: list[int] | None = None
        for i, frame in enumerate(frames):
            if i >= length:
                raise DatasetError(f"{where}: more frames than the {length} actions")
            if isinstance(frame, np.ndarray):
                if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
                    raise DatasetError(
                        f"{where}: frame {i} must be an HxWx3 uint8 array, "
                        f"got {frame.dtype} {list(frame.shape)}"
                    )
                fshape = list(frame.shape)
                data = encode_image(Image.fromarray(frame), ext)
            else:
                data, fshape = _read_image_file(Path(frame), ext, f"{where}: frame {i}")
            if shape is None:
                shape = fshape
            elif fshape != shape:
                raise DatasetError(f"{where}: frame {i} is {fshape}, earlier frames are {shape}")
            encoded.append(data)
        if len(encoded) != length:
            raise DatasetError(f"{where}: {len(encoded)} frames for {length} actions")
        assert shape is not None
        return encoded, shape

    def _commit(self, episodes: list[dict[str, Any]]) -> None:
        table = pa.Table.from_pylist(episodes, schema=fmt.EPISODES_SCHEMA)
        with atomic_path(self.root / fmt.EPISODES_PATH) as tmp:
            pq.write_table(table, tmp)
        self.episodes = episodes
        self._write_info()

    def _write_info(self) -> None:
        tasks = self.tasks()
        with atomic_path(self.root / fmt.TASKS_PATH) as tmp:
            pq.write_table(fmt.tasks_table(tasks), tmp)
        n_ep = len(self.episodes)
        info = {
            "codebase_version": fmt.CODEBASE_VERSION,
            "robot_type": self.robot.name,
            "fps": self.fps,
            "camera": self.camera,
            "image_key": self.image_key,
            "image_storage": {"storage": fmt.IMAGE_STORAGE, "format": self.image_format},
            "total_episodes": n_ep,
            "total_frames": self.num_frames,
            "total_tasks": len(tasks),
            "total_participants": len({ep["participant"] for ep in self.episodes}),
            "chunks_size": fmt.CHUNKS_SIZE,
            "data_files_size_in_mb": fmt.DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": fmt.VIDEO_FILES_SIZE_IN_MB,
            "data_path": fmt.DATA_PATH,
            "video_path": None,
            "splits": {"train": f"0:{n_ep}"},
            "features": fmt.features_dict(
                self.action_names, self.image_key, self.image_shape, self.image_format, self.extras or {}
            ),
        }
        if self.robot_record is not None:
            info["robot"] = self.robot_record
        fmt.write_info(self.root, info)  # lerobot's fields to info.json, the rest to meta/dirigent.json

    # ------------------------------------------------------------------ closing
    def finalize(self) -> dict[str, Any]:
        """Recompute meta/stats.json and meta/info.json from the committed episodes; release the dataset."""
        if not self.episodes:
            self.close()
            raise DatasetError(f"{self.root}: no episodes were written; the dataset is empty")
        self._write_info()
        stats = compute_stats(self.root)
        write_json_atomic(self.root / fmt.STATS_PATH, stats)
        info = fmt.read_info(self.root)
        self.close()
        return info

    def close(self) -> None:
        if self._lock_fh is not None:
            fcntl.flock(self._lock_fh, fcntl.LOCK_UN)
            self._lock_fh.close()
            self._lock_fh = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None and self._lock_fh is not None and self.episodes:
            self.finalize()
        else:
            self.close()

    def __del__(self) -> None:
        self.close()


def _fixed_list(values: np.ndarray) -> pa.FixedSizeListArray:
    v = np.ascontiguousarray(values, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), type=pa.list_(pa.float32(), v.shape[1]))


def write_data_file(table: pa.Table, path: Path, key: str) -> None:
    """One episode's rows; row groups of ROW_GROUP_ROWS frames so that one frame can be read on its own.

    The frames' column gets no min/max statistics and no dictionary (either would store frames twice).
    """
    others = [c for c in table.column_names if c != key]
    pq.write_table(
        table, path, row_group_size=fmt.ROW_GROUP_ROWS, write_statistics=others, use_dictionary=others
    )


def encode_image(img: Image.Image, ext: str) -> bytes:
    buf = io.BytesIO()
    if ext == "jpg":
        # 4:4:4 chroma: at 256 px the size cost is small and skin/clothing colours stay sharp.
        img.save(buf, format="JPEG", quality=fmt.JPEG_QUALITY, subsampling=0)
    else:
        img.save(buf, format="PNG")
    return buf.getvalue()


def _read_image_file(src: Path, ext: str, where: str) -> tuple[bytes, list[int]]:
    """The bytes to store for an image file (as they are, or re-encoded); fully decoded to prove it reads."""
    if not src.exists():
        raise DatasetError(f"{where}: image file {src} not found")
    try:
        data = src.read_bytes()
        with Image.open(io.BytesIO(data)) as img:
            img.load()
            fmt_name = img.format
            if img.mode != "RGB":
                img = img.convert("RGB")
                fmt_name = None
            shape = [img.height, img.width, 3]
            same = (ext == "jpg" and fmt_name == "JPEG") or (ext == "png" and fmt_name == "PNG")
            if not same:
                data = encode_image(img, ext)
    except (OSError, SyntaxError, ValueError) as e:
        raise DatasetError(f"{where}: cannot read image {src}: {e}") from None
    return data, shape


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)
