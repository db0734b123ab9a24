"""Limits, normalisation, hand-motor mapping, gradients, batching and autocast."""

from __future__ import annotations

import math

import pytest
import torch

from dirigent.robots import load_robot


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_normalize_roundtrip_and_clamp(robots, name):
    robot = robots[name]
    low, high = robot.limits
    assert low.dtype == high.dtype == torch.float32 and low.shape == (robot.n_actions,)
    q = robot.sample(64, torch.Generator().manual_seed(0))
    x = robot.normalize(q)
    assert x.min() >= -1 - 1e-6 and x.max() <= 1 + 1e-6
    assert torch.allclose(robot.denormalize(x), q, atol=1e-5)
    assert torch.allclose(robot.normalize(low[None]), -torch.ones(1, robot.n_actions), atol=1e-6)
    assert torch.allclose(robot.normalize(high[None]), torch.ones(1, robot.n_actions), atol=1e-6)
    wild = (q - 0.5) * 10
    c = robot.clamp(wild)
    assert (c >= low).all() and (c <= high).all()
    inside = (wild >= low) & (wild <= high)
    assert torch.equal(c[inside], wild[inside])


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_arm_limits_equal_reference(robots, reference_chains, name):
    robot = robots[name]
    ref = reference_chains[name]
    lo, hi = ref.get_joint_limits()
    ref_names = ref.get_joint_parameter_names()
    low, high = robot.limits
    for arm in robot.arms:
        for i in robot.arm_joint_indices(arm):
            j = ref_names.index(robot.action_names[i])
            assert low[i].item() == pytest.approx(lo[j], abs=1e-6)
            assert high[i].item() == pytest.approx(hi[j], abs=1e-6)


def test_nicol_action_vector(robots):
    robot = robots["nicol"]
    hand = ["T0", "T1", "I1", "M1", "LR1"]
    expected = [f"{s}_{x}" for s in "rl" for x in [f"joint{i}" for i in range(1, 9)] + hand]
    assert robot.action_names == expected and robot.n_actions == 26
    assert robot.arms == ["right", "left"]
    assert robot.end_effectors == ["r_laser", "l_laser"]
    assert robot.arm_joint_indices("left") == list(range(13, 21))
    assert robot.hand_motor_indices("right") == list(range(8, 13))
    assert robots["nico"].action_names[:6] == [
        "r_shoulder_z",
        "r_shoulder_y",
        "r_arm_x",
        "r_elbow_y",
        "r_wrist_z",
        "r_wrist_x",
    ]
    with pytest.raises(ValueError, match="no arm"):
        robot.arm_joint_indices("middle")


def test_hand_motors_stay_inside_finger_limits(robots, reference_chains):
    robot = robots["nicol"]
    ref = reference_chains["nicol"]
    lo, hi = ref.get_joint_limits()
    ref_names = ref.get_joint_parameter_names()
    motors = [i for arm in robot.arms for i in robot.hand_motor_indices(arm)]
    sweep = torch.linspace(-math.pi, math.pi, 101, dtype=torch.float64)
    q = robot.sample(101, torch.Generator().manual_seed(5), dtype=torch.float64)
    q[:, motors] = sweep[:, None]
    dof = robot.urdf_joint_values(q)
    driven = {j for m in robot.spec.hand_motors.values() for j in m.joints}
    assert len(driven) == 32
    for j in driven:
        col = robot.urdf_joint_names.index(j)
        r = ref_names.index(j)
        assert dof[:, col].min() >= lo[r] - 1e-9 and dof[:, col].max() <= hi[r] + 1e-9
        # motor -pi opens every finger joint fully; +pi closes T0 fully and the others to a third each
        assert dof[0, col].item() == pytest.approx(lo[r], abs=1e-9)
        full = hi[r] if j.endswith("T0") else math.pi / 3
        assert dof[-1, col].item() == pytest.approx(full)
    m = robot.spec.hand_motors["r_T1"]
    assert m.joints == ("r_jointT1", "r_jointT2", "r_jointT3")
    assert m.gains == (1 / 6,) * 3 and m.offsets == pytest.approx((math.pi / 6,) * 3)
    t0 = dof[:, robot.urdf_joint_names.index("r_jointT0")]
    assert t0[0].item() == pytest.approx(0.0) and t0[-1].item() == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_gradients_match_finite_differences(robots, name):
    robot = robots[name]
    q = robot.sample(3, torch.Generator().manual_seed(6), dtype=torch.float64).requires_grad_(True)

    def f(x):
        fk = robot.forward_kinematics(x)
        return fk.position, fk.quaternion, fk.keypoints

    assert torch.autograd.gradcheck(f, (q,), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_batch_shapes_and_single_precision(robots):
    robot = robots["nicol"]
    q = robot.sample(6, torch.Generator().manual_seed(7))
    fk = robot.forward_kinematics(q.reshape(2, 3, -1))
    assert fk.position.shape == (2, 3, 2, 3) and fk.keypoints.shape == (2, 3, 2, robot.n_keypoints, 3)
    fk64 = robot.forward_kinematics(q.double())
    assert fk.position.dtype == torch.float32 and fk64.position.dtype == torch.float64
    assert torch.allclose(fk.position.reshape(6, 2, 3).double(), fk64.position, atol=1e-5)
    with pytest.raises(ValueError, match="expected q"):
        robot.forward_kinematics(torch.zeros(2, 5))


def test_forward_kinematics_under_autocast(robots):
    robot = robots["nicol"]
    q = robot.sample(4, torch.Generator().manual_seed(8)).requires_grad_(True)
    expected = robot.forward_kinematics(q).position
    with torch.autocast("cpu", dtype=torch.bfloat16):
        fk = robot.forward_kinematics(q.to(torch.bfloat16))
        fk32 = robot.forward_kinematics(q)
    assert fk32.position.dtype == torch.float32
    assert torch.allclose(fk32.position, expected, atol=1e-6)
    assert torch.allclose(fk.position, expected, atol=0.05)  # bf16 input rounding only
    fk32.position.sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all()


def test_link_poses_and_to(robots):
    robot = robots["nico"]
    q = robot.sample(2, torch.Generator().manual_seed(9))
    poses = robot.link_poses(q)
    assert set(poses) == set(robot.link_names) and poses["torso:11"].shape == (2, 4, 4)
    assert torch.allclose(poses["torso:11"], torch.eye(4).expand(2, 4, 4))
    assert torch.allclose(poses["right_tcp"][:, :3, 3], robot.forward_kinematics(q).position[:, 0])
    with pytest.raises(ValueError, match="unknown links"):
        robot.link_poses(q, ["nope"])
    fresh = load_robot("nicol")
    assert fresh.to(dtype=torch.float64) is fresh
    assert fresh.camera_pose().dtype == torch.float64 and fresh.limits[0].dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu(robots):
    robot = robots["nicol"]
    q = robot.sample(32, torch.Generator().manual_seed(10))
    cpu = robot.forward_kinematics(q)
    gpu = robot.forward_kinematics(q.cuda().requires_grad_(True))
    assert gpu.position.device.type == "cuda"
    assert torch.allclose(gpu.position.cpu(), cpu.position, atol=1e-5)
    assert torch.allclose(gpu.quaternion.cpu(), cpu.quaternion, atol=1e-5)
    with torch.autocast("cuda", dtype=torch.bfloat16):
        fk = robot.forward_kinematics(q.cuda())
    assert fk.position.dtype == torch.float32


@pytest.mark.parametrize("name", ["nicol", "nico"])
def test_float32_limits_and_clamp_stay_inside_the_urdf_limits(name):
    robot = load_robot(name)
    low64 = torch.tensor([robot.spec.limits[a][0] for a in robot.action_names], dtype=torch.float64)
    high64 = torch.tensor([robot.spec.limits[a][1] for a in robot.action_names], dtype=torch.float64)
    low, high = robot.limits
    assert low.dtype == torch.float32
    assert bool((low.double() >= low64).all()) and bool((high.double() <= high64).all())
    assert float((high.double() - high64).abs().max()) < 1e-6
    assert float((low.double() - low64).abs().max()) < 1e-6
    wild = torch.tensor([[-1e9] * robot.n_actions, [1e9] * robot.n_actions])
    for dtype in (torch.float32, torch.float64):
        c = robot.clamp(wild.to(dtype)).double()
        assert bool((c >= low64).all()) and bool((c <= high64).all())
    s = robot.sample(200, torch.Generator().manual_seed(0)).double()
    assert bool((s >= low64).all()) and bool((s <= high64).all())
