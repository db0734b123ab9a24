"""Inference: `Imitator` (image -> joint command), `SafeCommand` (limits, rate limit, self-collision, hold),
the ONNX Runtime backend (`OnnxImitator`, no torch), the CLIs.

Names are imported lazily, so that `dirigent.inference.onnx_backend` runs where PyTorch is not installed.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ImageError": "dirigent.inference.images",
    "load_rgb": "dirigent.inference.images",
    "Imitator": "dirigent.inference.imitator",
    "resolve_checkpoint": "dirigent.inference.imitator",
    "SafeCommand": "dirigent.inference.safety",
    "OnnxImitator": "dirigent.inference.onnx_backend",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dirigent.inference' has no attribute {name!r}")
