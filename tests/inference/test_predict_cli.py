"""`dirigent predict` end to end on a tiny saved checkpoint, including the bad-input errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from dirigent.cli import main
from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot


@pytest.fixture()
def images(tmp_path):
    rng = np.random.default_rng(0)
    paths = []
    for i, shape in enumerate([(64, 64, 3), (100, 37, 3)]):
        p = tmp_path / f"frame{i}.png"
        Image.fromarray(rng.integers(0, 256, shape, dtype=np.uint8)).save(p)
        paths.append(p)
    return paths


def test_predict_prints_named_actions(run_dir, images, nicol, capsys):
    assert main(["predict", "--run", str(run_dir), *map(str, images)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["image"] for r in out] == [str(p) for p in images]
    low, high = nicol.limits
    for r in out:
        assert list(r["actions"]) == nicol.action_names
        vals = np.array(list(r["actions"].values()))
        assert (vals >= low.numpy()).all() and (vals <= high.numpy()).all()


def test_predict_json_and_steps(run_dir, images, tmp_path, capsys):
    out_path = tmp_path / "pred.json"
    assert (
        main(["predict", "--run", str(run_dir), str(images[1]), "--steps", "50", "--json", str(out_path)])
        == 0
    )
    data = json.loads(out_path.read_text())
    assert len(data) == 1 and len(data[0]["actions"]) == 26
    assert capsys.readouterr().out == ""


def test_predict_bad_inputs(run_dir, images, tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello")
    assert main(["predict", "--run", str(run_dir), str(images[0]), str(bad)]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert main(["predict", "--run", str(tmp_path / "nope"), str(images[0])]) == 2
    assert "nope" in capsys.readouterr().err


def test_predict_refuses_another_robots_and_truncated_checkpoints(run_dir, tmp_path, images, capsys):
    assert main(["predict", "--run", str(run_dir), "--robot", "nico", str(images[0])]) == 2
    assert "checkpoint is for robot 'nicol'" in capsys.readouterr().err
    # A checkpoint whose action names do not match the built-in robot it names.
    nico = load_robot("nico")
    ckpt = tmp_path / "other" / "pretrained_model"
    DirigentPolicy(DirigentConfig.preset("tiny", image_size=16), nico).save_pretrained(ckpt)
    meta = json.loads((ckpt / "config.json").read_text())
    meta["robot"]["name"] = "nicol"
    (ckpt / "config.json").write_text(json.dumps(meta))
    assert main(["predict", "--run", str(ckpt), str(images[0])]) == 2  # its copy of the robot is nico
    assert "records robot 'nicol', but its copy" in capsys.readouterr().err
    for key in ("bundle", "sha256", "files"):  # as checkpoints before robots travelled: only the name
        meta["robot"].pop(key)
    (ckpt / "config.json").write_text(json.dumps(meta))
    assert main(["predict", "--run", str(ckpt), str(images[0])]) == 2
    assert "checkpoint is for robot 'nicol'" in capsys.readouterr().err
    # A truncated weights file.
    meta["robot"]["name"] = "nico"
    (ckpt / "config.json").write_text(json.dumps(meta))
    weights = ckpt / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    assert main(["predict", "--run", str(ckpt), str(images[0])]) == 2
    err = capsys.readouterr().err
    assert "model.safetensors" in err and "truncated" in err
