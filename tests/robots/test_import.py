"""`dirigent robots import` on real URDFs of example-robot-data (a test dependency): G1 with hands, TALOS,
Baxter. The imported spec's FK must equal pytorch-kinematics on the *original* file (its locked joints at
their lock values, mimic joints from the original's <mimic> tags) to 0.1 mm over 1000 random poses."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch

from dirigent.cli import main
from dirigent.robots import load_robot
from dirigent.robots.examples import example_urdf
from dirigent.robots.importer import ImportOptions, import_urdf
from dirigent.robots.robot import build_chain

ROBOTS = ("g1", "talos", "baxter")


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    root = tmp_path_factory.mktemp("robots")
    return {
        r: import_urdf(example_urdf(f"example-robot-data:{r}"), root / r, ImportOptions(name=r))
        for r in ROBOTS
    }


def reference_poses(info: dict, robot, q: torch.Tensor) -> dict[str, torch.Tensor]:
    """Link poses from the original URDF (pytorch-kinematics), moved into the imported base frame."""
    src = Path(info["source"]).read_text()
    chain = build_chain(src).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    mimic = {
        j.get("name"): (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
        for j in ET.fromstring(src).findall("joint")
        if (m := j.find("mimic")) is not None
    }
    th = robot.urdf_joint_values(q)
    vals = {n: th[:, i] for i, n in enumerate(robot.urdf_joint_names) if n not in mimic}
    vals.update({n: torch.full((len(q),), v, dtype=torch.float64) for n, v in info["locks"].items()})
    for n, (master, mult, off) in mimic.items():
        if n not in vals:
            vals[n] = mult * vals[master] + off
    full = torch.stack([vals[n] for n in names], dim=-1)
    T = chain.forward_kinematics(full)
    base = torch.tensor(info["root"]["T_old_root"], dtype=torch.float64)
    return {k: base @ v.get_matrix() for k, v in T.items()}


@pytest.mark.parametrize("name", ROBOTS)
def test_fk_equals_the_original_urdf(imported, name):
    result = imported[name]
    robot = load_robot(result.spec_path)
    q = robot.sample(1000, torch.Generator().manual_seed(0), dtype=torch.float64)
    ref = reference_poses(result.info, robot, q)
    links = [x for x in robot.link_names if x in ref]
    assert len(links) >= 40  # every link of the original, the imported root and camera aside
    mine = robot.link_poses(q, links)
    for x in links:
        err = (ref[x][:, :3, 3] - mine[x][:, :3, 3]).norm(dim=-1).max().item()
        rot = (ref[x][:, :3, :3] - mine[x][:, :3, :3]).abs().max().item()
        assert err < 1e-4 and rot < 1e-6, f"{name} {x}: {err * 1000:.4f} mm, rotation {rot:.2e}"


def test_the_reference_notices_a_wrong_lock(imported):
    """The FK comparison fails when the locked pose differs (the test can fail)."""
    result = imported["g1"]
    robot = load_robot(result.spec_path)
    info = json.loads(json.dumps(result.info))
    info["locks"]["waist_pitch_joint"] += 0.05
    q = robot.sample(10, torch.Generator().manual_seed(1), dtype=torch.float64)
    ref = reference_poses(info, robot, q)
    hand = robot.link_poses(q, ["left_hand_palm_link"])["left_hand_palm_link"]
    assert (ref["left_hand_palm_link"][:, :3, 3] - hand[:, :3, 3]).norm(dim=-1).min() > 0.01


def test_decisions(imported):
    g1, talos, baxter = (load_robot(imported[r].spec_path) for r in ROBOTS)
    # G1: 7 arm joints + 7 finger joints per side; waist and legs locked; feet on the floor.
    assert g1.n_actions == 28 and g1.arms == ["right", "left"]
    assert {"waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint", "left_knee_joint"} <= set(
        imported["g1"].info["locks"]
    )
    assert 0.75 < imported["g1"].info["root"]["T_old_root"][2][3] < 0.85  # pelvis height
    # G1's left fingers bend the other way: their motors are turned so both hands share the ranges, and the
    # mirror augmentation (arms swapped, y reflected) has an exact sign pattern.
    from dirigent.training.augment import mirror_map

    for robot in (g1,):
        lo, hi = robot.limits
        r, l_ = robot.hand_motor_indices("right"), robot.hand_motor_indices("left")
        assert torch.equal(lo[r], lo[l_]) and torch.equal(hi[r], hi[l_])
        mirror_map(robot)
    # TALOS: the gripper's six mimic joints become one motor with the original's multipliers.
    motor = talos.spec.hand_motors["gripper_left"]
    assert len(motor.joints) == 7 and "torso_2_joint" in imported["talos"].info["locks"]
    # Baxter: Collada meshes converted to STL.
    folder = imported["baxter"].spec_path.parent
    assert list(folder.rglob("*.stl")) and not list(folder.rglob("*.DAE"))
    for robot in (g1, talos, baxter):
        fk = robot.forward_kinematics(robot.mid_configuration())
        assert fk.position[0, 1, 1] > fk.position[0, 0, 1]  # left hand on +y
        cam = robot.camera_pose()
        assert cam[2, 3] > fk.position[0, :, 2].max() - 0.3
        assert torch.allclose(cam[:3, 2], torch.tensor([1.0, 0.0, 0.0]), atol=1e-5)  # looking forward


def test_cli_prints_decisions_and_refuses_bad_choices(tmp_path, capsys):
    out = tmp_path / "talos"
    assert (
        main(
            ["robots", "import", "example-robot-data:talos", "--out", str(out), "--lock", "torso_2_joint=0.1"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "decided:" in text and "please check:" in text and "torso_2_joint" in text
    assert json.loads((out / "import.json").read_text())["locks"]["torso_2_joint"] == pytest.approx(0.1)
    assert main(["robots", "show", str(out / "robot.yaml")]) == 0
    # An arm joint cannot be locked; a hand that does not exist is named.
    assert (
        main(
            [
                "robots",
                "import",
                "example-robot-data:talos",
                "--out",
                str(tmp_path / "b"),
                "--lock",
                "arm_left_4_joint=0",
            ]
        )
        == 2
    )
    assert "arm_left_4_joint" in capsys.readouterr().err
    assert (
        main(
            [
                "robots",
                "import",
                "example-robot-data:talos",
                "--out",
                str(tmp_path / "c"),
                "--hand",
                "left=no_such_link",
            ]
        )
        == 2
    )
    assert "no_such_link" in capsys.readouterr().err
    # Romeo has four eye cameras: the importer asks instead of guessing.
    assert main(["robots", "import", "example-robot-data:romeo", "--out", str(tmp_path / "d")]) == 2
    assert "--camera" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["g1", "baxter"])
def test_meshes_render(imported, name):
    """The renderer draws the imported meshes (G1: STL as shipped, Baxter: converted from Collada)."""
    from dirigent.robots.render import RobotRenderer

    robot = load_robot(imported[name].spec_path)
    renderer = RobotRenderer(robot, 96, ghost=False)
    assert renderer.model.nmesh > 10
    q = robot.mid_configuration().reshape(-1).numpy()
    a = renderer.render(q).astype(int)
    for i in range(renderer.model.nmocap):  # the same room with the robot moved out of it
        renderer.data.mocap_pos[i] = (0.0, 0.0, -50.0)
    import mujoco

    mujoco.mj_kinematics(renderer.model, renderer.data)
    renderer.renderer.update_scene(renderer.data, camera="front")
    empty = renderer.renderer.render().astype(int)
    assert (np.abs(a - empty).max(axis=2) > 40).mean() > 0.05  # the robot covers part of the picture
    moved = q.copy()
    moved[robot.arm_joint_indices("left")[0]] += 0.8
    assert np.abs(renderer.render(moved).astype(int) - a).mean() > 0.3  # and its arm moves in it
    renderer.close()


@pytest.mark.parametrize("name", ROBOTS)
def test_self_collision_properties(imported, name):
    """The fitted capsules, with NICOL's property tests: home free, hands together collide, and no command
    `SafeCommand` emits towards random (often colliding) targets collides."""
    from dirigent.inference.collision import SelfCollision
    from dirigent.inference.safety import SafeCommand

    robot = load_robot(imported[name].spec_path)
    checker = SelfCollision(robot)
    assert checker.free(checker.home) and len(checker.pair_names) > 100
    q = robot.sample(4000, torch.Generator().manual_seed(0))
    ee = robot.forward_kinematics(q).position
    k = int((ee[:, 0] - ee[:, 1]).norm(dim=-1).argmin())
    rep = checker.check(q.numpy())
    assert not rep.free[k] and 0.05 < rep.free.mean() < 0.95
    rng = np.random.default_rng(0)
    low, high = (t.numpy() for t in robot.limits)
    safe = SafeCommand.for_robot(robot, max_velocity=3.0, dt=1 / 15, collision=checker)
    emitted, target = [], rng.uniform(low, high)
    for i in range(120):
        if i % 10 == 0:
            target = rng.uniform(low, high)
        emitted.append(safe(target + rng.normal(0, 0.05, target.shape)))
    emitted = np.stack(emitted)
    assert checker.check(emitted).free.all() and safe.collisions > 0
    assert (emitted >= low).all() and (emitted <= high).all()


def _person_seen(robot, people, stance: float, seconds: float = 3.0, size: int = 64) -> list[str]:
    """What of each person, standing `stance` m out as built (then placed by the robot's spec), leaves the
    eye camera's frame in a short recording: upper-body keypoints (face, shoulders, elbows, wrists, hips) in
    any frame, or person pixels on the frame's top, left or right edge in six rendered frames."""
    import dataclasses

    from dirigent.sim.demonstration import make_plan, solve_demonstrations
    from dirigent.sim.recording import StageTimer, StreamConfig, robot_reference, simulate
    from dirigent.sim.scene import SceneRenderer

    demo = solve_demonstrations(robot, [make_plan(robot, 11, None, seconds)])[0]
    cam = robot.camera_pose().double().numpy()
    ref = robot_reference(robot)
    out = []
    for person in people:
        person = dataclasses.replace(person, stance={**person.stance, "distance": stance})
        rec, renderer = simulate(robot, person, demo, "p", 5, StreamConfig(), ref, cam, size, StageTimer())
        renderer.close()
        upper = rec.keypoints[:, :13, 2] > 0
        if not upper.all():
            out.append(f"{person.name}: keypoints out of view in {int((~upper).any(1).sum())} frames")
        clean = SceneRenderer(rec.person, dataclasses.replace(rec.style, sensor_noise=0.0), cam, size)
        for k in np.linspace(0, len(rec.frame_times) - 1, 6).round().astype(int):
            pose = rec.imitation.pose(k)
            mask = np.abs(clean.render(pose).astype(int) - clean.render(pose, False).astype(int)).sum(2) > 30
            if mask[0].any() or mask[:, 0].any() or mask[:, -1].any():
                out.append(f"{person.name}: frame {k} touches the edge")
        clean.close()
    return out


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_the_person_stands_where_the_eye_camera_sees_them(imported, name):
    """The importer puts the person where every participant's upper body is in the robot's eye camera: the
    tallest and the shortest, at their nearest, render inside the frame; 0.7 m nearer they leave it."""
    from dirigent.robots.ik import robot_setup
    from dirigent.sim.participants import STANCE_DISTANCE, load_participants

    robot = load_robot(imported[name].spec_path)
    near, far = robot_setup(robot).person_distance
    assert far - near == pytest.approx(0.3) and 1.0 < near < 3.0
    assert any(d.startswith("sim person distance") for d in imported[name].decisions)
    people = load_participants(None)
    heights = [p.height for p in people]
    pair = [people[int(np.argmax(heights))], people[int(np.argmin(heights))]]
    assert _person_seen(robot, pair, STANCE_DISTANCE[0]) == []
    assert _person_seen(robot, pair[:1], STANCE_DISTANCE[0] - 0.7) != []  # the check can fail


def test_empty_rooms_are_seen_from_the_robots_eye(imported):
    """The hold's empty rooms for an imported robot: its eye camera, its room (the wall behind where its
    people stand); NICOL's are as before."""
    from dirigent.robots.ik import robot_setup
    from dirigent.sim.empty_rooms import empty_rooms
    from dirigent.sim.participants import load_participants, place
    from dirigent.sim.scene import SceneRenderer, scene_style

    talos = load_robot(imported["talos"].spec_path)
    ours, nicol = empty_rooms(2, 48, robot=talos), empty_rooms(2, 48)
    assert all(not np.array_equal(a, b) for a, b in zip(ours, nicol, strict=True))
    assert all(
        np.array_equal(a, b)
        for a, b in zip(nicol, empty_rooms(2, 48, robot=load_robot("nicol")), strict=True)
    )
    person = place(load_participants(None, 1)[0], robot_setup(talos).person_distance)
    style = scene_style("random", np.random.default_rng(100))
    renderer = SceneRenderer(person, style, talos.camera_pose().double().numpy(), 48)
    assert np.array_equal(
        renderer.render({"l": np.zeros(6), "r": np.zeros(6)}, person_visible=False), ours[0]
    )
    renderer.close()


@pytest.mark.parametrize("name", ROBOTS)
def test_sim_boxes_are_deep_enough_to_read_depth(imported, name):
    """Every box is BOX_MIN_DEPTH deep or more; G1's NICOL-scaled box is deepened towards the body."""
    from dirigent.robots.ik import robot_setup
    from dirigent.robots.workspace import BOX_MIN_DEPTH, DEPTH_SLACK

    boxes = robot_setup(load_robot(imported[name].spec_path)).boxes
    for lo, hi in boxes.values():
        assert hi[0] - lo[0] >= BOX_MIN_DEPTH - DEPTH_SLACK
    deepened = any("deepened towards the body" in d for d in imported[name].decisions)
    assert deepened == (name == "g1")  # G1's arm is 0.42 m long: its scaled box is 12 cm deep


def test_shallow_boxes_stay_when_deepening_would_hit_the_body(monkeypatch):
    import dirigent.robots.workspace as ws

    boxes = {"right": [[0.2, -0.4, 1.0], [0.3, -0.2, 1.1]], "left": [[0.2, 0.2, 1.0], [0.3, 0.4, 1.1]]}
    monkeypatch.setattr(ws, "_reach_error", lambda robot, arm, goals: np.zeros(len(goals)))
    monkeypatch.setattr(ws, "_demo_free", lambda robot, b, collision: 0.9)
    kept, free, notes = ws._deepen(None, boxes, 1.0, {}, 0.2)
    assert kept is boxes and free == 1.0 and "90% of poses are clear" in notes[0]
    monkeypatch.setattr(ws, "_demo_free", lambda robot, b, collision: 0.97)
    deep, free, notes = ws._deepen(None, boxes, 1.0, {}, 0.2)
    assert deep["right"][0][0] == pytest.approx(0.1) and free == 0.97 and "deepened" in notes[0]
