"""Fixtures for the model tests."""

from __future__ import annotations

import pytest
import torch

from dirigent.robots import load_robot


@pytest.fixture(scope="session")
def nicol():
    return load_robot("nicol")


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny models run fastest on one thread, and two threads stall badly on a shared machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
