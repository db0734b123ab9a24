"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_robots() -> Path:
    """The reference robot descriptions in ../shared/robots (present in CI)."""
    return REPO.parent / "shared" / "robots"
