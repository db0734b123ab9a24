"""`DiriDataset`: the torch Dataset over a dirigent dataset folder."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirigent.data.cache import ensure_cache
from dirigent.data.errors import DatasetError
from dirigent.data.meta import DatasetMeta, load_meta


class DiriDataset(torch.utils.data.Dataset):
    """Frames of a dataset as dicts of tensors.

    Each item: `image` float32 [3, S, S] in [0, 1], `action` float32 [n], `index`, `episode_index`,
    `frame_index` (ints), `participant`, `task` (str); with `past_frames=k` also `past_images` [k, 3, S, S],
    oldest first (frames t-k .. t-1 of the same episode, the first frame repeated at the episode start);
    each name in `extra_keys` as float32 [D].

    `indices`: global frame indices to expose (e.g. one side of `make_split`), default all.
    `cache=True` decodes every frame once into DIR/cache/ and memory-maps it (shared by DataLoader workers);
    `cache=False` decodes the frame's stored bytes on each access.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        indices: Sequence[int] | np.ndarray | None = None,
        image_size: int = 64,
        cache: bool = True,
        past_frames: int = 0,
        extra_keys: Sequence[str] = (),
        meta: DatasetMeta | None = None,
    ) -> None:
        self.root = Path(root)
        self.meta = meta if meta is not None else load_meta(self.root)
        if image_size < 1:
            raise DatasetError(f"image_size must be positive, got {image_size}")
        if past_frames < 0:
            raise DatasetError(f"past_frames must be >= 0, got {past_frames}")
        self.image_size = int(image_size)
        self.past_frames = int(past_frames)
        n = self.meta.n_frames
        if indices is None:
            self.indices = np.arange(n, dtype=np.int64)
        else:
            self.indices = np.asarray(indices, dtype=np.int64).reshape(-1)
            bad = self.indices[(self.indices < 0) | (self.indices >= n)]
            if len(bad):
                raise DatasetError(f"{self.root}: frame index {int(bad[0])} out of range [0, {n})")
        self.actions = self.meta.read_column("action").astype(np.float32)
        self.extra_keys = tuple(extra_keys)
        self.extras = {k: self.meta.read_column(k).astype(np.float32).reshape(n, -1) for k in self.extra_keys}
        self._starts = self.meta.episode_start()
        self.cache_path = ensure_cache(self.meta, self.image_size) if cache else None
        self._images: np.ndarray | None = None

    @property
    def action_names(self) -> list[str]:
        return self.meta.action_names

    def __len__(self) -> int:
        return len(self.indices)

    def __getstate__(self) -> dict[str, Any]:
        # Workers re-open the memory map instead of receiving a pickled copy of it.
        state = self.__dict__.copy()
        state["_images"] = None
        return state

    def image_uint8(self, index: int) -> np.ndarray:
        """Frame `index` (global) as uint8 [S, S, 3]."""
        if self.cache_path is not None:
            if self._images is None:
                self._images = np.load(self.cache_path, mmap_mode="r")
            return np.array(self._images[index])  # copy: the memory map is read-only
        return self.meta.image(index, self.image_size)

    def past_indices(self, index: int) -> np.ndarray:
        """Global indices of the `past_frames` frames before `index`, clamped to its episode's start."""
        offsets = np.arange(self.past_frames, 0, -1, dtype=np.int64)
        return np.maximum(index - offsets, self._starts[index])

    @staticmethod
    def _to_tensor(img: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float().div_(255.0)

    def __getitem__(self, i: int) -> dict[str, Any]:
        g = int(self.indices[i])
        item: dict[str, Any] = {
            "image": self._to_tensor(self.image_uint8(g)),
            "action": torch.from_numpy(self.actions[g].copy()),
            "index": g,
            "episode_index": int(self.meta.frame_episode[g]),
            "frame_index": int(self.meta.frame_index[g]),
            "participant": str(self.meta.frame_participant[g]),
            "task": str(self.meta.frame_task[g]),
        }
        if self.past_frames:
            item["past_images"] = torch.stack(
                [self._to_tensor(self.image_uint8(int(p))) for p in self.past_indices(g)]
            )
        for k in self.extra_keys:
            item[k] = torch.from_numpy(self.extras[k][g].copy())
        return item
