"""Fixtures for the inference tests: a tiny trained-for-one-step checkpoint in a run folder."""

from __future__ import annotations

import pytest
import torch

from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def nicol():
    return load_robot("nicol")


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory, nicol):
    """RUN/checkpoints/last/pretrained_model with a tiny 16x16 policy."""
    torch.manual_seed(0)
    policy = DirigentPolicy(DirigentConfig.preset("tiny", image_size=16, precision="fp32"), nicol)
    run = tmp_path_factory.mktemp("run")
    policy.save_pretrained(run / "checkpoints" / "last" / "pretrained_model")
    return run
