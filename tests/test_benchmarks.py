"""benchmarks/: the top level holds only maintained benchmarks, each answers --help and can write a results
record (--record); the simulator benchmark runs at a tiny size and writes one. The others' tiny runs are in
tests/models/test_speed_benchmark.py (model_speed), tests/inference/test_imitate.py (imitate_speed) and
tests/test_pretrain.py (`dirigent pretrain`, which replaced pretrain_bodies); imitate_soak and finetune have
their own smoke tests."""

from __future__ import annotations

import json
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
MAINTAINED = {
    "sim_fps",
    "model_speed",
    "imitate_speed",
    "learning_curve",
    "lerobot_interop",
    "dataset_layout",
    "new_person",
    "imitate_soak",
    "finetune",
}
RECORDS = MAINTAINED


def test_top_level_holds_only_maintained_benchmarks():
    assert {p.stem for p in BENCHMARKS.glob("*.py")} == MAINTAINED
    for p in (BENCHMARKS / "research").glob("*.py"):
        assert p.read_text().startswith("# Research diagnostic: docs/"), f"{p}: first line names its note"


@pytest.mark.parametrize("name", sorted(MAINTAINED))
def test_benchmark_help(name):
    run = subprocess.run(
        [sys.executable, str(BENCHMARKS / f"{name}.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert bool(re.search(r"--record\s", run.stdout)) == (name in RECORDS)


def test_sim_fps_tiny_writes_a_record(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)
    main = runpy.run_path(str(BENCHMARKS / "sim_fps.py"))["main"]
    assert main(["--participants", "1", "--seconds", "2", "--resolution", "64", "--record"]) == 0
    (path,) = (tmp_path / "results" / "sim_fps").glob("*.json")
    record = json.loads(path.read_text())
    assert record["benchmark"] == "sim_fps" and record["cpu"]["isa"] and record["figures"]
    assert "--participants 1" in record["command"]
