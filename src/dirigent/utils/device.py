"""Device and precision choice: bf16 autocast + channels_last where the hardware makes it pay."""

from __future__ import annotations

import functools
import os
import platform

import torch


def parse_cpuinfo(text: str) -> tuple[frozenset[str], str]:
    """Flags and model of the first CPU in /proc/cpuinfo text; the model names its family and model number
    ("AMD EPYC (family 25, model 1)"), since VMs often report a bare "AMD EPYC" for generations that differ
    2-3x in speed."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    model = fields.get("model name", "")
    if model and "cpu family" in fields and "model" in fields:
        model = f"{model} (family {fields['cpu family']}, model {fields['model']})"
    return frozenset(fields.get("flags", "").split()), model


@functools.cache
def _cpu_flags_and_model() -> tuple[frozenset[str], str]:
    try:
        with open("/proc/cpuinfo") as fh:
            flags, model = parse_cpuinfo(fh.read())
    except OSError:
        flags, model = frozenset(), ""
    return flags, model or platform.processor() or platform.machine()


def _onednn_cap() -> str:
    """ONEDNN_MAX_CPU_ISA as set by the user (e.g. AVX2 to run an AMX machine as an AVX2 one), upper case."""
    return os.environ.get("ONEDNN_MAX_CPU_ISA", "").strip().upper()


def cpu_has_amx_bf16() -> bool:
    """True on CPUs with AMX-BF16 (Sapphire Rapids and later), where bf16 matmuls are several times faster,
    unless ONEDNN_MAX_CPU_ISA caps oneDNN below AMX."""
    cap = _onednn_cap()
    if cap and cap not in ("ALL", "DEFAULT") and "AMX" not in cap:
        return False
    return "amx_bf16" in _cpu_flags_and_model()[0]


def cpu_info() -> dict[str, str]:
    """The CPU model and the instruction set the kernels use: AMX-BF16, AVX-512, AVX2 or older, with a
    ONEDNN_MAX_CPU_ISA cap applied (recorded with every speed figure)."""
    flags, model = _cpu_flags_and_model()
    if "amx_bf16" in flags:
        isa = "AMX-BF16"
    elif "avx512f" in flags:
        isa = "AVX-512"
    elif "avx2" in flags:
        isa = "AVX2"
    else:
        isa = "older than AVX2"
    cap = _onednn_cap()
    if cap and cap not in ("ALL", "DEFAULT"):
        capped = "AVX2" if cap.startswith("AVX2") else "AVX-512" if cap.startswith("AVX512") else cap
        order = ["older than AVX2", "AVX2", "AVX-512", "AMX-BF16"]
        if capped in order and order.index(capped) < order.index(isa):
            isa = f"{capped} (ONEDNN_MAX_CPU_ISA={cap}; the CPU has {isa})"
    return {
        "model": model,
        "isa": isa,
        "cores": str(os.cpu_count() or 0),
        "torch_threads": str(torch.get_num_threads()),
    }


def cpu_label(cpu: dict[str, str]) -> str:
    """One line for reports: 'AMD EPYC (family 25, model 1); AVX2; 2 cores'."""
    return f"{cpu.get('model', '?')}; {cpu.get('isa', '?')}; {cpu.get('cores', '?')} cores"


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def use_bf16(device: torch.device) -> bool:
    """bf16 autocast on GPUs with bf16 support and on AMX CPUs; fp32 elsewhere."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and cpu_has_amx_bf16()
