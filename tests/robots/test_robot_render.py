"""`RobotRenderer`: the URDF's shapes posed by the FK, in view of the default camera, for both robots."""

from __future__ import annotations

import numpy as np
import pytest

from dirigent.robots import load_robot
from dirigent.robots.render import RobotRenderer


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_robot_in_view_and_moves(name):
    robot = load_robot(name)
    renderer = RobotRenderer(robot, 96, ghost=True)
    q = robot.mid_configuration().reshape(-1).numpy()
    a = renderer.render(q)
    assert a.shape == (96, 96, 3) and a.dtype == np.uint8
    # the (white) robot fills part of the picture's middle
    middle = a[24:72, 24:72].astype(int)
    assert (middle.min(axis=2) > 200).mean() > 0.05
    moved = q.copy()
    moved[robot.arm_joint_indices(robot.arms[0])[1]] += 0.8
    b = renderer.render(moved)
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 0.5  # another pose, another picture
    ghosted = renderer.render(q, ghost=moved)
    assert not np.array_equal(ghosted, a)  # the ghost shows
    renderer.close()
