"""Fixtures of the data tests; the helpers live in data_helpers.py (a unique module name for pytest)."""

from __future__ import annotations

from pathlib import Path

import pytest
from data_helpers import write_dataset

from dirigent.robots import load_robot


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")


@pytest.fixture(scope="session")
def robot():
    return load_robot("nicol")


@pytest.fixture
def dataset(tmp_path: Path, robot) -> tuple[Path, dict]:
    root = tmp_path / "ds"
    return root, write_dataset(root, robot)
