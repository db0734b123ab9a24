"""A robot of example-robot-data that nobody wrote a spec for (TALOS) goes through the whole pipeline with
only the importer's own choices: `robots import`, `sim record`, `train`, `imitate --video` with the
side-by-side video and the self-collision check; a robot without a collision model is refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from tinyrun import TINY

from dirigent.cli import main
from dirigent.data import load_meta


@pytest.fixture(scope="module")
def talos(tmp_path_factory) -> Path:
    """TALOS imported with the importer's own choices, once (tests that change it copy it)."""
    robot = tmp_path_factory.mktemp("robots") / "talos"
    assert main(["robots", "import", "example-robot-data:talos", "--out", str(robot)]) == 0
    return robot


def test_talos_end_to_end(talos: Path, tmp_path: Path, capsys):
    spec = talos / "robot.yaml"
    data = tmp_path / "data"
    record = ["sim", "record", "--robot", str(spec), "--out", str(data), "--participants", "2"]
    assert main([*record, "--recordings", "1", "--seconds", "3", "--resolution", "64"]) == 0
    meta = load_meta(data)
    assert meta.n_actions == 16 and meta.n_frames > 50
    # The robot's simulated demonstrations keep clear of its body (the importer placed the boxes so).
    from dirigent.data.meta import dataset_robot
    from dirigent.inference.collision import SelfCollision

    assert SelfCollision(dataset_robot(meta)).check(meta.read_column("action")).free.all()
    run = tmp_path / "run"
    train = ["train", "--data", str(data), "--out", str(run), "--split", "random", "--epochs", "1"]
    assert main([*train, "--batch-size", "8", "--max-steps", "3", *TINY]) == 0
    # A video of the recorded person, imitated with the side-by-side video and the collision check.
    video = tmp_path / "person.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 64))
    for i in range(8):
        writer.write(meta.image(i)[:, :, ::-1].copy())
    writer.release()
    out = tmp_path / "imitation"
    capsys.readouterr()
    assert main(["imitate", "--run", str(run), "--video", str(video), "--out", str(out), "--no-hold"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 8 and summary["collision_check"] is True
    side = cv2.VideoCapture(str(out / "side_by_side.mp4"))
    ok, frame = side.read()
    assert ok and frame.shape[1] > frame.shape[0]  # the frame beside the robot
    assert np.asarray(frame).std() > 10


def test_imitate_refuses_a_robot_without_collision_model(talos: Path, tmp_path: Path, capsys):
    """A spec without `collision:`: imitate names the missing model and the flag."""
    from dirigent.inference.collision import collision_model
    from dirigent.robots import load_robot

    robot = tmp_path / "talos"
    shutil.copytree(talos, robot)
    text = (robot / "robot.yaml").read_text().replace("collision: collision.json\n", "")
    (robot / "bare.yaml").write_text(text)
    assert collision_model(load_robot(robot / "bare.yaml")) is None
    out = tmp_path / "o"
    args = ["imitate", "--method", "retarget", "--robot", str(robot / "bare.yaml"), "--frames", str(tmp_path)]
    code = main([*args, "--out", str(out), "--no-hold"])
    assert code == 2 and "--no-collision-check" in capsys.readouterr().err


def test_demo_on_an_imported_robot(talos: Path, tmp_path: Path, monkeypatch):
    """`dirigent demo --robot FOLDER` at a tiny budget: the robot's own data, the reference rows (mean pose,
    oracle floors) and no paper rows (the paper's numbers are NICOL's); nicol-sim is not used for it."""
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    robot = talos
    out = tmp_path / "demo"
    argv = ["demo", "--robot", str(robot), "--out", str(out), "--participants", "2", "--recordings", "1",
            "--seconds", "4", "--camera-fps", "10", "--resolution", "64", "--preset", "tiny", "--epochs", "1",
            "--report-frames", "2", "--steps", "6"]  # fmt: skip
    assert main(argv) == 0
    groups = json.loads((out / "report" / "metrics.json").read_text())["groups"]
    assert any(k.startswith("reference, mean pose") for k in groups), list(groups)
    assert any(k.startswith("reference, pose-oracle floor") for k in groups), list(groups)
    page = (out / "report" / "index.html").read_text()
    assert "paper: DIRI" not in page and "talos" in page
    assert load_meta(out / "data").n_actions == 16
    assert not (out / "zero_shot.json").exists()  # trained from scratch, not from nicol-sim


def test_pretrain_takes_an_imported_robot(talos: Path):
    """`dirigent pretrain --robot FOLDER` passes its checks with its own name, not nicol-sim's."""
    import dirigent.pretrain as pt

    pt.check(pt.PretrainConfig(robot=str(talos), name="talos-sim"))
    with pytest.raises(ValueError, match="--name"):
        pt.check(pt.PretrainConfig(robot=str(talos)))
    argv = pt.record_argv(Path("D"), 2, 1, 20.0, 128, 5, robot=str(talos))
    assert argv[argv.index("--robot") + 1] == str(talos)
