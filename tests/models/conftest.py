"""Fixtures for the model tests."""

from __future__ import annotations

import pytest

from dirigent.robots import load_robot


@pytest.fixture(scope="session")
def nicol():
    return load_robot("nicol")
