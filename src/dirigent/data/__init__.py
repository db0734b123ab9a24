"""The dataset: LeRobotDataset v3.0 layout on disk, writer, reader, training cache, splits, sync, importer.

Names are imported lazily so that recorders do not pay for torch and CLIs stay fast.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DatasetError": "dirigent.data.errors",
    "DatasetWriter": "dirigent.data.writer",
    "DatasetMeta": "dirigent.data.meta",
    "load_meta": "dirigent.data.meta",
    "DiriDataset": "dirigent.data.reader",
    "make_split": "dirigent.data.splits",
    "all_folds": "dirigent.data.splits",
    "SyncResult": "dirigent.data.sync",
    "synchronize": "dirigent.data.sync",
    "ImportReport": "dirigent.data.importer",
    "import_recording": "dirigent.data.importer",
    "check_dataset": "dirigent.data.check",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dirigent.data' has no attribute {name!r}")
