"""A robot travels with its data: a robot made from a spec file (no built-in) records a dataset, trains a tiny
run, is evaluated, imitates, exports and is checked from the folders alone, once the spec file is gone and
the folders have moved to "another machine"."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from tinyrun import TINY

from dirigent.cli import main
from dirigent.data import DatasetWriter, dataset_robot, load_meta
from dirigent.inference import Imitator
from dirigent.models.checkpoint import ROBOT_DIR, checkpoint_robot
from dirigent.robots import load_robot

EPISODES = [("p1", "diri"), ("p1", "wave"), ("p2", "diri")]
LENGTH = 8


@pytest.fixture(scope="module")
def moved(tmp_path_factory: pytest.TempPathFactory, spec_robot_writer) -> dict[str, Path]:
    """A mini_nico dataset and a 1-epoch tiny run on it, copied elsewhere after the spec was deleted."""
    here = tmp_path_factory.mktemp("here")
    spec = spec_robot_writer(here / "robot", mesh=True)
    robot = load_robot(spec)
    low, high = (t.numpy() for t in robot.limits)
    rng = np.random.default_rng(0)
    with DatasetWriter(here / "ds", robot, fps=10, image_format="png") as w:
        for e, (person, task) in enumerate(EPISODES):
            frames = [rng.integers(0, 256, (16, 16, 3), dtype=np.uint8) for _ in range(LENGTH)]
            actions = rng.uniform(low, high, (LENGTH, len(low))).astype(np.float32)
            w.add_episode(frames, actions, np.arange(LENGTH) / 10.0, person, f"{person}_{e}", task)
    shutil.rmtree(spec.parent)  # the spec and its URDF: gone before training
    run = here / "run"
    args = ["train", "--data", str(here / "ds"), "--out", str(run), "--split", "person=p2"]
    assert main([*args, "--epochs", "1", "--batch-size", "8", *TINY]) == 0
    there = tmp_path_factory.mktemp("there")  # another machine: other paths, nothing of `here`
    shutil.copytree(here / "ds", there / "ds")
    shutil.copytree(run, there / "run")
    shutil.rmtree(here)
    frames = there / "frames"
    frames.mkdir()
    for i in range(3):
        Image.fromarray(rng.integers(0, 256, (20, 20, 3), dtype=np.uint8)).save(frames / f"{i:03d}.png")
    return {"ds": there / "ds", "run": there / "run", "frames": frames}


def test_run_carries_the_datasets_robot(moved):
    ckpt = moved["run"] / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((ckpt / "config.json").read_text())["robot"]
    dataset = load_meta(moved["ds"]).robot_record
    assert saved["name"] == "mini_nico" and saved["bundle"] == ROBOT_DIR
    assert saved["sha256"] == dataset["sha256"] and saved["files"] == dataset["files"]  # the same bytes
    assert (ckpt / ROBOT_DIR / "meshes" / "torso.stl").is_file()
    imitator = Imitator.from_pretrained(moved["run"], device="cpu")
    robot = imitator.policy.robot
    assert robot.name == "mini_nico" and Path(robot.urdf_path).is_relative_to(ckpt / ROBOT_DIR)
    q = imitator(np.zeros((16, 16, 3), dtype=np.uint8))
    low, high = (t.numpy() for t in robot.limits)
    assert q.shape == (6,) and (q >= low).all() and (q <= high).all()
    assert dataset_robot(moved["ds"]).action_names == robot.action_names


def test_eval_imitate_and_check_from_the_folders(moved, tmp_path):
    assert main(["data", "check", str(moved["ds"])]) == 0
    assert main(["eval", "--run", str(moved["run"]), "--data", str(moved["ds"]), "--figures", "false"]) == 0
    m = json.loads((moved["run"] / "metrics.json").read_text())
    assert m["n_frames"] == LENGTH and set(m["per_arm"]) == {"right"}
    out = tmp_path / "imitation"
    args = ["imitate", "--run", str(moved["run"]), "--frames", str(moved["frames"]), "--out", str(out)]
    assert main([*args, "--no-video", "--device", "cpu"]) == 0
    commands = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    assert len(commands) == 3


@pytest.mark.slow  # the ONNX exporter itself takes ~30 s on a 2-core CPU
def test_export_carries_the_robot(moved, tmp_path):
    out = tmp_path / "onnx"
    assert main(["export", "--run", str(moved["run"]), "--out", str(out)]) == 0
    deploy = json.loads((out / "deploy.json").read_text())
    saved = json.loads((out / "config.json").read_text())["robot"]
    assert deploy["robot"] == "mini_nico" and deploy["robot_bundle"]["sha256"] == saved["sha256"]
    shutil.rmtree(moved["run"] / "checkpoints")  # the export folder alone
    robot = checkpoint_robot(out)
    assert robot.name == "mini_nico" and Path(robot.urdf_path).is_relative_to(out / ROBOT_DIR)
    onnx = Imitator.from_pretrained(out, backend="onnxruntime")
    q = onnx(np.zeros((16, 16, 3), dtype=np.uint8))
    assert q.shape == (6,) and (q >= onnx.limits[0]).all() and (q <= onnx.limits[1]).all()
    log = tmp_path / "onnx_imitation"
    args = ["imitate", "--run", str(out), "--backend", "onnxruntime", "--frames", str(moved["frames"])]
    assert main([*args, "--out", str(log), "--no-video", "--hold", "off"]) == 0
    assert len((log / "commands.jsonl").read_text().splitlines()) == 3
