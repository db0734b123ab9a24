"""Fixtures of the training tests: quiet progress bars, one thread, one tiny learnable dataset per session."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tinyrun import write_learnable_dataset


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One intra-op thread: on a busy shared CPU, two spinning threads make tiny steps 10x slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_learnable_dataset(tmp_path_factory.mktemp("tiny") / "ds")
