"""Diffusion over the normalised action vector with diffusers' schedulers (x0 prediction).

- Schedule: cosine ("squaredcos_cap_v2", Nichol and Dhariwal), 1000 noise levels, betas capped at 0.999.
- Training: x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps with t uniform in 0..999 (always 999 without noisy
  input); the network predicts x0 (``prediction_type="sample"``).
- Sampling: from pure noise, DDIM with "trailing" timesteps (999, 979, .., 19 for 50 steps; 999 for one step,
  so one step is exactly x0 = network(noise, 999)). x0 is clipped to [-1, 1] (actions are normalised to
  [-1, 1] by the robot's limits) and eps is re-derived from the clipped x0. The condition features are
  computed once per frame.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from dirigent.models.config import DirigentConfig

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def scheduler_config(cfg: DirigentConfig) -> dict[str, Any]:
    """The scheduler settings shared by training (DDPM) and sampling (DDIM); saved in the checkpoint."""
    return {
        "num_train_timesteps": cfg.num_train_timesteps,
        "beta_schedule": cfg.beta_schedule,
        "prediction_type": "sample",
        "clip_sample": True,
        "clip_sample_range": 1.0,
        "timestep_spacing": "trailing",
        "set_alpha_to_one": True,
        "steps_offset": 0,
    }


class ActionDiffusion:
    """Noising for training and DDIM sampling for inference around an x0-predicting denoiser."""

    def __init__(self, cfg: DirigentConfig, config: dict[str, Any] | None = None):
        self.cfg = cfg
        self.config = dict(config or scheduler_config(cfg))
        ddpm_keys = {
            "num_train_timesteps",
            "beta_schedule",
            "prediction_type",
            "clip_sample",
            "clip_sample_range",
            "timestep_spacing",
            "steps_offset",
        }
        self.train_scheduler = DDPMScheduler(**{k: v for k, v in self.config.items() if k in ddpm_keys})
        self.sample_scheduler = DDIMScheduler(**self.config)
        self.num_train_timesteps = int(self.config["num_train_timesteps"])

    @property
    def alphas_cumprod(self) -> torch.Tensor:
        return self.train_scheduler.alphas_cumprod

    def sample_timesteps(
        self, batch: int, device: torch.device, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Training noise levels: uniform in 0..T-1 (a `top_noise_fraction` of them set to T-1), or always T-1
        without the noisy input."""
        top = self.num_train_timesteps - 1
        if not self.cfg.noisy_input:
            return torch.full((batch,), top, dtype=torch.long, device=device)
        gen_device = generator.device if generator is not None else device
        t = torch.randint(0, self.num_train_timesteps, (batch,), generator=generator, device=gen_device)
        frac = float(getattr(self.cfg, "top_noise_fraction", 0.0))
        if frac > 0:
            at_top = torch.rand(batch, generator=generator, device=gen_device) < frac
            t = torch.where(at_top, torch.full_like(t, top), t)
        return t.to(device)

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.train_scheduler.add_noise(x0, noise, t)

    @torch.no_grad()
    def sample(
        self,
        denoise: Denoiser,
        shape: tuple[int, int],
        steps: int = 1,
        eta: float | None = None,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Run `steps` DDIM steps from pure noise; `denoise(x_t, t)` returns x0. Returns x0 in [-1, 1]."""
        if not 1 <= steps <= self.num_train_timesteps:
            raise ValueError(f"steps must be in 1..{self.num_train_timesteps}, got {steps}")
        eta = self.cfg.ddim_eta if eta is None else eta
        device = torch.device(device)
        if noise is not None and tuple(noise.shape) != tuple(shape):
            raise ValueError(f"starting noise must be {list(shape)}, got {list(noise.shape)}")
        if noise is None:
            gen_device = generator.device if generator is not None else torch.device("cpu")
            noise = torch.randn(shape, generator=generator, device=gen_device)
        x = noise.to(device=device, dtype=torch.float32)
        sched = self.sample_scheduler
        sched.set_timesteps(steps, device=device)
        out = x
        for t in sched.timesteps:
            t_batch = torch.full((shape[0],), int(t), dtype=torch.long, device=device)
            x0 = denoise(x, t_batch).float()
            step = sched.step(
                x0,
                int(t),
                x,
                eta=eta,
                use_clipped_model_output=True,
                generator=generator if eta > 0 else None,
            )
            x, out = step.prev_sample, step.pred_original_sample
        return out.clamp(-1.0, 1.0)
