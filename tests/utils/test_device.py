"""CPU detection: the ISA recorded with every speed figure, and ONEDNN_MAX_CPU_ISA capping AMX."""

from __future__ import annotations

import pytest

from dirigent.utils import device


def test_cpu_info_names_model_and_isa(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    info = device.cpu_info()
    assert info["model"] and info["isa"] in device.ISA_ORDER
    assert device.cpu_has_amx_bf16() == (info["isa"] == "AMX-BF16")
    assert device.cpu_has_fast_bf16() == (info["isa"] in ("AMX-BF16", "AVX-512 BF16"))


def test_cpuinfo_model_names_family_and_model_number():
    text = (
        "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
        "model name\t: AMD EPYC\nflags\t\t: fpu avx2 fma\n\nprocessor\t: 1\ncpu family\t: 25\n"
        "model\t\t: 1\nmodel name\t: AMD EPYC\nflags\t\t: fpu avx2 fma\n"
    )
    flags, model = device.parse_cpuinfo(text)
    assert model == "AMD EPYC (family 25, model 1)" and "avx2" in flags and "amx_bf16" not in flags
    assert device.parse_cpuinfo("model name\t: Some Xeon\n")[1] == "Some Xeon"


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


def test_cpu_label_is_one_line_without_nested_brackets():
    cpu = {"model": "AMD EPYC (family 25, model 1)", "isa": "AVX2", "cores": "2"}
    assert device.cpu_label(cpu) == "AMD EPYC (family 25, model 1); AVX2; 2 cores"


def test_avx512_bf16_cpus_get_bf16_autocast_unless_capped(monkeypatch: pytest.MonkeyPatch):
    import torch

    cpu = torch.device("cpu")
    zen4 = frozenset({"avx2", "avx512f", "avx512_bf16"})
    monkeypatch.setattr(device, "_cpu_flags_and_model", lambda: (zen4, "AMD EPYC (family 25, model 17)"))
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    assert device.cpu_info()["isa"] == "AVX-512 BF16" and not device.cpu_has_amx_bf16()
    assert device.cpu_has_fast_bf16() and device.use_bf16(cpu)
    for cap, isa in [("AVX2", "AVX2"), ("AVX512_CORE", "AVX-512")]:
        monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", cap)
        assert not device.use_bf16(cpu)
        assert device.cpu_info()["isa"] == f"{isa} (ONEDNN_MAX_CPU_ISA={cap}; the CPU has AVX-512 BF16)"
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "SSE41")
    assert device.cpu_info()["isa"].startswith("older than AVX2 (") and not device.use_bf16(cpu)
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE_BF16")
    assert device.use_bf16(cpu) and device.cpu_info()["isa"] == "AVX-512 BF16"
    plain = frozenset({"avx2", "avx512f"})
    monkeypatch.setattr(device, "_cpu_flags_and_model", lambda: (plain, "Some Skylake Xeon"))
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    assert device.cpu_info()["isa"] == "AVX-512" and not device.use_bf16(cpu)
