"""benchmarks/pretrain_bodies.py: records the given bodies under its own seed and trains a run that the demo
can fine-tune; refuses the seeds that would leak the test people or the demo's robot motion."""

from __future__ import annotations

import json
import runpy
import shutil
from pathlib import Path

import pytest

from dirigent.data import load_meta
from dirigent.sim.participants import default_participant_paths

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "pretrain_bodies.py"


def test_pretraining_records_the_bodies_and_trains(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    main = runpy.run_path(str(BENCH))["main"]
    bodies = tmp_path / "bodies"
    bodies.mkdir()
    for i in (2, 5):
        shutil.copy(default_participant_paths()[i], bodies / f"body-{i:02d}.npz")
    out = tmp_path / "pre"
    args = ["--out", str(out), "--bodies-dir", str(bodies), "--seconds", "3", "--preset", "tiny",
            "--steps", "3", "--batch-size", "4", "--", "--model.aux-depth", "1"]  # fmt: skip
    assert main(args) == 0
    meta = load_meta(out / "data")
    assert meta.participants == ["participant-02", "participant-05"]  # the bodies' own names
    recorded = json.loads((out / "data/meta/sim_record.json").read_text())
    assert recorded["seed"] == 5
    state = json.loads((out / "run/checkpoints/last/training_state/training_state.json").read_text())
    assert 0 < state["training_state"]["step"] <= 3
    assert json.loads((out / "run/train_config.json").read_text())["model"]["aux_depth"] == 1.0  # after --
    assert (out / "run/checkpoints/last/pretrained_model/model.safetensors").stat().st_size > 0


@pytest.mark.parametrize("flags", [["--body-seed", "7"], ["--body-seed", "0"], ["--seed", "0"]])
def test_leaking_seeds_are_refused(tmp_path, flags):
    main = runpy.run_path(str(BENCH))["main"]
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "pre"), *flags])
    assert not (tmp_path / "pre").exists()
