"""Simulated EMIL: task phases reach the object, datasets check, the train-task split, cross-task study."""

from __future__ import annotations

import importlib.util
import json
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch

from dirigent.cli import main
from dirigent.data import DatasetError, load_meta, make_split
from dirigent.robots import load_robot
from dirigent.sim.emil import TASKS, simulate_emil
from dirigent.sim.recording import StreamConfig

_spec = importlib.util.spec_from_file_location(
    "tinyrun_emil", Path(__file__).parents[1] / "training" / "tinyrun.py"
)
tinyrun = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tinyrun)


# the tiny EMIL dataset: every task, one 4 s recording each, 32 px
RECORD = ["sim", "record", "--robot", "nico", "--task", "all", "--recordings", "1", "--seconds", "4",
          "--resolution", "32"]  # fmt: skip


@pytest.fixture(scope="module")
def nico():
    return load_robot("nico")


@pytest.fixture(scope="module")
def emil_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("emil") / "ds"
    argv = [*RECORD, "--out", str(out)]
    assert main(argv) == 0
    return out


@pytest.mark.parametrize("task", TASKS)
def test_phases_reach_the_object(nico, task):
    rec = simulate_emil(nico, task, seed=11, seconds=8.0, streams=StreamConfig(camera_fps=30.0))
    assert len(rec.executions) >= 1 and rec.ik_error_max < 0.01
    for ex, t_contact in zip(rec.executions, rec.contact_times, strict=True):
        k = int(np.argmin(np.abs(rec.joint_times - t_contact)))
        q = torch.from_numpy(rec.joint_values[k : k + 1].astype(np.float32))
        tcp = nico.forward_kinematics(q).position[0, 0].numpy()
        contact = ex.waypoints[ex.contact]
        assert np.linalg.norm(tcp - contact) < 0.02, (task, tcp, contact)
        # the contact point lies on the object's surface (within the hand's 1 cm standoff)
        centre = ex.object_start + [0, 0, ex.object_size[2] / 2]
        gap = np.abs(contact - centre) - ex.object_size / 2
        assert gap.max() < 0.015 + 0.0045 * (task != "lift"), (task, gap)
        # the object moves with the hand, the way the task says
        k_release = int(np.argmin(np.abs(rec.joint_times - (t_contact + ex.durations[ex.contact]))))
        shift = rec.object_pos[k_release] - rec.object_pos[k]
        axis, sign = {"lift": (2, 1), "push": (0, 1), "pull": (0, -1), "scoot": (1, 1)}[task]
        assert sign * shift[axis] > 0.05, (task, shift)


def test_record_check_and_resume(emil_data, capsys):
    meta = load_meta(emil_data)
    assert meta.robot == "nico" and meta.tasks == list(TASKS) and meta.camera == "external"
    assert meta.participants == ["nico"] and meta.n_episodes == 4
    assert "observation.object_position" in meta.info["features"]
    assert main(["data", "check", str(emil_data)]) == 0
    assert "OK: no problems found" in capsys.readouterr().out
    argv = [*RECORD, "--out", str(emil_data)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "wrote 0 recordings" in out and "skipped 4 already there" in out
    assert main([*argv, "--seed", "5"]) == 2  # other settings would mix recordings: refused
    assert "recorded with other settings" in capsys.readouterr().err


def test_bad_task_named(tmp_path, capsys):
    assert main(["sim", "record", "--robot", "nico", "--task", "juggle", "--out", str(tmp_path / "x")]) == 2
    assert "unknown EMIL task(s) ['juggle']" in capsys.readouterr().err


def test_train_task_split(emil_data):
    meta = load_meta(emil_data)
    train, test = make_split(meta, "train-task=push")
    assert set(meta.frame_task[train]) == {"push"}
    assert set(meta.frame_task[test]) == {"lift", "pull", "scoot"} and len(train) + len(test) == meta.n_frames
    with pytest.raises(DatasetError, match="unknown task"):
        make_split(meta, "train-task=juggle")


def test_cross_task_study_writes_12_evaluations(emil_data, tmp_path):
    out = tmp_path / "study"
    argv = [
        "study",
        "--data",
        str(emil_data),
        "--out",
        str(out),
        "--minutes",
        "0",
        "--max-steps",
        "1",
        "--rows",
        "cross_task",
        "--max-eval-frames",
        "6",
        "--train-args",
        shlex.join(tinyrun.TINY),
    ]
    assert main(argv) == 0
    result = json.loads((out / "study.json").read_text())
    per = result["rows"]["emil_tasks"]["cross_task"]
    assert len(per) == 12 and all(s != t for s, t in (k.split("->") for k in per))
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == [f"emil_tasks-{t}" for t in sorted(TASKS)]
    for t in TASKS:  # each model was trained on its task only
        split = json.loads((out / "runs" / f"emil_tasks-{t}" / "split.json").read_text())
        assert split["spec"] == f"train-task={t}"
    md = (out / "study.md").read_text()
    assert (
        "emil_tasks: cross-task errors" in md and "| trained on" in md and "EMIL Average from all tasks" in md
    )
