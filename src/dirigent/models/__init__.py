"""The DIRIGENt model: config (`DirigentConfig`), network, diffusion, and `DirigentPolicy` (loss, sampling,
checkpoints). See docs/architecture.md, "Model / policy"."""

from dirigent.models.config import PRESETS, DirigentConfig
from dirigent.models.policy import DirigentPolicy

__all__ = ["PRESETS", "DirigentConfig", "DirigentPolicy"]
