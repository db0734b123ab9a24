"""The on-disk layout (LeRobotDataset v3.0, frames embedded in the data files) and small shared readers.

Frames are stored as lerobot stores `dtype: "image"` features: the encoded JPEG/PNG bytes in the frame's row,
as a struct {bytes, path} with the Hugging Face `datasets` Image type in the schema metadata, so that
`LeRobotDataset` (and `datasets`) decode them from any working directory. Datasets written before this
layout kept the frames as files under images/ (`storage: "file"`); `dirigent data upgrade DIR` converts them.

meta/info.json holds lerobot's own fields only (`LEROBOT_INFO_FIELDS`); the dataset's own (camera, image key
and storage, participants, the record of the robot's copy in meta/robot/) are in meta/dirigent.json, and
`read_info` / `write_info` read and write the two as one dict. Datasets written before meta/dirigent.json kept
those fields in info.json: they read the same, and `dirigent data upgrade DIR` moves the fields.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from dirigent.data.errors import DatasetError
from dirigent.utils.io import write_json_atomic

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
# The legacy layout's frame files (read only by `dirigent data upgrade`).
IMAGE_PATH = "images/{image_key}/episode-{episode_index:06d}/frame-{frame_index:06d}.{ext}"
INFO_PATH = "meta/info.json"
# The dataset's own fields (camera, image key and storage, participants, the robot's copy): lerobot warns
# about unknown fields in info.json and drops them when one of its tools rewrites the file.
DIRIGENT_PATH = "meta/dirigent.json"
# The copy of the robot the dataset was recorded for (a dirigent.robots.bundle folder).
ROBOT_PATH = "meta/robot"
# info.json holds lerobot's own fields (its DatasetInfo, v3.0) only; everything else is in DIRIGENT_PATH.
LEROBOT_INFO_FIELDS = (
    "codebase_version",
    "robot_type",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_files_size_in_mb",
    "video_files_size_in_mb",
    "fps",
    "splits",
    "data_path",
    "video_path",
    "features",
)
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
IMAGE_FORMATS = ("jpg", "png")
JPEG_QUALITY = 95
IMAGE_STORAGE = "embedded"
LEGACY_IMAGE_STORAGE = "file"
# lerobot's / datasets' Image storage type: the encoded file bytes and a file name.
IMAGE_STRUCT = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
# Rows per parquet row group: random access to one frame reads one group (~2 MB of JPEG at 256 px).
ROW_GROUP_ROWS = 128
# lerobot's defaults (used only when lerobot itself appends to a dataset).
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200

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
        ("meta/episodes/chunk_index", pa.int64()),
        ("meta/episodes/file_index", pa.int64()),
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
# pandas metadata that makes `pd.read_parquet(tasks)` index the rows by the task string, as lerobot
# reads it (`tasks.iloc[task_index].name`); written by hand so that pandas is not a dependency.
TASKS_PANDAS_METADATA = {
    "index_columns": ["task"],
    "column_indexes": [
        {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": None}
    ],
    "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
         "metadata": None},
    ],
    "creator": {"library": "pyarrow", "version": pa.__version__},
    "pandas_version": "2.2.3",
}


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
    """Arrow schema of a data file: index columns, `action`, the image, then extra float features."""
    fields = [
        pa.field("timestamp", pa.float32()),
        pa.field("frame_index", pa.int64()),
        pa.field("episode_index", pa.int64()),
        pa.field("index", pa.int64()),
        pa.field("task_index", pa.int64()),
        pa.field("action", pa.list_(pa.float32(), n_actions)),
        pa.field(key, IMAGE_STRUCT),
    ]
    fields += [pa.field(name, pa.list_(pa.float32(), width)) for name, width in extras.items()]
    # Only the image column is described: `datasets` takes the other columns' types from Arrow, so this
    # reads the same in datasets 2.x to 4.x.
    hf = {"info": {"features": {key: {"_type": "Image"}}}}
    return pa.schema(fields, metadata={b"huggingface": json.dumps(hf).encode()})


def tasks_table(tasks: list[str]) -> pa.Table:
    """meta/tasks.parquet: task_index and task columns, indexed by the task string for pandas."""
    table = pa.Table.from_pydict({"task_index": list(range(len(tasks))), "task": tasks}, schema=TASKS_SCHEMA)
    return table.replace_schema_metadata({b"pandas": json.dumps(TASKS_PANDAS_METADATA).encode()})


def frame_name(frame_index: int, ext: str) -> str:
    """The file name kept beside each frame's bytes (what lerobot's writer keeps)."""
    return f"frame-{frame_index:06d}.{ext}"


def image_storage(info: dict[str, Any]) -> str:
    return info["features"][info["image_key"]].get("info", {}).get("storage", LEGACY_IMAGE_STORAGE)


def require_current_layout(root: Path, info: dict[str, Any]) -> None:
    """Refuse a dataset whose frames are files (the layout before frames were embedded)."""
    if image_storage(info) != IMAGE_STORAGE:
        raise DatasetError(
            f"{root}: frames are stored as files under images/ (the layout before they were embedded in "
            f"the data files, which lerobot needs); run `dirigent data upgrade {root}` once (it keeps "
            "every frame byte for byte)"
        )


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
                "storage": IMAGE_STORAGE,
                "format": image_format,
                "quality": JPEG_QUALITY if image_format == "jpg" else None,
                "chroma_subsampling": "4:4:4" if image_format == "jpg" else None,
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


def info_file(field: str) -> str:
    """The file (relative to the dataset) that holds an info field: info.json for lerobot's, else ours."""
    return INFO_PATH if field in LEROBOT_INFO_FIELDS else DIRIGENT_PATH


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: not a JSON object")
    return data


def read_info(root: Path) -> dict[str, Any]:
    """info.json and meta/dirigent.json as one dict (lerobot's fields and the dataset's own).

    Datasets written before meta/dirigent.json kept the dataset's own fields in info.json; they read the same
    (`dirigent data upgrade` moves the fields). Where both files hold a field, meta/dirigent.json wins.
    """
    path = root / INFO_PATH
    if not path.exists():
        raise DatasetError(f"{root}: not a dataset ({INFO_PATH} not found)")
    info = _read_json(path)
    version = info.get("codebase_version")
    if version != CODEBASE_VERSION:
        raise DatasetError(f"{path}: codebase_version is {version!r}, expected {CODEBASE_VERSION!r}")
    own = root / DIRIGENT_PATH
    if own.exists():
        info.update(_read_json(own))
    for field in ("fps", "robot_type", "features", "image_key", "camera"):
        if field not in info:
            where = path if field in LEROBOT_INFO_FIELDS or not own.exists() else own
            raise DatasetError(f"{where}: missing field {field!r}")
    return info


def write_info(root: Path, info: dict[str, Any]) -> None:
    """Write `info` (as `read_info` returns it) back: lerobot's fields to info.json, the rest to
    meta/dirigent.json (written first: an interrupted write leaves a dataset that reads the same)."""
    write_json_atomic(root / DIRIGENT_PATH, {k: v for k, v in info.items() if k not in LEROBOT_INFO_FIELDS})
    write_json_atomic(root / INFO_PATH, {k: v for k, v in info.items() if k in LEROBOT_INFO_FIELDS})


def fields_to_move(root: Path) -> list[str]:
    """Fields of info.json that lerobot does not know (a dataset written before meta/dirigent.json)."""
    path = root / INFO_PATH
    return sorted(k for k in _read_json(path) if k not in LEROBOT_INFO_FIELDS) if path.exists() else []


def read_parquet(path: Path, what: str) -> pa.Table:
    if not path.exists():
        raise DatasetError(f"{path}: {what} file not found")
    try:
        return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise DatasetError(f"{path}: unreadable {what} file: {e}") from None


def read_parquet_columns(path: Path, columns: list[str], what: str) -> pa.Table:
    if not path.exists():
        raise DatasetError(f"{path}: {what} file not found")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowInvalid, OSError, KeyError) as e:
        raise DatasetError(f"{path}: unreadable {what} file (columns {columns}): {e}") from None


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
