import numpy as np
import pytest
import torch

from dirigent.sim.demonstration import (
    arm_ik,
    bounce,
    end_effector_positions,
    joint_values,
    make_plan,
    robot_setup,
    solve_demonstrations,
)


@pytest.fixture(scope="module")
def demos(robot):
    plans = [make_plan(robot, seed, None, 8.0) for seed in (11, 12)]
    return solve_demonstrations(robot, plans)


def test_plan_scale_and_lengths(robot):
    p = make_plan(robot, 0, None, None)
    assert p.n_targets == 600
    duration = p.target_interval * (p.n_targets - 1)
    assert 180 <= duration <= 300  # the paper's 3 to 5 minutes
    assert make_plan(robot, 0, 20, None).n_targets == 20
    with pytest.raises(ValueError, match="at least 2"):
        make_plan(robot, 0, 1, None)


def test_bounce_stays_in_box_and_turns_only_at_limits():
    lo, hi = np.zeros(3), np.array([0.4, 0.5, 0.3])
    v = np.array([0.05, -0.03, 0.07])
    t = np.linspace(0, 60, 6001)
    p = bounce(np.array([0.1, 0.2, 0.15]), v, lo, hi, t)
    assert (p >= lo - 1e-12).all() and (p <= hi + 1e-12).all()
    d = np.diff(p, axis=0)
    speed = np.abs(d) / np.diff(t)[:, None]
    np.testing.assert_allclose(speed[speed > 1e-9].max(), np.abs(v).max(), rtol=1e-6)
    for k in range(3):  # direction changes happen only next to a limit
        flips = np.flatnonzero(np.sign(d[1:, k]) != np.sign(d[:-1, k])) + 1
        near = np.minimum(np.abs(p[flips, k] - lo[k]), np.abs(p[flips, k] - hi[k]))
        assert near.max() < np.abs(v[k]) * 0.011


def test_joints_within_limits_and_continuous(robot, demos):
    low, high = (x.numpy() for x in robot.limits)
    for d in demos:
        t = np.arange(0, d.duration, 0.02)
        q = joint_values(robot, d, t)
        assert (q >= low - 1e-6).all() and (q <= high + 1e-6).all()
        step = np.abs(np.diff(q, axis=0)).max(axis=0)
        assert step.max() < 0.2, f"joint jumps {step.max():.3f} rad in 20 ms"
        for arm, e in d.ik_error.items():
            assert e.max() < 0.005, f"{arm}: IK error {e.max():.4f} m"


def test_end_effectors_stay_inside_their_boxes(robot, demos):
    setup = robot_setup(robot)
    for d in demos:
        q = joint_values(robot, d, np.arange(0, d.duration, 0.02))
        ee = end_effector_positions(robot, q)
        for i, arm in enumerate(robot.arms):
            lo, hi = (np.array(c) for c in setup.boxes[arm])
            assert (ee[:, i] >= lo - 0.01).all() and (ee[:, i] <= hi + 0.01).all(), arm


def test_same_target_gives_configurations_within_the_documented_spread(robot):
    """CycleIK-like: one smooth posture per target, varied a little between recordings (PostureSpread)."""
    ik = arm_ik(robot, "right")
    goal = np.array([[0.45, -0.45, 1.12], [0.3, -0.25, 1.0], [0.6, -0.65, 1.25]])
    sols = []
    for seed in range(40):
        plan = make_plan(robot, 1000 + seed, 10, None)
        rest, rot = ik.recording_posture(plan.posture["right"], plan.tilt["right"])
        q, err = ik.solve(goal, rest, rot)
        assert err.max() < 1e-3
        sols.append(q)
    sols = np.array(sols)  # [recordings, targets, dof]
    dev = np.abs(sols - sols.mean(axis=0))
    # Documented in docs/simulator.md: per-joint sd 1-4 degrees, every joint within 12 degrees of the mean.
    assert np.degrees(dev.max()) < 12.0
    assert 0.5 < np.degrees(sols.std(axis=0)).max() < 5.0, "recordings differ, but only by a few degrees"
    # The same recording solves the same target the same way, wherever it appears in the path.
    plan = make_plan(robot, 7, 10, None)
    rest, rot = ik.recording_posture(plan.posture["right"], plan.tilt["right"])
    one, _ = ik.solve(goal[:1], rest, rot)
    many, _ = ik.solve(np.concatenate([goal[1:], goal[:1]]), rest, rot)
    np.testing.assert_allclose(one[0], many[-1], atol=1e-9)


def test_hand_orientation_is_held(robot, demos):
    """The hand keeps the recording's orientation (within a few degrees) across the whole box."""
    from pytorch_kinematics.transforms import matrix_to_axis_angle

    ik = arm_ik(robot, "left")
    d = demos[0]
    _, rot = ik.recording_posture(d.plan.posture["left"], d.plan.tilt["left"])
    m = ik.chain.forward_kinematics(torch.as_tensor(d.q_targets[:, ik.idx])).get_matrix()[:, :3, :3]
    angle = matrix_to_axis_angle(rot @ m.transpose(1, 2)).norm(dim=1)
    assert np.degrees(float(angle.max())) < 15.0


def test_hand_motors_hold_a_relaxed_posture(robot, demos):
    low, high = (x.numpy() for x in robot.limits)
    idx = [i for a in robot.arms for i in robot.hand_motor_indices(a)]
    for d in demos:
        q = joint_values(robot, d, np.arange(0, d.duration, 0.02))[:, idx]
        assert (q >= low[idx]).all() and (q <= high[idx]).all()
        np.testing.assert_array_equal(q, np.broadcast_to(q[0], q.shape))  # held: nothing invisible moves
        assert np.abs(q[0] - robot_setup(robot).hand_rest).max() < 0.3


def test_too_short_recordings_are_refused(robot):
    with pytest.raises(ValueError, match="under a second"):
        make_plan(robot, 0, None, 0.4)


def test_nicol_boxes_have_the_papers_range_and_every_corner_is_reached(robot):
    """30 cm deep (x), 50 cm wide (y), 40 cm high (z): the paper's x (up-down) 40, y 50, z (depth) 30 cm."""
    setup = robot_setup(robot)
    for arm in robot.arms:
        lo, hi = (np.array(c) for c in setup.boxes[arm])
        np.testing.assert_allclose(hi - lo, [0.30, 0.50, 0.40], atol=1e-9)
        ik = arm_ik(robot, arm)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        rest, rot = ik.recording_posture(np.zeros(ik.dof), np.zeros(3))
        _, err = ik.solve(corners, rest, rot)
        assert err.max() < 1e-3, f"{arm} arm misses a box corner by {err.max() * 1000:.1f} mm"
