import numpy as np
import pytest

from dirigent.sim.demonstration import (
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


def test_same_position_reached_with_different_configurations(robot):
    # Same path, different restart seeds: the redundant arm ends up in different joint configurations.
    a = make_plan(robot, 5, 6, None)
    b = make_plan(robot, 5, 6, None)
    b.seed = 99
    da, db = solve_demonstrations(robot, [a, b])
    idx = robot.arm_joint_indices("right")
    np.testing.assert_allclose(da.targets["right"], db.targets["right"])
    ea = end_effector_positions(robot, da.q_targets)[:, 0]
    eb = end_effector_positions(robot, db.q_targets)[:, 0]
    assert np.abs(ea - eb).max() < 0.01
    assert np.abs(da.q_targets[:, idx] - db.q_targets[:, idx]).max() > 0.2


def test_hand_motors_vary_slowly_within_limits(robot, demos):
    low, high = (x.numpy() for x in robot.limits)
    idx = [i for a in robot.arms for i in robot.hand_motor_indices(a)]
    q = joint_values(robot, demos[0], np.arange(0, demos[0].duration, 0.02))[:, idx]
    assert (q >= low[idx]).all() and (q <= high[idx]).all()
    assert np.abs(np.diff(q, axis=0)).max() < 0.05
    assert q.std(axis=0).min() > 0.0


def test_too_short_recordings_are_refused(robot):
    with pytest.raises(ValueError, match="under a second"):
        make_plan(robot, 0, None, 0.4)
