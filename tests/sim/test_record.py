import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from dirigent.cli import main
from dirigent.data.keypoints import COCO17
from dirigent.models.conditions import DEPTH_FAR_M, DEPTH_NEAR_M
from dirigent.sim.demonstration import joint_values
from dirigent.sim.recorder import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY, RecordSettings, record
from dirigent.sim.recording import person_demonstrations, simulate_recording


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".writer.lock"
    }


def test_tiny_dataset_layout(tiny_dataset):
    root, summary = tiny_dataset
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "nicol" and info["total_episodes"] == 2
    assert info["features"]["observation.images.left_eye"]["shape"] == [64, 64, 3]
    assert info["total_frames"] == summary["frames"] > 60
    table = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
    kp = np.array(table.column(KEYPOINTS_KEY).to_pylist()).reshape(table.num_rows, 17, 3)
    assert ((kp[:, :, 2] == 0) | (kp[:, :, 2] == 2)).all()
    assert (kp[:, 5:11, 2] == 2).all()  # shoulders, elbows and wrists in view
    assert set(summary["stages"]) == {"ik", "imitation", "render", "encode/write"}
    ts = np.array(table.column("timestamp").to_pylist())
    assert 0.05 < np.median(np.diff(ts)) < 0.08  # ~15 Hz camera


def test_keypoint_depth_is_stored_and_plausible(tiny_dataset):
    root, _ = tiny_dataset
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"][KEYPOINTS_DEPTH_KEY]["shape"] == [17]
    for f in sorted((root / "data").rglob("*.parquet")):
        table = pq.read_table(f)
        depth = np.array(table.column(KEYPOINTS_DEPTH_KEY).to_pylist())
        assert depth.shape == (table.num_rows, 17) and np.isfinite(depth).all()
        # Inside the range pose3d colours (and the people stand well in front of the robot's eye camera).
        assert depth.min() > DEPTH_NEAR_M and depth.max() < DEPTH_FAR_M, (f, depth.min(), depth.max())
        i = COCO17.index
        for a, b in (
            ("left_shoulder", "right_shoulder"),
            ("left_hip", "right_hip"),
            ("left_eye", "right_eye"),
        ):
            assert np.abs(depth[:, i(a)] - depth[:, i(b)]).max() < 0.2, (a, b)
        # Upright people seen by a camera above them: the head is nearer than the hips.
        assert (depth[:, i("nose")] < depth[:, i("left_hip")]).all()
        assert depth.std(axis=0)[[i("left_wrist"), i("right_wrist")]].max() > 0.005  # the arms move


def test_synchronisation_error_is_bounded(tiny_dataset, tiny, robot, people):
    root, _ = tiny_dataset
    settings = RecordSettings(**tiny)
    demo = person_demonstrations(robot, settings, 0)[0]
    rec, renderer = simulate_recording(robot, people[0], demo, settings, 0, 0)
    renderer.close()
    table = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
    stored = np.array(table.column("action").to_pylist())
    assert len(stored) == len(rec.frame_times)
    truth = joint_values(robot, demo, rec.frame_true_times)
    q = joint_values(robot, demo, np.arange(0, demo.duration, 0.002))
    speed = np.abs(np.diff(q, axis=0)).max(axis=0) / 0.002
    bound = speed * (abs(rec.clock_offset) + 0.003) + 1e-4
    err = np.abs(stored - truth)
    assert (err <= bound).all(), f"worst sync error {err.max():.4f} rad"
    assert abs(rec.clock_offset) <= settings.streams.clock_offset


def test_same_seed_gives_identical_files(tiny_dataset, tiny, tmp_path, robot):
    root, _ = tiny_dataset
    again = tmp_path / "again"
    record(again, RecordSettings(**tiny), robot=robot, progress_bar=False)
    assert digest(again) == digest(root)
    other = tmp_path / "other"
    record(other, RecordSettings(**dict(tiny, seed=4, participants=1)), robot=robot, progress_bar=False)
    a = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet").column("action").to_pylist()
    b = pq.read_table(other / "data" / "chunk-000" / "file-000.parquet").column("action").to_pylist()
    assert a[0] != b[0]


def test_resume_after_interruption(tiny_dataset, tiny, tmp_path, robot):
    root, summary = tiny_dataset
    first = summary["recordings"][0]["frames"]
    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        record(out, RecordSettings(**tiny), robot=robot, progress_bar=False, stop_after_frames=first + 10)
    again = record(out, RecordSettings(**tiny), robot=robot, progress_bar=False)
    assert again["recordings_skipped"] == 1 and again["recordings_written"] == 1
    assert digest(out) == digest(root)
    done = record(out, RecordSettings(**tiny), robot=robot, progress_bar=False)
    assert done["recordings_written"] == 0 and done["total_episodes"] == 2


def test_cli_record_and_preview(tmp_path, capsys):
    out = tmp_path / "cli"
    assert (
        main(
            [
                "sim",
                "record",
                "--out",
                str(out),
                "--participants",
                "1",
                "--recordings",
                "1",
                "--targets",
                "5",
                "--resolution",
                "32",
            ]
        )
        == 0
    )
    assert "wrote 1 recordings" in capsys.readouterr().out
    assert json.loads((out / "meta" / "info.json").read_text())["total_episodes"] == 1
    sheet = tmp_path / "sheet.png"
    assert main(["sim", "preview", "--data", str(out), "--out", str(sheet), "--frames", "2"]) == 0
    assert sheet.stat().st_size > 10_000
    sheet2 = tmp_path / "sheet2.png"
    assert (
        main(
            [
                "sim",
                "preview",
                "--participants",
                "1",
                "--seconds",
                "3",
                "--frames",
                "2",
                "--resolution",
                "48",
                "--out",
                str(sheet2),
            ]
        )
        == 0
    )
    assert sheet2.exists()
    assert main(["sim", "record", "--out", str(out), "--seconds", "2", "--targets", "5"]) == 2


def test_resume_refuses_other_settings(tiny_dataset, tiny, tmp_path, robot):
    out = tmp_path / "guard"
    record(out, RecordSettings(**dict(tiny, participants=1)), robot=robot, progress_bar=False)
    with pytest.raises(ValueError, match="seed=3"):
        record(out, RecordSettings(**dict(tiny, participants=1, seed=5)), robot=robot, progress_bar=False)
    # More participants extend the dataset.
    more = record(out, RecordSettings(**tiny), robot=robot, progress_bar=False)
    assert more["recordings_written"] == 1 and more["total_episodes"] == 2


def test_resume_refuses_a_dataset_of_another_simulator_version(tiny_dataset, tiny, tmp_path, robot):
    import shutil

    from dirigent.sim.recorder import SETTINGS_FILE

    src, _ = tiny_dataset
    out = tmp_path / "old"
    shutil.copytree(src, out)
    settings = json.loads((out / SETTINGS_FILE).read_text())
    del settings["simulator"]  # as simulator v1 wrote it
    (out / SETTINGS_FILE).write_text(json.dumps(settings))
    with pytest.raises(ValueError, match="simulator v1"):
        record(out, RecordSettings(**tiny), robot=robot, progress_bar=False)


def test_cli_records_in_the_lab_scene(tmp_path, capsys):
    out = tmp_path / "lab"
    argv = ["sim", "record", "--out", str(out), "--participants", "1", "--recordings", "1"]
    assert main([*argv, "--seconds", "2", "--resolution", "32", "--scene", "lab"]) == 0
    assert json.loads((out / "meta" / "sim_record.json").read_text())["scene"] == "lab"
    assert main(["data", "check", str(out)]) == 0
