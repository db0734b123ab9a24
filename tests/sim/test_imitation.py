import dataclasses

import numpy as np

from dirigent.sim.human import HIGH, LOW, ArmModel
from dirigent.sim.imitation import imitate
from dirigent.sim.participants import SIDES
from dirigent.sim.recorder import robot_reference
from dirigent.sim.scene import person_transform


def quiet(person, lag=0.4):
    t = dataclasses.replace(
        person.traits, perception_noise=0.0, motor_noise=0.0, tremor=0.0, lag=lag, lag_jitter=1e-9
    )
    return dataclasses.replace(person, traits=t)


def palms_world(person, q):
    R, t = person_transform(person)
    arms = ArmModel(person)
    return {s: arms.fk(q[s], s)[0][:, 3] @ R.T + t for s in SIDES}


def test_mirror_imitation_with_lag(robot, people):
    ref = robot_reference(robot)
    person = quiet(people[0])
    t = np.arange(0, 12, 0.02)
    # The robot's right hand moves outward (-y) and then forward (+x); its left hand stays still.
    right = np.stack(
        [0.4 + 0.02 * np.clip(t - 6, 0, None), -0.3 - 0.03 * np.clip(t, 0, 6), np.full_like(t, 1.1)], 1
    )
    left = np.tile([0.45, 0.45, 1.1], (len(t), 1))
    frames = np.arange(0.5, 11.5, 1 / 15)
    im = imitate(person, ref, t, {"right": right, "left": left}, frames, np.random.default_rng(0))
    palms = palms_world(person, im.q)
    lp = palms["l"]  # the person's left hand copies the robot's right hand
    early, mid, late = (np.argmin(np.abs(frames - x)) for x in (1.0, 5.5, 10.5))
    assert lp[mid, 1] < lp[early, 1] - 0.05, "outward for the robot (-y) is outward for the person (-y)"
    assert lp[late, 0] < lp[mid, 0] - 0.03, "the robot reaching forward (+x) makes the person reach (-x)"
    assert np.ptp(palms["r"], axis=0).max() < 0.01, "the other hand stays still"
    # The reaction lags by the person's lag: the lateral motion stops 0.4 s after the robot's does.
    moving = np.abs(np.gradient(lp[:, 1], frames)) > 0.005
    stop = frames[np.flatnonzero(moving)[np.flatnonzero(moving) < late].max()]
    assert 6.2 < stop < 6.6
    for s in SIDES:
        assert np.abs(ArmModel(person).fk(im.q[s], s)[0][:, 3] - im.targets[s]).max() < 0.01


def test_the_person_does_not_copy_joint_values(robot, people):
    """Different people reach the same robot pose with their own arm angles (the redundancy stays)."""
    ref = robot_reference(robot)
    t = np.arange(0, 4, 0.02)
    ee = {"right": np.tile([0.45, -0.45, 1.1], (len(t), 1)), "left": np.tile([0.45, 0.45, 1.1], (len(t), 1))}
    frames = np.array([2.0, 3.0])
    qa = imitate(quiet(people[0]), ref, t, ee, frames, np.random.default_rng(0)).q["l"]
    qb = imitate(quiet(people[1]), ref, t, ee, frames, np.random.default_rng(0)).q["l"]
    assert np.abs(qa - qb).max() > 0.1


def test_noise_makes_imitation_imperfect_but_deterministic(robot, people):
    ref = robot_reference(robot)
    t = np.arange(0, 6, 0.02)
    ee = {"right": np.tile([0.45, -0.45, 1.1], (len(t), 1)), "left": np.tile([0.45, 0.45, 1.1], (len(t), 1))}
    frames = np.arange(1, 5, 1 / 15)
    a = imitate(people[0], ref, t, ee, frames, np.random.default_rng(4))
    b = imitate(people[0], ref, t, ee, frames, np.random.default_rng(4))
    np.testing.assert_array_equal(a.q["l"], b.q["l"])
    assert np.ptp(a.targets["l"], axis=0).max() > 0.005  # a still robot, yet the hand drifts


def test_imitation_is_smooth_and_accurate(robot, people):
    from dirigent.sim.demonstration import bounce, robot_setup

    ref = robot_reference(robot)
    setup = robot_setup(robot)
    t = np.arange(0, 40, 0.02)
    ee = {
        arm: bounce(np.array(lo) + 0.1, np.array([0.05, -0.04, 0.03]), np.array(lo), np.array(hi), t)
        for arm, (lo, hi) in setup.boxes.items()
    }
    frames = np.arange(0.2, 39.8, 1 / 15)
    for person in people:
        im = imitate(person, ref, t, ee, frames, np.random.default_rng(1))
        arms = ArmModel(person)
        for s in SIDES:
            step = np.abs(np.diff(im.q[s][:, :4], axis=0)).max(axis=1)
            assert np.median(step) < 0.05, "a slow robot is followed by slow arm motion"
            assert (step > 0.3).mean() < 0.01, "no jitter between branches of the redundant arm"
            err = np.linalg.norm(arms.fk(im.q[s], s)[0][:, 3] - im.targets[s], axis=1)
            assert np.percentile(err, 99) < 0.01
            assert ((im.q[s] >= LOW - 1e-9) & (im.q[s] <= HIGH + 1e-9)).all()
