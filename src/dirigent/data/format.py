"""The on-disk layout (LeRobotDataset v3.0 with images stored as files) and small shared readers."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from dirigent.data.errors import DatasetError

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
IMAGE_PATH = "images/{image_key}/episode-{episode_index:06d}/frame-{frame_index:06d}.{ext}"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
IMAGE_FORMATS = ("jpg", "png")
JPEG_QUALITY = 95

# Columns every frame row has, in order (LeRobot's DEFAULT_FEATURES).
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
RESERVED = set(INDEX_COLUMNS) | {"action"}

EPISODES_SCHEMA = pa.schema(
    [
        ("episode_index", pa.int64()),
        ("length", pa.int64()),
        ("dataset_from_index", pa.int64()),
        ("dataset_to_index", pa.int64()),
        ("data/chunk_index", pa.int64()),
        ("data/file_index", pa.int64()),
        ("tasks", pa.list_(pa.string())),
        ("task_index", pa.int64()),
        ("task", pa.string()),
        ("participant", pa.string()),
        ("recording", pa.string()),
        ("start_time", pa.float64()),
        ("frames_dropped", pa.int64()),
        ("report", pa.string()),
    ]
)
TASKS_SCHEMA = pa.schema([("task_index", pa.int64()), ("task", pa.string())])


def image_key(camera: str) -> str:
    return f"observation.images.{camera}"


def chunk_file(episode_index: int) -> tuple[int, int]:
    """One data file per episode: chunk = episode // 1000, file = episode % 1000."""
    return episode_index // CHUNKS_SIZE, episode_index % CHUNKS_SIZE


def data_relpath(episode_index: int) -> str:
    chunk, file = chunk_file(episode_index)
    return DATA_PATH.format(chunk_index=chunk, file_index=file)


def image_dir_relpath(key: str, episode_index: int) -> str:
    return f"images/{key}/episode-{episode_index:06d}"


def image_relpath(key: str, episode_index: int, frame_index: int, ext: str) -> str:
    return IMAGE_PATH.format(image_key=key, episode_index=episode_index, frame_index=frame_index, ext=ext)


def frame_schema(n_actions: int, key: str, extras: dict[str, int]) -> pa.Schema:
    """Arrow schema of a data file: index columns, `action`, the image path, then extra float features."""
    fields = [
        pa.field("timestamp", pa.float32()),
        pa.field("frame_index", pa.int64()),
        pa.field("episode_index", pa.int64()),
        pa.field("index", pa.int64()),
        pa.field("task_index", pa.int64()),
        pa.field("action", pa.list_(pa.float32(), n_actions)),
        pa.field(key, pa.string()),
    ]
    fields += [pa.field(name, pa.list_(pa.float32(), width)) for name, width in extras.items()]
    return pa.schema(fields)


def features_dict(
    action_names: list[str],
    key: str,
    image_shape: list[int] | None,
    image_format: str,
    extras: dict[str, int],
) -> dict[str, Any]:
    """The `features` block of info.json."""
    feats: dict[str, Any] = {
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
        "action": {"dtype": "float32", "shape": [len(action_names)], "names": list(action_names)},
        key: {
            "dtype": "image",
            "shape": image_shape,
            "names": ["height", "width", "channels"],
            "info": {
                "storage": "file",
                "format": image_format,
                "quality": JPEG_QUALITY if image_format == "jpg" else None,
                "chroma_subsampling": "4:4:4" if image_format == "jpg" else None,
                "path": IMAGE_PATH,
            },
        },
    }
    for name, width in extras.items():
        feats[name] = {"dtype": "float32", "shape": [width], "names": None}
    return feats


def extra_features(info: dict[str, Any]) -> dict[str, int]:
    """Extra per-frame float features recorded in info.json (name -> width), in file order."""
    key = info["image_key"]
    return {
        name: int(f["shape"][0])
        for name, f in info["features"].items()
        if name not in RESERVED and name != key
    }


def read_info(root: Path) -> dict[str, Any]:
    path = root / INFO_PATH
    if not path.exists():
        raise DatasetError(f"{root}: not a dataset ({INFO_PATH} not found)")
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    version = info.get("codebase_version")
    if version != CODEBASE_VERSION:
        raise DatasetError(f"{path}: codebase_version is {version!r}, expected {CODEBASE_VERSION!r}")
    for field in ("fps", "robot_type", "features", "image_key", "camera"):
        if field not in info:
            raise DatasetError(f"{path}: missing field {field!r}")
    return info


def read_parquet(path: Path, what: str) -> pa.Table:
    if not path.exists():
        raise DatasetError(f"{path}: {what} file not found")
    try:
        return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise DatasetError(f"{path}: unreadable {what} file: {e}") from None


def read_episodes(root: Path) -> list[dict[str, Any]]:
    """Committed episodes (an absent file means none yet)."""
    path = root / EPISODES_PATH
    if not path.exists():
        return []
    rows = read_parquet(path, "episodes").to_pylist()
    for i, row in enumerate(rows):
        if row["episode_index"] != i:
            raise DatasetError(f"{path}: row {i} has episode_index {row['episode_index']}, expected {i}")
    return rows


def natural_key(text: str) -> list[Any]:
    """Sort key that orders "p2" before "p10"."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]
