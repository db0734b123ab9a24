"""Where the person stands per robot (the spec's `sim.person_distance`): NICOL's and NICO's people stand where
they were built to (their recordings unchanged), another robot's are moved, and the field is checked."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from dirigent.robots import load_robot
from dirigent.robots.ik import SETUPS, robot_setup
from dirigent.sim.participants import STANCE_DISTANCE, load_participants, place
from dirigent.sim.placement import fit_margin, nearest_stance, person_distance
from dirigent.sim.recording import robot_reference


def test_nicol_and_nico_people_stand_where_they_were_built():
    assert robot_setup(load_robot("nicol")).person_distance == STANCE_DISTANCE
    assert SETUPS["nico"].person_distance == STANCE_DISTANCE
    person = load_participants(None, 1)[0]
    assert place(person, STANCE_DISTANCE) is person  # not even a copy: NICOL's recordings stay bit-identical


def test_place_maps_the_built_range_onto_the_robots():
    person = load_participants(None, 1)[0]
    for own, want in ((1.9, 1.2), (2.2, 1.5), (2.05, 1.35), (1.82, 1.12)):
        p = dataclasses.replace(person, stance={**person.stance, "distance": own})
        moved = place(p, (1.2, 1.5))
        assert moved.stance["distance"] == pytest.approx(want)
        assert moved.stance["lateral"] == p.stance["lateral"] and p.stance["distance"] == own
    assert place(p, (2.4, 3.0)).stance["distance"] == pytest.approx(2.4 + (1.82 - 1.9) * 2)
    assert nearest_stance((1.2, 1.5)) == pytest.approx(1.12)


def test_the_fit_check_sees_a_person_leave_the_frame():
    """The fit check (placement rule 3) is a worst case: NICOL's own people, at its nearest stance, miss it
    by a few per cent (a hand at a box's outer corner), a person 0.6 m nearer by far; so a robot derived like
    NICOL would have its people stand a little farther back than NICOL's."""
    nicol = load_robot("nicol")
    setup = robot_setup(nicol)
    people = load_participants(None)
    cam = nicol.camera_pose().double().numpy()
    ref = robot_reference(nicol, setup)
    assert -0.1 < fit_margin(cam, people, ref, setup.boxes, nearest_stance(STANCE_DISTANCE)) < 0.02
    far, near = (fit_margin(cam, people, ref, setup.boxes, d) for d in (3.0, 1.2))
    assert far > 0.05 and near < -0.2  # the check sees a person nearer leave the frame
    distance, notes = person_distance(nicol, setup, people)
    assert distance[0] > 1.9 and distance[1] - distance[0] == pytest.approx(0.3)
    assert "upper body" in notes[0]


def _spec_with_sim(spec_robot, sim: dict):
    path = spec_robot()
    spec = yaml.safe_load(path.read_text())
    nico = SETUPS["nico"]
    spec["sim"] = {
        "boxes": {"right": [list(c) for c in nico.boxes["right"]]},
        "shoulder_link": dict(nico.shoulder_link),
        "mirror": dict(nico.mirror),
        "arm_points": {"right": list(nico.arm_points["right"])},
        "hand_rest": {},
        **sim,
    }
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_spec_person_distance_is_optional_and_checked(spec_robot):
    assert robot_setup(load_robot(_spec_with_sim(spec_robot, {}))).person_distance == STANCE_DISTANCE
    robot = load_robot(_spec_with_sim(spec_robot, {"person_distance": [1.2, "1.2 + 3/10"]}))
    assert robot_setup(robot).person_distance == pytest.approx((1.2, 1.5))
    for bad, says in (
        ([1.5, 1.2], "low 1.5 must be below high 1.2"),
        ([0.1, 0.4], "0.3 to 6"),
        ([2.0, 9.0], "0.3 to 6"),
        (1.5, "expected \\[low, high\\]"),
    ):
        with pytest.raises(ValueError, match=rf"field 'sim.person_distance'.*{says}"):
            load_robot(_spec_with_sim(spec_robot, {"person_distance": bad}))


def test_people_of_a_nearer_robot_stand_nearer_in_a_recording(monkeypatch):
    """`simulate` places the recording's person by the robot's setup (the stance jitter mapped with it)."""
    from dirigent.sim import recording
    from dirigent.sim.demonstration import make_plan, solve_demonstrations
    from dirigent.sim.recording import StageTimer, StreamConfig, simulate

    robot = load_robot("nicol")
    person = load_participants(None, 1)[0]
    demo = solve_demonstrations(robot, [make_plan(robot, 3, None, 2.0)])[0]
    cam, ref = robot.camera_pose().double().numpy(), robot_reference(robot)
    got = {}
    for name, distance in (("built", STANCE_DISTANCE), ("near", (1.3, 1.6))):
        setup = dataclasses.replace(SETUPS["nicol"], person_distance=distance)
        monkeypatch.setattr(recording, "robot_setup", lambda r, s=setup: s)
        rec, renderer = simulate(robot, person, demo, "p", 7, StreamConfig(), ref, cam, 32, StageTimer())
        renderer.close()
        got[name] = rec.person.stance["distance"]
    assert abs(got["built"] - person.stance["distance"]) <= 0.08
    assert got["near"] == pytest.approx(got["built"] - 0.6)  # the same draw, moved by the ranges' offset
