"""The DIRIGENt model: config (`DirigentConfig`), network, diffusion, and `DirigentPolicy` (loss, sampling,
checkpoints); the HoRoPose-style baseline (`BaselineConfig`, `BaselinePolicy`); `load_pretrained` for either.
See docs/architecture.md, "Model / policy"."""

from dirigent.models.baseline import BaselineConfig, BaselinePolicy
from dirigent.models.checkpoint import load_pretrained
from dirigent.models.config import PRESETS, DirigentConfig
from dirigent.models.policy import DirigentPolicy

__all__ = [
    "PRESETS",
    "BaselineConfig",
    "BaselinePolicy",
    "DirigentConfig",
    "DirigentPolicy",
    "load_pretrained",
]
