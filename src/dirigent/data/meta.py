"""`load_meta`: everything about a dataset except the pixels (splits, evaluation, the reader)."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.images import FrameStore, decode_image, read_episode_images
from dirigent.data.stats import column_array


@dataclasses.dataclass
class DatasetMeta:
    """A dataset's metadata and per-frame labels; arrays are indexed by the global frame `index`."""

    root: Path
    info: dict[str, Any]
    episodes: list[dict[str, Any]]
    tasks: list[str]
    """Task names; position = task_index."""
    stats: dict[str, Any] | None
    frame_episode: np.ndarray
    """[N] int64 episode_index of each frame."""
    frame_index: np.ndarray
    """[N] int64 position of each frame in its episode."""
    frame_participant: np.ndarray
    """[N] str participant of each frame."""
    frame_task: np.ndarray
    """[N] str task name of each frame."""
    _columns: dict[str, np.ndarray] = dataclasses.field(default_factory=dict, repr=False)
    _frames: FrameStore | None = dataclasses.field(default=None, repr=False)

    @property
    def robot(self) -> str:
        """The robot's name (info.json `robot_type`); `dataset_robot(meta)` gives the robot itself."""
        return self.info["robot_type"]

    @property
    def robot_record(self) -> dict[str, Any] | None:
        """meta/dirigent.json's record of the robot's copy (meta/robot/), None for a dataset without one."""
        return self.info.get("robot")

    @property
    def action_names(self) -> list[str]:
        return list(self.info["features"]["action"]["names"])

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    @property
    def image_key(self) -> str:
        return self.info["image_key"]

    @property
    def camera(self) -> str:
        return self.info["camera"]

    @property
    def n_frames(self) -> int:
        return len(self.frame_episode)

    @property
    def n_episodes(self) -> int:
        return len(self.episodes)

    @property
    def participants(self) -> list[str]:
        """Participant ids in natural order ("p2" before "p10"); fold k leaves out participants[k]."""
        return sorted({ep["participant"] for ep in self.episodes}, key=fmt.natural_key)

    @property
    def extra_features(self) -> dict[str, int]:
        return fmt.extra_features(self.info)

    def episode_start(self) -> np.ndarray:
        """[N] int64 global index of the first frame of each frame's episode."""
        starts = np.array([ep["dataset_from_index"] for ep in self.episodes], dtype=np.int64)
        return starts[self.frame_episode]

    def data_files(self) -> list[Path]:
        return [self.root / fmt.data_relpath(ep["episode_index"]) for ep in self.episodes]

    def read_column(self, name: str) -> np.ndarray:
        """A numeric per-frame column of the whole dataset, read once: [N] or [N, D]."""
        if name in self._columns:
            return self._columns[name]
        if name not in self.info["features"]:
            raise DatasetError(f"{self.root}: no feature {name!r}; have {sorted(self.info['features'])}")
        if name == self.image_key:
            raise DatasetError(f"{self.root}: {name!r} holds images; use episode_images() or image()")
        parts = []
        for ep, path in zip(self.episodes, self.data_files(), strict=True):
            table = fmt.read_parquet_columns(path, [name], "data")
            if len(table) != ep["length"]:
                raise DatasetError(f"{path}: {len(table)} rows, episodes table says {ep['length']}")
            parts.append(column_array(table, name))
        out = np.concatenate(parts)
        out.setflags(write=False)  # memoised and shared: callers copy before changing it
        self._columns[name] = out
        return out

    def episode_images(self, episode_index: int) -> list[bytes]:
        """The encoded frames (JPEG/PNG bytes) of one episode, in frame order."""
        ep = self.episodes[episode_index]
        path = self.root / fmt.data_relpath(episode_index)
        frames = read_episode_images(path, self.image_key)
        if len(frames) != ep["length"]:
            raise DatasetError(f"{path}: {len(frames)} rows, episodes table says {ep['length']}")
        return frames

    def image_bytes(self, index: int) -> bytes:
        """The encoded frame `index` (global), read with its parquet row group."""
        if self._frames is None:
            starts = np.array([ep["dataset_from_index"] for ep in self.episodes], dtype=np.int64)
            self._frames = FrameStore(self.data_files(), starts, self.image_key)
        return self._frames.get(int(index))

    def image(self, index: int, size: int | None = None) -> np.ndarray:
        """Frame `index` (global) as uint8 [H, W, 3] at full resolution, or resized to size x size."""
        where = f"{self.root}: frame {index} (episode {int(self.frame_episode[index])})"
        return decode_image(self.image_bytes(index), size, where)


def load_meta(root: str | os.PathLike) -> DatasetMeta:
    """Read info, episodes, tasks and stats; build per-frame label arrays without touching any image."""
    root = Path(root)
    info = fmt.read_info(root)
    fmt.require_current_layout(root, info)
    episodes = fmt.read_episodes(root)
    if not episodes:
        raise DatasetError(f"{root}: the dataset is empty (no episodes in {fmt.EPISODES_PATH})")
    expected = 0
    for ep in episodes:
        if ep["dataset_from_index"] != expected or ep["dataset_to_index"] != expected + ep["length"]:
            raise DatasetError(
                f"{root / fmt.EPISODES_PATH}: episode {ep['episode_index']} covers "
                f"[{ep['dataset_from_index']}, {ep['dataset_to_index']}), expected [{expected}, "
                f"{expected + ep['length']})"
            )
        expected += ep["length"]
    tasks_table = fmt.read_parquet(root / fmt.TASKS_PATH, "tasks")
    tasks = [str(t) for t in tasks_table.column("task").to_pylist()]
    stats_path = root / fmt.STATS_PATH
    stats = json.loads(stats_path.read_text()) if stats_path.exists() else None
    lengths = np.array([ep["length"] for ep in episodes], dtype=np.int64)
    frame_episode = np.repeat(np.arange(len(episodes), dtype=np.int64), lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    frame_index = np.arange(int(lengths.sum()), dtype=np.int64) - np.repeat(starts, lengths)
    participants = np.array([ep["participant"] for ep in episodes], dtype=str)
    task_names = np.array([ep["task"] for ep in episodes], dtype=str)
    return DatasetMeta(
        root=root,
        info=info,
        episodes=episodes,
        tasks=tasks,
        stats=stats,
        frame_episode=frame_episode,
        frame_index=frame_index,
        frame_participant=participants[frame_episode],
        frame_task=task_names[frame_episode],
    )


def dataset_robot(meta: DatasetMeta | str | os.PathLike) -> Any:
    """The robot a dataset was recorded for: its copy in meta/robot/ (checked against the recorded sha256),
    or, for a dataset without one, the built-in robot of its `robot_type` (`dirigent.robots.bundle.
    recorded_robot`). Works from the dataset folder alone, wherever the robot's spec file was."""
    from dirigent.robots.bundle import recorded_robot

    if not isinstance(meta, DatasetMeta):
        root = Path(meta)
        info = fmt.read_info(root)
    else:
        root, info = meta.root, meta.info
    where = root / (fmt.DIRIGENT_PATH if info.get("robot") else fmt.INFO_PATH)
    try:
        return recorded_robot(info["robot_type"], info.get("robot"), root, str(where))
    except ValueError as e:
        raise DatasetError(str(e)) from None
