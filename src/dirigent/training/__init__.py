"""Training: `TrainConfig`, the accelerate loop (`train`), safetensors/JSON checkpoints with exact resume.

Names are imported lazily so that `dirigent --help` does not pay for torch and the model.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "TrainConfig": "dirigent.training.config",
    "load_train_config": "dirigent.training.config",
    "train": "dirigent.training.loop",
    "TrainResult": "dirigent.training.loop",
    "TrainingState": "dirigent.training.checkpoint",
    "resolve_checkpoint": "dirigent.training.checkpoint",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dirigent.training' has no attribute {name!r}")
