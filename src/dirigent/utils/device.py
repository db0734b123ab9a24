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


ISA_ORDER = ["older than AVX2", "AVX2", "AVX-512", "AVX-512 BF16", "AMX-BF16"]
"""The instruction-set kinds recorded with speed figures, slowest first."""


def _isa_of_flags(flags: frozenset[str]) -> str:
    if "amx_bf16" in flags:
        return "AMX-BF16"
    if "avx512_bf16" in flags:
        return "AVX-512 BF16"
    if "avx512f" in flags:
        return "AVX-512"
    return "AVX2" if "avx2" in flags else "older than AVX2"


def _isa_of_cap(cap: str) -> str | None:
    """The kind a ONEDNN_MAX_CPU_ISA value allows at most (None: no cap)."""
    if not cap or cap in ("ALL", "DEFAULT"):
        return None
    if "AMX" in cap:
        return "AMX-BF16"
    if "BF16" in cap or "FP16" in cap or cap.startswith("AVX10"):
        return "AVX-512 BF16"
    if cap.startswith("AVX512"):
        return "AVX-512"
    return "AVX2" if cap.startswith("AVX2") else "older than AVX2"  # SSE41, AVX


def _effective_isa() -> str:
    isa = _isa_of_flags(_cpu_flags_and_model()[0])
    capped = _isa_of_cap(_onednn_cap())
    if capped in ISA_ORDER and ISA_ORDER.index(capped) < ISA_ORDER.index(isa):
        return capped
    return isa


def cpu_has_amx_bf16() -> bool:
    """True on CPUs with AMX-BF16 (Sapphire Rapids and later), where bf16 matmuls are several times faster,
    unless ONEDNN_MAX_CPU_ISA caps oneDNN below AMX."""
    return _effective_isa() == "AMX-BF16"


def cpu_has_fast_bf16() -> bool:
    """True where oneDNN has native bf16 kernels: AMX-BF16, or AVX-512 BF16 (AMD Zen 4 and later, Intel
    Cooper Lake). On a 2-core Zen 4 EPYC bf16 autocast trains the `small` and `cpu` presets 1.7x and 2.1x
    faster than fp32 at batch 16 (README, "Speed"); on AVX2 and plain AVX-512 bf16 is emulated and slower."""
    return _effective_isa() in ("AVX-512 BF16", "AMX-BF16")


def cpu_info() -> dict[str, str]:
    """The CPU model and the instruction set the kernels use: AMX-BF16, AVX-512 BF16, AVX-512, AVX2 or older,
    with a ONEDNN_MAX_CPU_ISA cap applied (recorded with every speed figure)."""
    flags, model = _cpu_flags_and_model()
    isa = _isa_of_flags(flags)
    effective = _effective_isa()
    if effective != isa:
        isa = f"{effective} (ONEDNN_MAX_CPU_ISA={_onednn_cap()}; the CPU has {isa})"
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
    """bf16 autocast on GPUs with bf16 support and on CPUs with native bf16 kernels (AMX-BF16, AVX-512 BF16);
    fp32 elsewhere."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and cpu_has_fast_bf16()
