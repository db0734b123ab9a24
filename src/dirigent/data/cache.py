"""The decoded uint8 training cache: [N, S, S, 3] .npy under DIR/cache/, memory-mapped by every reader.

The file name holds the resolution and a fingerprint of the data files (name, size, mtime of every parquet
file, which holds the frames), so a changed dataset gets a new cache; it is written under a temporary name
and renamed.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.images import decode_image
from dirigent.data.meta import DatasetMeta
from dirigent.utils.progress import progress

# Bump when the decoding/resizing changes, so old caches are not reused.
CACHE_VERSION = 1
BLOCK = 512


def fingerprint(meta: DatasetMeta) -> str:
    """Hash of the names, sizes and modification times of the episodes table and the data files."""
    h = hashlib.sha256(f"v{CACHE_VERSION}".encode())
    files = [meta.root / fmt.EPISODES_PATH, *meta.data_files()]
    for f in files:
        try:
            st = f.stat()
        except FileNotFoundError:
            raise DatasetError(f"{f}: file not found") from None
        h.update(f"{f.relative_to(meta.root)}|{st.st_size}|{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def cache_path(meta: DatasetMeta, size: int) -> Path:
    return meta.root / "cache" / f"images_{size}px_{fingerprint(meta)}.npy"


def ensure_cache(meta: DatasetMeta, size: int, workers: int | None = None) -> Path:
    """Return the cache file for `size`, building it (once, under a lock) if it is missing or stale."""
    path = cache_path(meta, size)
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / f".build_{size}px.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process building the same cache: wait, then reuse it
        if path.exists():
            return path
        n = meta.n_frames
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        out = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=(n, size, size, 3))
        try:
            workers = workers or min(8, os.cpu_count() or 1)
            bar = progress(total=n, desc=f"cache {size}px", unit="img")
            with ThreadPoolExecutor(workers) as pool:  # PIL decodes without the GIL
                for ep in meta.episodes:  # one episode's encoded frames in memory at a time
                    e, first = ep["episode_index"], ep["dataset_from_index"]
                    frames = meta.episode_images(e)
                    for start in range(0, len(frames), BLOCK):  # bounds the decoded images held at once
                        block = frames[start : start + BLOCK]
                        where = f"{meta.root}: episode {e}, frame {{}}"
                        jobs = [(b, where.format(start + i)) for i, b in enumerate(block)]
                        for i, img in enumerate(pool.map(lambda j: decode_image(j[0], size, j[1]), jobs)):
                            out[first + start + i] = img
                        bar.update(len(block))
            bar.close()
            out.flush()
            del out
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        for old in path.parent.glob(f"images_{size}px_*.npy"):
            if old != path:
                old.unlink()
    return path
