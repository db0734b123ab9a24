"""Fixtures for the robot tests: the built-in robots and their reference chains."""

from __future__ import annotations

import pytest
import pytorch_kinematics as pk

from dirigent.robots import Robot, build_chain, load_robot

REFERENCE = {"nicol": "NICOL.urdf", "nico": "nico.urdf"}


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    return {name: load_robot(name) for name in REFERENCE}


@pytest.fixture(scope="session")
def reference_chains(shared_robots) -> dict[str, pk.Chain]:
    return {name: build_chain((shared_robots / f).read_text()) for name, f in REFERENCE.items()}
