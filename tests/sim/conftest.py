"""Shared fixtures of the simulator tests: the robot, two shipped participants, one tiny recorded dataset."""

from __future__ import annotations

import pytest

from dirigent.robots import load_robot
from dirigent.sim.participants import load_participants
from dirigent.sim.recorder import RecordSettings, record

# Tiny but complete: two people, one recording each, a few seconds at 64 px.
TINY = dict(participants=2, recordings=1, seconds=3.0, seed=3, resolution=64)


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")


@pytest.fixture(scope="session")
def robot():
    return load_robot("nicol")


@pytest.fixture(scope="session")
def people():
    return load_participants(None, 2)


@pytest.fixture(scope="session")
def tiny() -> dict:
    """Keyword arguments of RecordSettings for the tiny dataset."""
    return dict(TINY)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, robot):
    out = tmp_path_factory.mktemp("sim") / "tiny"
    summary = record(out, RecordSettings(**TINY), robot=robot, progress_bar=False)
    return out, summary
