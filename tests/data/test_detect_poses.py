"""`dirigent data detect-poses`: detected keypoints written per episode, resumable; the real BlazePose where
its environment exists (`dirigent data detect-poses --setup`, or DIRIGENT_POSE_ENV)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from data_helpers import EPISODES, write_dataset

from dirigent.cli import main
from dirigent.data import DatasetError, check_dataset, load_meta
from dirigent.data.detect_poses import DETECTED_3D_KEY, DETECTED_KEY, blazepose, detect_poses

POSE_ENV = Path(os.environ.get("DIRIGENT_POSE_ENV", ".venv-pose"))


def fake_detector(calls: list[int]):
    """Finds a 'person' in every other frame; nobody in the others (score 0)."""

    def detect(frames: np.ndarray):
        calls.append(len(frames))
        kp = np.zeros((len(frames), 17, 3), np.float32)
        world = np.zeros_like(kp)
        found = np.arange(len(frames)) % 2 == 0
        kp[found] = [0.5, 0.4, 0.9]
        world[found] = [0.1, -0.2, 0.05]
        return kp, world

    return detect


def test_columns_written_and_resumed(tmp_path, robot):
    root = tmp_path / "ds"
    write_dataset(root, robot, episodes=EPISODES[:3])
    calls: list[int] = []
    report = detect_poses(root, fake_detector(calls), size=16, progress_bar=False)
    assert report["episodes_detected"] == 3 and calls == [4, 3, 5]
    meta = load_meta(root)
    kp = meta.read_column(DETECTED_KEY).reshape(-1, 17, 3)
    assert kp.shape == (12, 17, 3) and meta.read_column(DETECTED_3D_KEY).shape == (12, 51)
    scores = kp[:, :, 2].max(1)
    assert np.allclose(scores, [0.9 if i % 2 == 0 else 0.0 for i in meta.frame_index])
    assert (kp[meta.frame_index % 2 == 1] == 0).all()  # nobody found: every value 0, no crash
    assert meta.info["features"][DETECTED_KEY]["shape"] == [51]
    assert check_dataset(root).ok, check_dataset(root).summary()
    assert DETECTED_KEY in (root / "meta/stats.json").read_text()
    # resume: episodes that have the columns are not detected again
    again: list[int] = []
    assert detect_poses(root, fake_detector(again), size=16, progress_bar=False)["episodes_detected"] == 0
    assert again == []


def test_missing_environment_is_named(tmp_path, robot, capsys):
    with pytest.raises(DatasetError, match="detect-poses --setup"):
        blazepose(tmp_path / "no-env")
    write_dataset(tmp_path / "ds", robot, episodes=EPISODES[:1])
    assert main(["data", "detect-poses", str(tmp_path / "ds"), "--env", str(tmp_path / "no-env")]) == 1
    assert "no pose-detector environment" in capsys.readouterr().err


@pytest.mark.skipif(not (POSE_ENV / "bin" / "python").exists(), reason="no BlazePose environment (--setup)")
def test_blazepose_finds_a_simulated_person_and_not_an_empty_room(tmp_path):
    from dirigent.robots import load_robot
    from dirigent.sim.empty_rooms import empty_rooms
    from dirigent.sim.recorder import RecordSettings, record

    record(
        tmp_path / "sim",
        RecordSettings(participants=1, recordings=1, seconds=2.0, seed=2, resolution=128),
        robot=load_robot("nicol"),
        progress_bar=False,
    )
    meta = load_meta(tmp_path / "sim")
    frames = np.stack([meta.image(0), meta.image(10), *empty_rooms(2, 128)])
    kp, world = blazepose(POSE_ENV)(frames)
    assert kp.shape == (4, 17, 3) and world.shape == (4, 17, 3)
    assert (kp[:2, :, 2].max(1) > 0.5).all() and (kp[2:] == 0).all()
    exact = meta.read_column("observation.human_keypoints").reshape(-1, 17, 3)[[0, 10]]
    arms = [5, 6, 7, 8, 9, 10]
    err_px = np.linalg.norm((kp[:2, arms, :2] - exact[:, arms, :2]) * 128, axis=-1)
    assert np.median(err_px) < 6.0, err_px
