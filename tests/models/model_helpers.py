"""Helpers for the model tests: tiny, fast policies and batches."""

from __future__ import annotations

import torch

from dirigent.models import DirigentConfig, DirigentPolicy

SIZE = 16  # tests run the tiny preset at 16x16 to stay fast on 2 shared cores


def tiny_config(**overrides) -> DirigentConfig:
    overrides.setdefault("image_size", SIZE)
    overrides.setdefault("precision", "fp32")
    return DirigentConfig.preset("tiny", **overrides)


def tiny_policy(robot, seed: int = 0, **overrides) -> DirigentPolicy:
    torch.manual_seed(seed)
    return DirigentPolicy(tiny_config(**overrides), robot)


def make_batch(robot, batch: int = 3, size: int = SIZE, seed: int = 0, past: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    out = {"image": torch.rand(batch, 3, size, size, generator=g), "action": robot.sample(batch, generator=g)}
    if past:
        out["past_images"] = torch.rand(batch, past, 3, size, size, generator=g)
    kp = torch.rand(batch, 17, 3, generator=g)
    kp[:, :, 2] = 2.0  # visibility, as the simulator stores it
    out["observation.human_keypoints"] = kp.reshape(batch, 51)
    out["observation.human_keypoints_depth"] = 1.0 + 1.5 * torch.rand(batch, 17, generator=g)  # metres
    return out
