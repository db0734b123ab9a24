"""Inference: `Imitator` (image -> joint command), `SafeCommand` (limits, rate limit, smoothing), the CLI."""

from dirigent.inference.imitator import ImageError, Imitator, load_rgb, resolve_checkpoint
from dirigent.inference.safety import SafeCommand

__all__ = ["ImageError", "Imitator", "SafeCommand", "load_rgb", "resolve_checkpoint"]
