"""`dirigent train` end to end on a tiny model: files, falling loss, exact resume, no pickles."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file
from tinyrun import TINY

from dirigent.cli import main
from dirigent.data import load_meta, make_split
from dirigent.models import DirigentPolicy
from dirigent.training.checkpoint import load_training_state

EPOCHS = ["--epochs", "3", "--batch-size", "8", "--lr", "2e-3"]


def _no_pickles(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("training must not pickle")

    for mod, name in ((torch, "save"), (torch, "load"), (pickle, "dump"), (pickle, "dumps")):
        monkeypatch.setattr(mod, name, refuse)


@pytest.fixture(scope="module")
def full_run(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted 3-epoch tiny run through the CLI, with pickling forbidden."""
    run = tmp_path_factory.mktemp("runs") / "full"
    mp = pytest.MonkeyPatch()
    _no_pickles(mp)
    try:
        args = ["train", "--data", str(tiny_data), "--out", str(run), *EPOCHS, *TINY]
        assert main([*args, "--save-every-epoch", "--save-best"]) == 0
    finally:
        mp.undo()
    return run


def test_run_folder_has_the_promised_files(full_run: Path, tiny_data: Path):
    last = full_run / "checkpoints" / "last"
    for rel in (
        "train_config.json",
        "split.json",
        "history.json",
        "checkpoints/last/pretrained_model/model.safetensors",
        "checkpoints/last/pretrained_model/config.json",
        "checkpoints/last/training_state/optimizer_state.safetensors",
        "checkpoints/last/training_state/rng_state.safetensors",
        "checkpoints/last/training_state/training_state.json",
    ):
        assert (full_run / rel).is_file(), rel
    assert list((full_run / "tb").glob("events.out.tfevents.*"))
    names = sorted(p.name for p in (full_run / "checkpoints").iterdir())  # and no temporary folders
    assert names == ["best", "epoch-001", "epoch-002", "epoch-003", "last"]
    cfg = json.loads((full_run / "train_config.json").read_text())
    assert (cfg["epochs"], cfg["batch_size"], cfg["lr"], cfg["split"]) == (3, 8, 2e-3, "random")
    assert cfg["model"]["widths"] == [8, 16, 16] and "max_steps" not in cfg
    # The saved split is exactly make_split's held-out side.
    split = json.loads((full_run / "split.json").read_text())
    _, test = make_split(load_meta(tiny_data), "random", 0)
    assert split["test_indices"] == test.tolist() and split["n_train"] + split["n_test"] == 80
    state, _, _, _ = load_training_state(last)
    assert (state.epoch, state.step, state.batch_in_epoch, state.finished) == (3, 27, 0, True)
    assert (
        state.best_metric is not None and state.samples_seen == 3 * 66
    )  # 65 frames (7 validate) + 1 borrowed
    policy = DirigentPolicy.from_pretrained(last / "pretrained_model")
    assert policy.cfg.widths == (8, 16, 16)


def test_checkpoints_are_safetensors_and_json_only(full_run: Path):
    files = [p for p in (full_run / "checkpoints").rglob("*") if p.is_file()]
    assert files
    robot = [p for p in files if p.parent.name == "robot" and p.parent.parent.name == "pretrained_model"]
    # the copy of the robot next to config.json: its spec and URDF, text
    assert sorted({p.name for p in robot}) == ["nicol.urdf", "robot.yaml"]
    for p in robot:
        assert not p.read_bytes().startswith(b"\x80"), f"{p} looks like a pickle"
        p.read_text()
    for p in (p for p in files if p not in robot):
        assert p.suffix in (".safetensors", ".json"), p
        if p.suffix == ".json":
            json.loads(p.read_text())
        else:
            with safe_open(str(p), framework="pt") as f:
                assert list(f.keys())
        assert not p.read_bytes().startswith(b"\x80"), f"{p} looks like a pickle"


def test_loss_falls_and_tensorboard_has_the_scalars(full_run: Path):
    history = json.loads((full_run / "history.json").read_text())
    assert [h["epoch"] for h in history] == [0, 1, 2]
    assert history[-1]["train_loss"] < 0.75 * history[0]["train_loss"], history
    assert all(h["val_frames"] == 7 and h["val_ee_error_m"] > 0 for h in history)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(full_run / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in (
        "train/loss",
        "train/joint_mse",
        "train/cartesian_mse",
        "train/lr",
        "train/samples_per_s",
        "val/joint_mse",
        "val/ee_error_m",
    ):
        assert tag in tags, tags
    assert len(acc.Scalars("val/joint_mse")) == 3


def test_resume_continues_exactly(full_run: Path, tiny_data: Path, tmp_path: Path, capsys):
    run = tmp_path / "interrupted"
    args = ["train", "--data", str(tiny_data), "--out", str(run), *EPOCHS, *TINY]
    assert main([*args, "--max-steps", "13"]) == 0  # stops inside the second epoch
    state, _, _, _ = load_training_state(run / "checkpoints" / "last")
    assert (state.epoch, state.batch_in_epoch, state.step, state.finished) == (1, 4, 13, False)
    # Without --resume the run is refused; changing the model on resume is refused.
    assert main(args) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main(["train", "--out", str(run), "--resume", "--model.widths", "8", "8", "8"]) == 2
    assert "cannot change on --resume" in capsys.readouterr().err
    assert main(["train", "--out", str(run), "--resume"]) == 0

    a = load_file(str(full_run / "checkpoints/last/pretrained_model/model.safetensors"))
    b = load_file(str(run / "checkpoints/last/pretrained_model/model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    oa = load_file(str(full_run / "checkpoints/last/training_state/optimizer_state.safetensors"))
    ob = load_file(str(run / "checkpoints/last/training_state/optimizer_state.safetensors"))
    assert all(torch.equal(oa[k], ob[k]) for k in oa)
    history = json.loads((run / "history.json").read_text())
    assert history == json.loads((full_run / "history.json").read_text())


def test_time_budget_stops_with_a_checkpoint(tiny_data: Path, tmp_path: Path):
    run = tmp_path / "budget"
    args = ["train", "--data", str(tiny_data), "--out", str(run), *EPOCHS, *TINY, "--time-budget", "0.0001"]
    assert main(args) == 0
    state, _, _, _ = load_training_state(run / "checkpoints" / "last")
    assert (state.step, state.epoch, state.finished) == (1, 0, False)
