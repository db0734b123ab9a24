"""Device and precision choice: bf16 autocast + channels_last where the hardware makes it pay."""

from __future__ import annotations

import functools

import torch


@functools.cache
def cpu_has_amx_bf16() -> bool:
    """True on CPUs with AMX-BF16 (Sapphire Rapids and later), where bf16 matmuls are several times faster."""
    try:
        with open("/proc/cpuinfo") as fh:
            return "amx_bf16" in fh.read()
    except OSError:
        return False


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def use_bf16(device: torch.device) -> bool:
    """bf16 autocast on GPUs with bf16 support and on AMX CPUs; fp32 elsewhere."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and cpu_has_amx_bf16()
