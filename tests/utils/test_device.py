"""CPU detection: the ISA recorded with every speed figure, and ONEDNN_MAX_CPU_ISA capping AMX."""

from __future__ import annotations

import pytest

from dirigent.utils import device


def test_cpu_info_names_model_and_isa(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    info = device.cpu_info()
    assert info["model"] and info["isa"] in ("AMX-BF16", "AVX-512", "AVX2", "older than AVX2")
    assert device.cpu_has_amx_bf16() == (info["isa"] == "AMX-BF16")


def test_onednn_cap_turns_an_amx_machine_into_an_avx2_one(monkeypatch: pytest.MonkeyPatch):
    flags = frozenset({"avx2", "avx512f", "amx_bf16"})
    monkeypatch.setattr(device, "_cpu_flags_and_model", lambda: (flags, "Some Xeon"))
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    assert device.cpu_has_amx_bf16() and device.cpu_info()["isa"] == "AMX-BF16"
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    assert not device.cpu_has_amx_bf16()
    assert device.cpu_info()["isa"] == "AVX2 (ONEDNN_MAX_CPU_ISA=AVX2; the CPU has AMX-BF16)"
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE_AMX")
    assert device.cpu_has_amx_bf16()
