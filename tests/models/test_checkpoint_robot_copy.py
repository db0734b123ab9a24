"""A robot passed to `from_pretrained` must be the checkpoint's copy: the same names and actions are not
enough, its bundle's sha256 must match the recorded one (other limits or kinematics under the same names)."""

from __future__ import annotations

import json
import re

import pytest
from model_helpers import tiny_policy

from dirigent.models import DirigentPolicy
from dirigent.models.checkpoint import ROBOT_DIR
from dirigent.robots import load_robot


def test_a_robot_given_must_be_the_checkpoints_copy(spec_robot, tmp_path):
    spec = spec_robot(mesh=True)
    robot = load_robot(spec)
    ckpt = tmp_path / "ckpt"
    tiny_policy(robot).save_pretrained(ckpt)
    recorded = json.loads((ckpt / "config.json").read_text())["robot"]["sha256"]
    assert DirigentPolicy.from_pretrained(ckpt, robot=robot).robot is robot  # the same bytes: accepted
    assert DirigentPolicy.from_pretrained(ckpt, robot=load_robot(ckpt / ROBOT_DIR)).robot.name == "mini_nico"

    # Another version under the same name and action names: a joint limit of its URDF changed.
    urdf = spec.parent / "mini_nico.urdf"
    text = urdf.read_text()
    low = re.search(r'<limit[^>]*lower="([-0-9.e]+)"', text)
    urdf.write_text(text[: low.start(1)] + repr(float(low.group(1)) - 0.01) + text[low.end(1) :])
    changed = load_robot(spec)
    assert changed.name == robot.name and changed.action_names == robot.action_names
    with pytest.raises(ValueError) as e:
        DirigentPolicy.from_pretrained(ckpt, robot=changed)
    msg = str(e.value)
    assert str(ckpt / "config.json") in msg and str(ckpt / ROBOT_DIR) in msg  # the checkpoint's side
    assert str(spec) in msg and "changed: mini_nico.urdf" in msg  # the robot's side and the file
    assert recorded in msg and "another version of robot 'mini_nico'" in msg
    # A mesh that differs is another robot too (the picture a video draws).
    urdf.write_text(text)
    (spec.parent / "meshes" / "torso.stl").write_bytes(b"solid other\nendsolid other\n")
    with pytest.raises(ValueError, match=r"changed: meshes/torso.stl"):
        DirigentPolicy.from_pretrained(ckpt, robot=load_robot(spec))
    # Without a robot the checkpoint's own copy is used, whatever happened to the spec.
    assert DirigentPolicy.from_pretrained(ckpt).robot.spec.path.is_relative_to(ckpt / ROBOT_DIR)
