"""Image inputs of the imitators -> uint8 [S, S, 3], resized as the training cache resizes (no torch here)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

ImageLike = str | os.PathLike | np.ndarray | Image.Image


class ImageError(ValueError):
    """An input that is not a usable image; the message names it."""


def load_rgb(image: ImageLike, size: int, name: str | None = None) -> np.ndarray:
    """Any image input -> uint8 [size, size, 3]; errors name the file (or `name`)."""
    label = name or (str(image) if isinstance(image, (str, os.PathLike)) else type(image).__name__)
    if isinstance(image, (str, os.PathLike)):
        path = Path(image)
        if not path.is_file():
            raise ImageError(f"{path}: image file not found")
        try:
            with Image.open(path) as img:
                img.draft("RGB", (2 * size, 2 * size))
                pil = img.convert("RGB")
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
            raise ImageError(f"{path}: not a readable image ({e})") from None
    elif isinstance(image, Image.Image):
        pil = image.convert("RGB")
    elif isinstance(image, np.ndarray):
        arr = image
        if arr.ndim == 2:
            arr = np.stack([arr] * 3, axis=-1)
        if arr.ndim != 3 or arr.shape[2] not in (3, 4):
            raise ImageError(f"{label}: expected an HxWx3 image array, got shape {arr.shape}")
        if arr.dtype != np.uint8:
            if (
                np.issubdtype(arr.dtype, np.floating)
                and np.isfinite(arr).all()
                and arr.min() >= 0
                and arr.max() <= 1
            ):
                arr = np.round(arr * 255.0)
            elif not (np.issubdtype(arr.dtype, np.integer) and arr.min() >= 0 and arr.max() <= 255):
                raise ImageError(f"{label}: expected uint8 values (or floats in [0, 1]), got {arr.dtype}")
            arr = arr.astype(np.uint8)
        pil = Image.fromarray(np.ascontiguousarray(arr[..., :3]))
    else:
        raise ImageError(f"{label}: unsupported image type {type(image).__name__}")
    if pil.size != (size, size):
        pil = pil.resize((size, size), Image.Resampling.BICUBIC)
    return np.asarray(pil, dtype=np.uint8)
