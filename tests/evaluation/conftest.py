"""Fixtures of the evaluation tests: a tiny run (trained for one epoch, person split) on the tiny dataset."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

from dirigent.cli import main

_spec = importlib.util.spec_from_file_location(
    "dirigent_tests_tinyrun", Path(__file__).resolve().parents[1] / "training" / "tinyrun.py"
)
tinyrun = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tinyrun)


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def eval_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tinyrun.write_learnable_dataset(tmp_path_factory.mktemp("evaldata") / "ds")


@pytest.fixture(scope="session")
def person_run(eval_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One epoch on p1's 40 frames; p2's two episodes are held out."""
    run = tmp_path_factory.mktemp("evalruns") / "person"
    mp = pytest.MonkeyPatch()
    mp.setenv("DIRIGENT_PROGRESS", "0")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # on a busy shared CPU two spinning threads make tiny steps 10x slower
    try:
        args = [
            "train",
            "--data",
            str(eval_data),
            "--out",
            str(run),
            "--split",
            "person=p2",
            "--epochs",
            "1",
            "--batch-size",
            "8",
            "--lr",
            "2e-3",
            *tinyrun.TINY,
        ]
        assert main(args) == 0
    finally:
        mp.undo()
        torch.set_num_threads(threads)
    return run
