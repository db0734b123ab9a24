"""`dirigent train --model-kind baseline` end to end: checkpoints of the baseline's format, exact resume,
and `dirigent eval` on the run."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file
from tinyrun import BASELINE_TINY

from dirigent.cli import main
from dirigent.models import BaselinePolicy, load_pretrained
from dirigent.models.baseline import BASELINE_FORMAT

EPOCHS = ["--epochs", "2", "--batch-size", "8", "--lr", "2e-3"]
WEIGHTS = "checkpoints/last/pretrained_model/model.safetensors"


def test_baseline_trains_resumes_and_evaluates(tiny_data: Path, tmp_path: Path, capsys):
    full, split = tmp_path / "full", tmp_path / "split"
    assert main(["train", "--data", str(tiny_data), "--out", str(full), *EPOCHS, *BASELINE_TINY]) == 0
    # stopped inside the first epoch, then resumed with the saved config
    args = ["train", "--data", str(tiny_data), "--out", str(split), *EPOCHS, *BASELINE_TINY]
    assert main([*args, "--max-steps", "5"]) == 0
    assert main(["train", "--out", str(split), "--resume", "--model-kind", "dirigent"]) == 2
    assert "cannot change on --resume" in capsys.readouterr().err
    assert main(["train", "--out", str(split), "--resume"]) == 0

    saved = json.loads((split / "train_config.json").read_text())
    assert saved["model_kind"] == "baseline" and saved["baseline"]["image_size"] == 32
    config = json.loads((split / "checkpoints/last/pretrained_model/config.json").read_text())
    assert config["format"] == BASELINE_FORMAT
    policy = load_pretrained(split / "checkpoints/last/pretrained_model")
    assert isinstance(policy, BaselinePolicy) and policy.cfg.base_width == 8
    history = json.loads((split / "history.json").read_text())
    assert [row["epoch"] for row in history] == [0, 1]
    assert all(row["val_frames"] == 7 and row["val_ee_error_m"] > 0 for row in history)
    assert history == json.loads((full / "history.json").read_text())
    a, b = load_file(str(full / WEIGHTS)), load_file(str(split / WEIGHTS))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)

    assert main(["eval", "--run", str(split), "--batch-size", "16"]) == 0
    m = json.loads((split / "metrics.json").read_text())
    keys = {"joint_mse", "cartesian_mse", "axis_error_m", "per_arm", "per_participant", "n_frames", "steps"}
    assert set(m) >= keys | {"model_kind", "model", "split", "checkpoint"}
    assert (m["model_kind"], m["steps"], m["n_frames"]) == ("baseline", 1, 8)  # random 90:10 of 80 frames
    assert m["model"]["backbone"] == "resnet18" and m["checkpoint"]["epoch"] == 2
    assert set(m["axis_error_m"]) == {"x", "y", "z", "mean"} and set(m["per_arm"]) == {"right", "left"}
    assert 0 < m["joint_mse"] < 4 and m["cartesian_mse"] > 0


def test_baseline_refines_from_the_training_mean_pose(tiny_data: Path, tmp_path: Path):
    """`--baseline.init mean` (the horopose preset's): the start is the training frames' mean pose, saved."""
    import numpy as np

    from dirigent.data import load_meta

    run = tmp_path / "mean"
    argv = [
        "train",
        "--data",
        str(tiny_data),
        "--out",
        str(run),
        "--max-steps",
        "1",
        *BASELINE_TINY,
        "--baseline.init",
        "mean",
        "--recipe",
        "horopose",
    ]
    assert main(argv) == 0
    policy = load_pretrained(run / "checkpoints/last/pretrained_model")
    split = json.loads((run / "split.json").read_text())
    meta = load_meta(tiny_data)
    fit = np.setdiff1d(
        np.arange(meta.n_frames), np.concatenate([split["test_indices"], split["val_indices"]])
    )
    actions = torch.from_numpy(meta.read_column("action")[fit].astype(np.float32))
    want = policy.normalize_actions(actions).mean(dim=0)
    assert torch.allclose(policy.network.q_init, want, atol=1e-5)
    assert json.loads((run / "train_config.json").read_text())["grad_clip"] == 5.0
