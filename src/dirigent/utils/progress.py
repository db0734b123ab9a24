"""Progress bars: one place decides how long work is shown (tqdm with rate and ETA)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress(iterable: Iterable[T] | None = None, **kw: Any) -> tqdm:
    """A tqdm bar on stderr; `DIRIGENT_PROGRESS=0` silences it (tests, logs)."""
    kw.setdefault("file", sys.stderr)
    kw.setdefault("dynamic_ncols", True)
    kw.setdefault("smoothing", 0.1)
    kw.setdefault("disable", os.environ.get("DIRIGENT_PROGRESS", "1") == "0")
    return tqdm(iterable, **kw)
