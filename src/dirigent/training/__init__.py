"""Training: `TrainConfig`, the accelerate loop (`train`), safetensors/JSON checkpoints with exact resume."""
