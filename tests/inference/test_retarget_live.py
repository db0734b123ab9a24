"""`dirigent imitate --method retarget`: BlazePose landmarks -> arm-length calibration -> IK, frame by frame.

A fake detector plays a person whose arms are exactly the mirror of NICOL's, at another size: after the
calibration the retargeted hands must land where the robot's were."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from dirigent.cli import main
from dirigent.inference.retarget import ROBOT_ARM_FROM, LiveRetargeter, OneEuro, arm_lengths

POSE_ENV = Path(os.environ.get("DIRIGENT_POSE_ENV", ".venv-pose"))
PERSON_ARM = 0.55  # m, shoulder-elbow + elbow-wrist of the fake person
ELBOW = {5: 7, 6: 8}


def person_from_robot(robot, q: np.ndarray) -> np.ndarray:
    """World landmarks [17, 3] of a person mirroring the robot at q, arms PERSON_ARM long."""
    probe = LiveRetargeter(robot, detector=None, fps=15.0)
    with torch.no_grad():
        ee = robot.forward_kinematics(torch.as_tensor(q, dtype=torch.float32)[None]).position[0].numpy()
    world = np.zeros((17, 3), np.float32)
    world[5], world[6] = [0.18, -0.4, 0.0], [-0.18, -0.4, 0.0]
    for i, arm in enumerate(probe.arms):
        s, w = ROBOT_ARM_FROM[arm]
        v = (ee[i] - probe.shoulder[arm]) * PERSON_ARM / probe.robot_length[arm]  # robot axes, person size
        d = np.array([-v[1], -v[2], -v[0]])  # robot (forward, left, up) -> BlazePose (right, down, away)
        world[w] = world[s] + d
        chord = np.linalg.norm(d)
        side = np.cross(d, [0.0, 0.0, 1.0])
        side = side / max(np.linalg.norm(side), 1e-9)
        h = np.sqrt(max((PERSON_ARM / 2) ** 2 - (chord / 2) ** 2, 0.0))
        world[ELBOW[s]] = world[s] + d / 2 + h * side
    return world


class FakeDetector:
    """Frames carry their pose in pixel (0, 0): 0 = nobody, k = poses[k - 1]."""

    def __init__(self, poses: list[np.ndarray]):
        self.poses, self.closed = poses, False

    def __call__(self, rgb: np.ndarray):
        k = int(rgb[0, 0, 0])
        kp = np.zeros((17, 3), np.float32)
        if k == 0:
            return kp, np.zeros((17, 3), np.float32)
        kp[:, 2] = 0.9
        return kp, self.poses[k - 1]

    def close(self):
        self.closed = True


def frame(k: int) -> np.ndarray:
    f = np.full((32, 32, 3), 40, np.uint8)
    f[0, 0, 0] = k
    return f


def _poses(robot) -> list[np.ndarray]:
    from dirigent.robots.ik import arm_ik

    rng = np.random.default_rng(0)
    low, high = (x.numpy() for x in robot.limits)
    out = []
    for _ in range(2):
        q = np.zeros(robot.n_actions)
        for arm in robot.arms:
            ik = arm_ik(robot, arm)
            rest = ik.rest.numpy()
            q[ik.idx] = np.clip(rest + rng.uniform(-0.25, 0.25, ik.dof), low[ik.idx], high[ik.idx])
        out.append(q)
    return out


def test_arm_lengths_do_not_depend_on_the_pose(nicol):
    a, b = (person_from_robot(nicol, q) for q in _poses(nicol))
    la, lb = arm_lengths(np.stack([a, b]))["right"]
    assert la == pytest.approx(PERSON_ARM, abs=1e-4) and lb == pytest.approx(PERSON_ARM, abs=1e-4)


def test_live_retargeting_reaches_the_mirrored_hand_positions(nicol):
    qs = _poses(nicol)
    det = FakeDetector([person_from_robot(nicol, q) for q in qs])
    rt = LiveRetargeter(nicol, det, fps=15.0, calibration_frames=5, calibration="arm_length")
    low, high = (x.numpy() for x in nicol.limits)
    assert np.array_equal(rt(frame(0)), rt.rest_q.astype(np.float32))  # nobody yet: rest posture
    for _ in range(4):
        assert np.array_equal(rt(frame(1)), rt.rest_q.astype(np.float32))  # calibrating
    assert not rt.calibrated
    for k in (1, 2):
        for _ in range(25):  # a held pose: the One-Euro filter converges
            q = rt(frame(k))
        assert rt.calibrated and rt.scale["right"] == pytest.approx(
            rt.robot_length["right"] / PERSON_ARM, 1e-3
        )
        assert (q >= low - 1e-6).all() and (q <= high + 1e-6).all()
        with torch.no_grad():
            got = nicol.forward_kinematics(torch.from_numpy(q)[None]).position[0].numpy()
            want = nicol.forward_kinematics(torch.from_numpy(qs[k - 1]).float()[None]).position[0].numpy()
        assert np.linalg.norm(got - want, axis=1).max() < 0.02  # both hands within 2 cm
    assert np.array_equal(rt(frame(0)), q)  # the person is lost: keep the last pose
    rt.reset()
    assert not rt.calibrated and np.array_equal(rt(frame(1)), rt.rest_q.astype(np.float32))


def test_workspace_calibration_maps_the_neutral_pose_to_the_work_box_centre(nicol):
    from dirigent.robots.ik import robot_setup

    qs = _poses(nicol)
    rt = LiveRetargeter(
        nicol, FakeDetector([person_from_robot(nicol, q) for q in qs]), fps=15.0, calibration_frames=3
    )
    for _ in range(20):  # calibrated on pose 1, then held there
        q = rt(frame(1))
    with torch.no_grad():
        got = nicol.forward_kinematics(torch.from_numpy(q)[None]).position[0].numpy()
    for i, arm in enumerate(rt.arms):
        lo, hi = (np.array(b) for b in robot_setup(nicol).boxes[arm])
        assert np.linalg.norm(got[i] - (lo + hi) / 2) < 0.03
    with pytest.raises(ValueError, match="calibration must be one of"):
        LiveRetargeter(nicol, None, fps=15.0, calibration="tpose")


def test_one_armed_nico_and_a_person_without_world_landmarks():
    from dirigent.robots import load_robot

    nico = load_robot("nico")
    qs = _poses(nico)
    det = FakeDetector([person_from_robot(nico, q) for q in qs] + [np.zeros((17, 3), np.float32)])
    rt = LiveRetargeter(nico, det, fps=15.0, calibration_frames=2, calibration="arm_length")
    for _ in range(10):
        q = rt(frame(1))
    assert rt.calibrated and set(rt.scale) == {"right"}
    low, high = (x.numpy() for x in nico.limits)
    assert (q >= low - 1e-6).all() and (q <= high + 1e-6).all()
    assert np.array_equal(rt(frame(3)), q) and not rt.last_found  # a score but no world landmarks: nobody


def test_one_euro_step_equals_the_sequence_filter():
    xs = np.cumsum(np.random.default_rng(1).normal(size=(40, 3)), axis=0)
    f = OneEuro(1 / 15, min_cutoff=1.0, beta=0.5)
    seq = f.filter(xs)
    g = OneEuro(1 / 15, min_cutoff=1.0, beta=0.5)
    assert np.allclose(np.stack([g.step(x) for x in xs]), seq)
    assert (
        np.array_equal(seq[0], xs[0])
        and np.abs(np.diff(seq, axis=0)).sum() < np.abs(np.diff(xs, axis=0)).sum()
    )


def test_imitate_method_retarget_cli(nicol, tmp_path, monkeypatch, capsys):
    import dirigent.data.detect_poses as dp

    poses = [person_from_robot(nicol, q) for q in _poses(nicol)]
    monkeypatch.setattr(dp, "StreamDetector", lambda env: FakeDetector(poses))
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(30):
        Image.fromarray(frame(0 if i < 2 else 1 + (i >= 18))).save(folder / f"{i:03d}.png")
    out = tmp_path / "out"
    args = ["imitate", "--method", "retarget", "--frames", str(folder), "--out", str(out), "--no-video"]
    assert main([*args, "--calibration-frames", "4"]) == 0
    lines = [json.loads(x) for x in (out / "commands.jsonl").read_text().splitlines()]
    assert len(lines) == 30
    low, high = (x.numpy() for x in nicol.limits)
    names = list(nicol.action_names)
    for r in lines:
        c = np.array([r["command"][n] for n in names])
        assert (c >= low - 1e-6).all() and (c <= high + 1e-6).all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "retarget" and summary["run"] is None and summary["frames"] == 30
    raw_first, raw_last = (np.array([lines[i]["raw"][n] for n in names]) for i in (0, -1))
    assert not np.allclose(raw_first, raw_last)  # it followed the person

    assert main([*args, "--run", str(tmp_path)]) == 2
    assert "uses no model" in capsys.readouterr().err
    assert main(["imitate", "--frames", str(folder)]) == 2
    assert "--run RUN is required" in capsys.readouterr().err


@pytest.mark.skipif(not (POSE_ENV / "bin" / "python").exists(), reason="no BlazePose environment (--setup)")
def test_stream_detector_finds_a_simulated_person(tmp_path):
    from dirigent.data import load_meta
    from dirigent.data.detect_poses import StreamDetector
    from dirigent.robots import load_robot
    from dirigent.sim.empty_rooms import empty_rooms
    from dirigent.sim.recorder import RecordSettings, record

    record(
        tmp_path / "sim",
        RecordSettings(participants=1, recordings=1, seconds=1.0, seed=2, resolution=128),
        robot=load_robot("nicol"),
        progress_bar=False,
    )
    meta = load_meta(tmp_path / "sim")
    with StreamDetector(POSE_ENV) as det:
        kp, world = det(meta.image(0))
        assert kp.shape == (17, 3) and world.shape == (17, 3) and kp[:, 2].max() > 0.5
        assert 0.3 < arm_lengths(world[None])["right"][0] < 1.0  # metres, a person's arm
        kp, world = det(empty_rooms(1, 128)[0])
        assert (kp == 0).all()
        with pytest.raises(ValueError, match="H x W x 3"):
            det(np.zeros((4, 4), np.uint8))


def test_imitate_method_retarget_with_a_fitted_json(nicol, tmp_path, monkeypatch, capsys):
    import dirigent.data.detect_poses as dp
    from dirigent.inference.retarget_fit import RetargetFit

    poses = [person_from_robot(nicol, q) for q in _poses(nicol)]
    monkeypatch.setattr(dp, "StreamDetector", lambda env: FakeDetector(poses))
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(12):
        Image.fromarray(frame(1 + (i >= 6))).save(folder / f"{i:03d}.png")
    ones = {"right": [1.0, 1.0, 1.0], "left": [1.0, 1.0, 1.0]}
    offset = {"right": [0.45, -0.45, 1.12], "left": [0.45, 0.45, 1.12]}
    fit = RetargetFit(robot="nicol", gain=ones, offset=offset, raw_gain=ones, shrink=[1.0, 1.0, 1.0])
    out = tmp_path / "out"
    args = ["imitate", "--method", "retarget", "--frames", str(folder), "--out", str(out), "--no-video",
            "--calibration-frames", "3"]  # fmt: skip
    assert main([*args, "--retarget-fit", str(fit.save(tmp_path / "fit.json"))]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["calibration"] == "fit" and summary["retarget_fit"] == str(tmp_path / "fit.json")
    assert summary["calibrated"] and summary["scale"]["right"] == [1.0, 1.0, 1.0]
    lines = [json.loads(x) for x in (out / "commands.jsonl").read_text().splitlines()]
    names = list(nicol.action_names)
    assert not np.allclose(*(np.array([lines[i]["raw"][n] for n in names]) for i in (3, -1)))  # it followed
    nico_fit = RetargetFit(**{**fit.to_dict(), "robot": "nico"}).save(tmp_path / "nico.json")
    assert main([*args, "--retarget-fit", str(nico_fit)]) == 2
    assert "a fit for robot 'nico'" in capsys.readouterr().err
    (tmp_path / "broken.json").write_text("{")
    assert main([*args, "--retarget-fit", str(tmp_path / "broken.json")]) == 2
