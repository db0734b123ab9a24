import dataclasses

import numpy as np

from dirigent.sim.human import HIGH, LOW, ArmModel, sway_rotations
from dirigent.sim.imitation import imitate
from dirigent.sim.participants import SIDES
from dirigent.sim.recording import robot_reference
from dirigent.sim.scene import person_transform


def quiet(person, lag=0.4, anticipation=0.0):
    t = dataclasses.replace(
        person.traits,
        perception_noise=0.0,
        motor_noise=0.0,
        tremor=0.0,
        lag=lag,
        lag_jitter=1e-9,
        anticipation=anticipation,
        arm_noise=0.0,
        swivel_offset=0.0,
        sway=0.0,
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
        # No lean (tested on its own below): what remains is the arm IK's own error.
        person = dataclasses.replace(person, traits=dataclasses.replace(person.traits, sway=0.0))
        im = imitate(person, ref, t, ee, frames, np.random.default_rng(1))
        arms = ArmModel(person)
        for s in SIDES:
            step = np.abs(np.diff(im.q[s][:, :4], axis=0)).max(axis=1)
            assert np.median(step) < 0.05, "a slow robot is followed by slow arm motion"
            assert (step > 0.3).mean() < 0.01, "no jitter between branches of the redundant arm"
            palm = np.einsum("nij,nj->ni", sway_rotations(im.sway), arms.fk(im.q[s], s)[0][:, 3])
            err = np.linalg.norm(palm - im.targets[s], axis=1)  # where the leaning body puts the palm
            assert np.percentile(err, 99) < 0.01
            assert ((im.q[s] >= LOW - 1e-9) & (im.q[s] <= HIGH + 1e-9)).all()


def _palm_track(robot, person, y_path, t, frames):
    ref = robot_reference(robot)
    right = np.stack([np.full_like(t, 0.45), y_path, np.full_like(t, 1.1)], 1)
    left = np.tile([0.45, 0.45, 1.1], (len(t), 1))
    im = imitate(person, ref, t, {"right": right, "left": left}, frames, np.random.default_rng(0))
    return palms_world(person, im.q)["l"][:, 1]


def test_anticipation_shortens_the_lag_away_from_reversals(robot, people):
    """A person who extrapolates the slow motion follows with ~lag - anticipation, and overshoots a
    reversal; without anticipation the whole delay shows."""
    t = np.arange(0, 16, 0.02)
    # The robot's right hand goes outward (-y) at 3 cm/s for 8 s, then comes back.
    y = -0.3 - 0.03 * np.where(t < 8, t, 16 - t)
    frames = np.arange(1.0, 15.0, 1 / 30)
    plain = _palm_track(robot, quiet(people[0], lag=0.35), y, t, frames)
    sharp = _palm_track(robot, quiet(people[0], lag=0.35, anticipation=0.25), y, t, frames)

    # On the straight part the anticipating person is ahead of the plain one by the anticipation.
    sel = (frames > 2.5) & (frames < 6.5)
    v_plain = np.gradient(plain, frames)[sel].mean()
    offset = (sharp[sel] - plain[sel]).mean() / v_plain  # seconds the sharp track is ahead
    assert 0.2 < offset < 0.3, f"anticipation of 0.25 s makes the imitation {offset:.3f} s earlier"
    # At the reversal the anticipating person overshoots (goes further outward than the plain one) ...
    around = (frames > 7.5) & (frames < 9.5)
    assert sharp[around].min() < plain[around].min() - 0.003
    # ... and is back on the robot's path afterwards.
    late = (frames > 12) & (frames < 14)
    assert np.abs(sharp[late] - plain[late]).max() < 0.02


def _agreement(person, q, side, robot_swivel):
    """Per frame the cosine between the person's swivel direction and the robot's (mirrored)."""
    from dirigent.sim.imitation import swivel_direction

    p = ArmModel(person).fk(q, side)[0]
    return (robot_swivel * swivel_direction(p[:, 0], p[:, 1], p[:, 2])).sum(1)


def test_the_elbow_follows_the_robot_elbow(robot, people):
    """The person copies where the robot's elbow points (mirrored), not a fixed habit of their own."""
    from dirigent.sim.demonstration import arm_points, joint_values, make_plan, solve_demonstrations
    from dirigent.sim.imitation import mirror, swivel_direction

    ref = robot_reference(robot)
    person = quiet(people[1], lag=0.05)
    plan = make_plan(robot, 3, None, 40.0)
    demo = solve_demonstrations(robot, [plan])[0]
    t = np.arange(0, demo.duration, 0.02)
    pts = arm_points(robot, joint_values(robot, demo, t))
    frames = np.arange(1.0, demo.duration - 1.0, 1 / 15)
    guided = imitate(person, ref, t, pts, frames, np.random.default_rng(0))
    habit = imitate(person, ref, t, {a: v[:, -1] for a, v in pts.items()}, frames, np.random.default_rng(0))
    for arm, side in ref.mirror.items():
        r = pts[arm][np.searchsorted(t, frames)]
        robot_swivel = mirror(swivel_direction(r[:, 0], r[:, 1], r[:, 2]), r[0, 0, 1], side)

        follow, own = (_agreement(person, im.q[side], side, robot_swivel) for im in (guided, habit))
        assert np.median(follow) > 0.8, f"{side}: the elbow points where the robot's does"
        assert np.median(follow) > np.median(own) + 0.15, f"{side}: better than the person's own habit"
        assert (follow > own).mean() > 0.7


def test_the_body_sways_and_the_hands_compensate(robot, people):
    from dirigent.sim.human import sway_rotations

    ref = robot_reference(robot)
    t = np.arange(0, 20, 0.02)
    ee = {"right": np.tile([0.45, -0.45, 1.1], (len(t), 1)), "left": np.tile([0.45, 0.45, 1.1], (len(t), 1))}
    frames = np.arange(1, 19, 1 / 15)
    base = quiet(people[0])
    swaying = dataclasses.replace(
        base, traits=dataclasses.replace(base.traits, sway=0.02, sway_compensation=1.0)
    )
    im = imitate(swaying, ref, t, ee, frames, np.random.default_rng(2))
    assert im.sway.shape == (len(frames), 2) and np.abs(im.sway).max() > 0.01
    assert np.abs(np.diff(im.sway, axis=0)).max() < 0.002, "a slow lean, not a shake"
    arms = ArmModel(swaying)
    R = sway_rotations(im.sway)
    for s in SIDES:
        palm = np.einsum("nij,nj->ni", R, arms.fk(im.q[s], s)[0][:, 3])  # where the leaning body puts it
        assert np.percentile(np.linalg.norm(palm - im.targets[s], axis=1), 95) < 0.01
        shoulder = np.einsum("nij,j->ni", R, arms.rest[s][0])
        assert np.ptp(shoulder, axis=0).max() > 0.02, "the shoulders move with the lean"
