"""The project's own URDFs give the same kinematics as the reference descriptions."""

from __future__ import annotations

import pytest
import pytorch_kinematics as pk
import torch

N = 1000


def _reference_th(robot, ref, q):
    """Our full DOF vector scattered into the reference chain's DOF order (missing DOF stay 0)."""
    names = ref.get_joint_parameter_names()
    ours = robot.urdf_joint_values(q)
    th = torch.zeros(q.shape[0], len(names), dtype=ours.dtype)
    for i, j in enumerate(robot.urdf_joint_names):
        th[:, names.index(j)] = ours[:, i]
    return th


def _quat_close(a, b):
    """Max elementwise difference of unit quaternions, up to sign."""
    return torch.minimum((a - b).abs().amax(-1), (a + b).abs().amax(-1)).max().item()


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_end_effectors_and_keypoints_match_reference(robots, reference_chains, name):
    robot = robots[name]
    ref = reference_chains[name].to(dtype=torch.float64)
    q = robot.sample(N, torch.Generator().manual_seed(1), dtype=torch.float64)
    fk = robot.forward_kinematics(q)
    assert fk.position.shape == (N, len(robot.arms), 3)
    assert fk.quaternion.shape == (N, len(robot.arms), 4)
    assert fk.keypoints.shape == (N, len(robot.arms), robot.n_keypoints, 3)
    assert (fk.quaternion[..., 0] >= 0).all()
    T = ref.forward_kinematics(_reference_th(robot, ref, q))
    base = T[robot.base_link].get_matrix().inverse()
    for k, arm in enumerate(robot.spec.arms):
        m = base @ T[arm.end_effector].get_matrix()
        assert (m[:, :3, 3] - fk.position[:, k]).abs().max().item() < 1e-4
        assert _quat_close(pk.matrix_to_quaternion(m[:, :3, :3]), fk.quaternion[:, k]) < 1e-4
        for i, link in enumerate(arm.keypoints):
            p = (base @ T[link].get_matrix())[:, :3, 3]
            assert (p - fk.keypoints[:, k, i]).abs().max().item() < 1e-4


def test_reference_hand_joints_match(robots, reference_chains):
    """Finger tips follow the hand motors exactly as in the reference URDF."""
    robot = robots["nicol"]
    ref = reference_chains["nicol"].to(dtype=torch.float64)
    q = robot.sample(200, torch.Generator().manual_seed(2), dtype=torch.float64)
    tips = [f"{s}_{f}tip" for s in "rl" for f in "TIMRL"]
    ours = robot.link_poses(q, tips)
    T = ref.forward_kinematics(_reference_th(robot, ref, q))
    for t in tips:
        assert (ours[t] - T[t].get_matrix()).abs().max().item() < 1e-6


def test_camera_pose_matches_reference(robots, reference_chains):
    robot = robots["nicol"]
    ref = reference_chains["nicol"].to(dtype=torch.float64)
    pose = robot.camera_pose()
    assert pose.shape == (4, 4)
    th = torch.zeros(1, len(ref.get_joint_parameter_names()), dtype=torch.float64)
    expected = ref.forward_kinematics(th)["left_eye_cam"].get_matrix()[0]
    assert torch.allclose(pose.double(), expected, atol=1e-6)
    # The camera does not move with the arms (the head joints are not actions).
    q = robot.sample(8, torch.Generator().manual_seed(3))
    assert torch.allclose(robot.camera_pose(q), pose.expand(8, 4, 4), atol=1e-6)


def test_nico_has_no_camera(robots):
    with pytest.raises(ValueError, match="camera_link"):
        robots["nico"].camera_pose()


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_arm_chain_matches_full_fk(robots, name):
    robot = robots[name]
    q = robot.sample(16, torch.Generator().manual_seed(4))
    fk = robot.forward_kinematics(q)
    for k, arm in enumerate(robot.arms):
        chain = robot.arm_chain(arm)
        assert chain.get_joint_parameter_names() == list(robot.spec.arms[k].joints)
        idx = robot.arm_joint_indices(arm)
        m = chain.forward_kinematics(q[:, idx]).get_matrix()
        assert torch.allclose(m[:, :3, 3], fk.position[:, k], atol=1e-5)
