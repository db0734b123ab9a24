"""The speed benchmarks run end to end on the tiny preset (model_speed writes JSON, profile_step a table)."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "model_speed.py"


def test_model_speed_benchmark_smoke(tmp_path):
    main = runpy.run_path(str(BENCH))["main"]
    out = tmp_path / "speed.json"
    args = ["--presets", "tiny", "--iters", "2", "--repeats", "2", "--warmup", "1", "--json", str(out)]
    assert main(args) == 0
    data = json.loads(out.read_text())
    names = [r["variant"] for r in data["results"]]
    assert names == ["tiny fp32 eager (baseline)", "tiny auto precision + channels_last"]
    for row in data["results"]:
        assert row["inference_ms_per_frame"] > 0 and row["train_samples_per_s"] > 0
        blocks = row["train_samples_per_s_per_block"]
        assert len(blocks) == 2 == len(row["inference_ms_per_block"])
        assert min(blocks) - 0.01 <= row["train_samples_per_s_all_blocks"] <= max(blocks) + 0.01
    assert "loadavg_at_start" in data["machine"]


def test_profile_step_groups_the_step(capsys):
    script = BENCH.parent / "research" / "profile_step.py"
    main = runpy.run_path(str(script))["main"]
    assert main(["--preset", "tiny", "--steps", "1", "--shapes"]) == 0
    out = capsys.readouterr().out
    assert "per training step (batch 6)" in out
    assert "convolution" in out and "aten::convolution_backward" in out
    assert runpy.run_path(str(script))["group_of"]("aten::_fused_adam_") == "optimizer"
