"""Frames embedded in the data files: decode bytes, read an episode's frames, random access by row group."""

from __future__ import annotations

import io
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError


def decode_image(data: bytes, size: int | None = None, where: str = "image") -> np.ndarray:
    """Decode encoded JPEG/PNG bytes -> uint8 [H, W, 3], resized to size x size (PIL bicubic) if given."""
    try:
        with Image.open(io.BytesIO(data)) as img:
            if size is not None:
                # libjpeg decodes at a reduced scale, never below 2x the target; then resample properly.
                img.draft("RGB", (2 * size, 2 * size))
            img = img.convert("RGB")
            if size is not None and img.size != (size, size):
                img = img.resize((size, size), Image.Resampling.BICUBIC)
            return np.array(img, dtype=np.uint8)
    except (OSError, SyntaxError, ValueError) as e:
        raise DatasetError(f"{where}: cannot decode image: {e}") from None


def image_bytes_column(table: pa.Table, key: str, where: str) -> list[bytes]:
    """The encoded frames of a data-file table (the `bytes` field of the image struct)."""
    if key not in table.column_names:
        raise DatasetError(f"{where}: column {key!r} missing")
    col = table.column(key).combine_chunks()
    if not pa.types.is_struct(col.type) or col.type.get_field_index("bytes") < 0:
        raise DatasetError(f"{where}: column {key!r} is {col.type}, expected {fmt.IMAGE_STRUCT}")
    data = col.field("bytes")
    if data.null_count:
        row = int(np.flatnonzero(data.is_null().to_numpy(zero_copy_only=False))[0])
        raise DatasetError(f"{where}: row {row}: {key} has no image bytes")
    return data.to_pylist()


def read_episode_images(path: Path, key: str) -> list[bytes]:
    """Every encoded frame of one data file, in frame order."""
    return image_bytes_column(fmt.read_parquet_columns(path, [key], "data"), key, str(path))


class FrameStore:
    """Random access to single encoded frames: reads the row group that holds a frame, keeps a few."""

    def __init__(self, files: list[Path], starts: np.ndarray, key: str, keep: int = 8) -> None:
        self.files = files
        self.starts = np.asarray(starts, dtype=np.int64)
        self.key = key
        self.keep = keep
        self._groups: OrderedDict[tuple[int, int], list[bytes]] = OrderedDict()
        self._offsets: dict[int, np.ndarray] = {}

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()  # DataLoader workers start with an empty cache
        state["_groups"] = OrderedDict()
        state["_offsets"] = {}
        return state

    def get(self, index: int) -> bytes:
        ep = int(np.searchsorted(self.starts, index, side="right") - 1)
        row = int(index - self.starts[ep])
        path = self.files[ep]
        if ep not in self._offsets:
            try:
                meta = pq.ParquetFile(path).metadata
            except (pa.ArrowInvalid, OSError) as e:
                raise DatasetError(f"{path}: unreadable data file: {e}") from None
            sizes = [meta.row_group(g).num_rows for g in range(meta.num_row_groups)]
            self._offsets[ep] = np.concatenate([[0], np.cumsum(sizes)])
        offsets = self._offsets[ep]
        group = int(np.searchsorted(offsets, row, side="right") - 1)
        cached = self._groups.get((ep, group))
        if cached is None:
            try:
                table = pq.ParquetFile(path).read_row_group(group, columns=[self.key])
            except (pa.ArrowInvalid, OSError) as e:
                raise DatasetError(f"{path}: unreadable data file: {e}") from None
            cached = image_bytes_column(table, self.key, f"{path} (row group {group})")
            self._groups[(ep, group)] = cached
            while len(self._groups) > self.keep:
                self._groups.popitem(last=False)
        else:
            self._groups.move_to_end((ep, group))
        return cached[row - int(offsets[group])]
