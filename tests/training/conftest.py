"""Fixtures of the training tests: quiet progress bars and one tiny learnable dataset per session."""

from __future__ import annotations

from pathlib import Path

import pytest
from tinyrun import write_learnable_dataset


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_learnable_dataset(tmp_path_factory.mktemp("tiny") / "ds")
