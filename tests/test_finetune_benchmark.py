"""benchmarks/finetune.py at a tiny size: a tiny run fine-tuned two ways on a tiny recording of the ten
default people, each scored (seen, participant-09, new people) beside the run as it came."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "finetune.py"


@pytest.mark.slow
def test_finetune_tiny(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    from dirigent.cli import main

    data = tmp_path / "data"
    assert main(["sim", "record", "--out", str(data), "--participants", "10", "--recordings", "1",
                 "--seconds", "2", "--resolution", "64", "--camera-fps", "5"]) == 0  # fmt: skip
    run = tmp_path / "init"
    assert main(["train", "--data", str(data), "--out", str(run), "--preset", "tiny", "--max-steps", "2",
                 "--epochs", "1", "--no-calibrate", "--num-workers", "0",
                 "--val-frames", "0"]) == 0  # fmt: skip
    bench = runpy.run_path(str(BENCH))["main"]
    out = tmp_path / "ft"
    argv = ["--init-from", str(run), "--data", str(data), "--new", str(data), "--out", str(out),
            "--variants", "full,frozen", "--steps", "2", "--minutes", "1", "--record",
            "--", "--num-workers", "0", "--val-frames", "0"]  # fmt: skip
    assert bench(argv) == 0
    result = json.loads((out / "finetune.json").read_text())
    assert set(result["variants"]) == {"zero-shot", "full", "frozen"}
    for name in ("full", "frozen"):
        assert result["variants"][name]["steps"] == 2
    for v in result["variants"].values():
        s = v["scores"]
        assert s["participant-09"]["n_frames"] > 0 and s["new people (average)"]["n_people"] == 10
        assert set(s["seen people (held-out frames)"]["ratio"]) == {"x", "y", "z"}
    (record,) = (tmp_path / "results" / "finetune").glob("*.json")
    assert json.loads(record.read_text())["benchmark"] == "finetune"
