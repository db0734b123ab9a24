"""The generator reproduces the shipped URDFs; spec files are checked with clear errors; CLI commands run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml
from PIL import Image

from dirigent.cli import main
from dirigent.robots import load_robot
from dirigent.robots.urdf_build import ASSETS, TABLES, build_urdf

ROBOT_URDF = ASSETS / "nico.urdf"


@pytest.mark.parametrize("name", sorted(TABLES))
def test_generator_reproduces_shipped_urdf(name):
    shipped = (ASSETS / f"{name}.urdf").read_bytes()
    assert build_urdf(name).encode() == shipped
    text = shipped.decode()
    assert "<mesh" not in text and "package://" not in text


def test_generator_check_mode(tmp_path):
    from dirigent.robots.urdf_build import main as build_main

    assert build_main(["--out", str(tmp_path)]) == 0
    assert build_main(["--check", "--out", str(tmp_path)]) == 0
    (tmp_path / "nico.urdf").write_text("<robot/>")
    assert build_main(["--check", "--out", str(tmp_path)]) == 1


def _spec(**changes) -> dict:
    spec = {
        "name": "mini",
        "urdf": str(ROBOT_URDF),
        "base_link": "torso:11",
        "actions": ["r_shoulder_z", "r_shoulder_y", "r_arm_x", "r_elbow_y", "r_wrist_z", "r_wrist_x"],
        "arms": {
            "right": {
                "joints": ["r_shoulder_z", "r_shoulder_y", "r_arm_x", "r_elbow_y", "r_wrist_z", "r_wrist_x"],
                "end_effector": "right_tcp",
                "keypoints": ["right_upper_arm:11", "right_tcp"],
            }
        },
    }
    spec.update(changes)
    return spec


def _write(tmp_path: Path, spec: dict, suffix: str = ".yaml") -> Path:
    path = tmp_path / f"mini{suffix}"
    path.write_text(json.dumps(spec) if suffix == ".json" else yaml.safe_dump(spec))
    return path


def test_custom_spec_loads_with_relative_urdf_and_overrides(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "r.urdf").write_bytes((ASSETS / "nicol.urdf").read_bytes())
    arm = [f"r_joint{i}" for i in range(1, 9)]
    spec = {
        "name": "one_arm",
        "urdf": "sub/r.urdf",
        "base_link": "base_link",
        "camera_link": "right_eye_cam",
        "actions": arm + ["r_grip"],
        "limits": {"r_joint1": ["-pi/4", "pi/4"]},
        "hand_motors": {
            "r_grip": {"range": [0, 1], "joints": {"r_jointI1": ["pi/2", 0], "r_jointM1": [1, 0.5]}}
        },
        "arms": {
            "right": {
                "joints": arm,
                "end_effector": "r_tool0",
                "keypoints": ["r_link4", "r_palm"],
                "hand_motors": ["r_grip"],
            }
        },
    }
    nicol = load_robot("nicol")
    for suffix in (".yaml", ".json"):
        robot = load_robot(_write(tmp_path, spec, suffix))
        assert (
            robot.name == "one_arm"
            and robot.n_actions == 9
            and robot.urdf_path == tmp_path / "sub" / "r.urdf"
        )
        low, high = robot.limits
        assert low[0].item() == pytest.approx(-0.785398, abs=1e-5) and high[8].item() == 1.0
        assert robot.hand_motor_indices("right") == [8]
        q = robot.mid_configuration()
        dof = robot.urdf_joint_values(q)[0]
        assert dof[robot.urdf_joint_names.index("r_jointI1")].item() == pytest.approx(0.785398, abs=1e-5)
        assert dof[robot.urdf_joint_names.index("r_jointM1")].item() == pytest.approx(1.0)
        # base_link is not the URDF root: poses come out relative to it
        full = nicol.link_poses(torch.cat([q[:, :8], torch.zeros(1, 18)], 1), ["base_link", "r_tool0"])
        rel = full["base_link"].inverse() @ full["r_tool0"]
        assert torch.allclose(robot.forward_kinematics(q).position[0, 0], rel[0, :3, 3], atol=1e-5)
        assert robot.forward_kinematics(q).keypoints.shape == (1, 1, 2, 3)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"actions": ["r_shoulder_z", "r_shoulder_z"]}, "actions"),
        ({"actions": ["r_shoulder_z", "no_such_joint"]}, "actions"),
        ({"base_link": "no_link"}, "base_link"),
        ({"camera_link": "no_cam"}, "camera_link"),
        ({"urdf": "missing.urdf"}, "urdf"),
        (
            {
                "arms": {
                    "right": {
                        "joints": ["r_shoulder_z"],
                        "end_effector": "right_tcp",
                        "keypoints": ["right_tcp"],
                    }
                }
            },
            "arms.right.joints",
        ),
        (
            {"arms": {"right": {"joints": [], "end_effector": "nope", "keypoints": ["right_tcp"]}}},
            "arms.right.end_effector",
        ),
        ({"limits": {"r_shoulder_z": [1, -1]}}, "limits.r_shoulder_z"),
        ({"hand_motors": {"g": {"joints": ["bogus"]}}}, "hand_motors.g.joints"),
        ({"hand_motors": {"g": {"joints": ["r_shoulder_z"]}}}, "actions"),
        ({"hand_motors": {"g": {"joints": ["r_thumb_x"], "gain": "pie"}}}, "hand_motors.g.gain"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_specs_name_file_and_field(tmp_path, changes, field):
    path = _write(tmp_path, _spec(**changes))
    with pytest.raises(ValueError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_missing_field_and_unknown_robot(tmp_path):
    spec = _spec()
    del spec["arms"]
    path = _write(tmp_path, spec)
    with pytest.raises(ValueError, match="missing field 'arms'"):
        load_robot(path)
    with pytest.raises(ValueError, match="unknown robot 'pepper'"):
        load_robot("pepper")
    with pytest.raises(ValueError, match="not found"):
        load_robot(tmp_path / "absent.yaml")
    (tmp_path / "broken.yaml").write_text("name: [unclosed")
    with pytest.raises(ValueError, match="broken.yaml"):
        load_robot(tmp_path / "broken.yaml")


def test_show_command(capsys):
    assert main(["robots", "show", "nicol"]) == 0
    out = capsys.readouterr().out
    assert "r_LR1" in out and "l_laser" in out and "left_eye_cam" in out and "mid-limit" in out
    assert main(["robots", "show", "nico"]) == 0
    assert "right_tcp" in capsys.readouterr().out


def test_draw_command_writes_png(tmp_path):
    out = tmp_path / "robot.png"
    assert main(["robots", "draw", "nicol", "--out", str(out), "--poses", "2", "--seed", "3"]) == 0
    with Image.open(out) as im:
        im.verify()
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > im.size[1] > 100


@pytest.mark.parametrize("name", sorted(TABLES))
def test_mujoco_loads_urdf_with_same_kinematics(name):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(ASSETS / f"{name}.urdf"))
    assert model.ngeom > 10  # the visual shapes survive the import
    robot = load_robot(name)
    data = mujoco.MjData(model)
    q = robot.sample(1, torch.Generator().manual_seed(11), dtype=torch.float64)
    dof = robot.urdf_joint_values(q)[0]
    for j, v in zip(robot.urdf_joint_names, dof.tolist(), strict=True):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = v
    mujoco.mj_kinematics(model, data)
    poses = robot.link_poses(q)
    assert robot.base_link == robot.link_names[0]  # MuJoCo's world frame is the URDF root
    for link in robot.end_effectors + ([robot.camera_link] if robot.camera_link else []):
        expected = poses[link][0, :3, 3].numpy()
        assert abs(data.body(link).xpos - expected).max() < 1e-6
