"""Recipe options change training (not only a flag); EMA weights are what Imitator loads; validation frames
come from the training people, never the held-out ones; the recipe's values yield to explicit flags."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from tinyrun import TINY

from dirigent.cli import main
from dirigent.inference import Imitator
from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot
from dirigent.training.augment import Augmenter, mirror_actions, mirror_map
from dirigent.training.config import TrainConfig
from dirigent.training.loop import learning_rate, person_validation_split, validation_split
from dirigent.training.recipes import RECIPES, apply_recipe

STEPS = ["--epochs", "1", "--batch-size", "8", "--lr", "2e-3", "--max-steps", "4", "--save-every-steps", "0"]
WEIGHTS = "checkpoints/last/pretrained_model/model.safetensors"


def _train(data: Path, run: Path, *extra: str) -> dict[str, torch.Tensor]:
    assert main(["train", "--data", str(data), "--out", str(run), *STEPS, *TINY, *extra]) == 0
    return load_file(str(run / WEIGHTS))


def _differ(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return any(not torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def plain(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, torch.Tensor]:
    return _train(tiny_data, tmp_path_factory.mktemp("plain") / "run")


@pytest.mark.parametrize(
    "flags",
    [
        ["--augment", "standard"],
        ["--augment", "hue"],
        ["--mirror", "true"],
        ["--model.top-noise-fraction", "1.0"],
        ["--normalization", "dataset"],
        ["--lr-schedule", "cosine", "--schedule-steps", "4"],
        ["--grad-clip", "1e-3"],
        ["--ema-decay", "0.9"],
        ["--model.head-dropout", "0.5"],
        ["--optimizer", "adamw", "--weight-decay", "0.1"],
    ],
    ids=lambda f: f[0].lstrip("-"),
)
def test_each_recipe_option_changes_the_trained_weights(tiny_data, tmp_path, plain, flags):
    assert _differ(plain, _train(tiny_data, tmp_path / "run", *flags))


def test_ema_weights_are_what_imitator_and_resume_use(tiny_data: Path, tmp_path: Path):
    run = tmp_path / "ema"
    _train(tiny_data, run, "--ema-decay", "0.9")
    raw = load_file(str(run / "checkpoints/last/training_state/train_weights.safetensors"))
    saved = load_file(str(run / WEIGHTS))
    assert _differ(raw, saved)  # the average is not the trained weights
    imitator = Imitator.from_pretrained(run)
    for k, v in imitator.policy.network.state_dict().items():
        assert torch.equal(v, saved[k]), k
    # The EMA follows its formula: with decay ramp min(d, (1+n)/(10+n)) from the initial weights.
    state = json.loads((run / "checkpoints/last/training_state/training_state.json").read_text())
    assert state["ema_updates"] == 4
    # Resuming continues from the trained (raw) weights, not from the average.
    cont, ref = tmp_path / "cont", tmp_path / "ref"
    _train(tiny_data, ref, "--ema-decay", "0.9", "--max-steps", "6")
    args = ["train", "--data", str(tiny_data), "--out", str(cont), *STEPS, *TINY, "--ema-decay", "0.9"]
    assert main(args) == 0
    assert main(["train", "--out", str(cont), "--resume", "--max-steps", "6", "--num-workers", "0"]) == 0
    a, b = load_file(str(cont / WEIGHTS)), load_file(str(ref / WEIGHTS))
    assert not _differ(a, b)


def test_validation_frames_are_training_people_never_held_out(tiny_data: Path, tmp_path: Path):
    run = tmp_path / "split"
    _train(tiny_data, run, "--split", "person=p2")
    record = json.loads((run / "split.json").read_text())
    val, test = set(record["val_indices"]), set(record["test_indices"])
    assert val and not val & test
    from dirigent.data import load_meta

    meta = load_meta(tiny_data)
    assert set(meta.frame_participant[sorted(val)]) == {"p1"}
    fit, v = validation_split(np.arange(100), 500)
    assert len(v) == 10 and not set(fit) & set(v) and len(fit) == 90


def test_person_validation_holds_back_a_whole_training_person(tiny_data: Path, tmp_path: Path):
    from dirigent.data import load_meta

    run = tmp_path / "valperson"
    _train(tiny_data, run, "--split", "random", "--val-person", "auto")
    record = json.loads((run / "split.json").read_text())
    meta = load_meta(tiny_data)
    val, test = set(record["val_indices"]), set(record["test_indices"])
    train = set(range(meta.n_frames)) - test
    assert val and not val & test and val <= train
    assert set(meta.frame_participant[sorted(val)]) == {"p2"}  # the training split's last participant
    p2_train = {i for i in train if meta.frame_participant[i] == "p2"}
    assert val == p2_train  # every one of their training frames, so none is fitted
    with pytest.raises(ValueError, match="val_person"):  # one training person cannot also validate
        person_validation_split(np.flatnonzero(meta.frame_participant == "p1"), meta, "auto")
    with pytest.raises(ValueError, match="p7"):
        person_validation_split(np.arange(meta.n_frames), meta, "p7")


def test_learning_rate_schedule():
    cfg = TrainConfig(lr=1e-3, warmup_steps=10, lr_schedule="cosine", min_lr_ratio=0.1)
    assert learning_rate(cfg, 0, 100) == pytest.approx(1e-4)
    assert learning_rate(cfg, 9, 100) == pytest.approx(1e-3)
    assert learning_rate(cfg, 55, 100) == pytest.approx(
        1e-3 * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * 0.5)))
    )
    assert learning_rate(cfg, 100, 100) == pytest.approx(1e-4)
    assert learning_rate(TrainConfig(lr=3e-4), 5000, 100) == 3e-4  # the paper: constant


def test_recipe_sets_defaults_and_flags_override(tiny_data: Path, tmp_path: Path):
    cfg = apply_recipe(TrainConfig(), "cpu")
    for key, value in RECIPES["cpu"].items():
        obj, name = (cfg.model, key.split(".", 1)[1]) if key.startswith("model.") else (cfg, key)
        assert getattr(obj, name) == value, key
    run = tmp_path / "cpu"
    args = ["train", "--data", str(tiny_data), "--out", str(run), "--recipe", "cpu", *STEPS, *TINY]
    assert main(args) == 0
    saved = json.loads((run / "train_config.json").read_text())
    assert saved["recipe"] == "cpu" and saved["ema_decay"] == 0.999 and saved["augment"] == "standard"
    assert saved["batch_size"] == 8 and saved["lr"] == 2e-3  # the flags given win
    assert saved["model"]["top_noise_fraction"] == 0.25
    norm = json.loads((run / "checkpoints/last/pretrained_model/config.json").read_text())["normalization"]
    assert norm["source"] == "dataset"
    assert main(["train", "--data", str(tiny_data), "--out", str(tmp_path / "x"), "--recipe", "nope"]) == 2


def test_mirror_is_exact_by_forward_kinematics():
    robot = load_robot("nicol")
    perm, signs = mirror_map(robot)
    q = robot.sample(32, generator=torch.Generator().manual_seed(3))
    m = mirror_actions(q, robot)
    pos, mpos = robot.forward_kinematics(q).position, robot.forward_kinematics(m).position
    reflected = pos.flip(1) * torch.tensor([1.0, -1.0, 1.0])
    assert (mpos - reflected).abs().max() < 1e-5
    assert torch.equal(mirror_actions(m, robot), q)  # an involution
    low, high = robot.limits
    assert ((m >= low - 1e-6) & (m <= high + 1e-6)).all()  # within the limits
    with pytest.raises(ValueError, match="needs two"):
        mirror_map(load_robot("nico"))


def test_augmenter_is_seeded_and_mirrors_half():
    robot = load_robot("nicol")
    q = robot.sample(64, generator=torch.Generator().manual_seed(0))
    batch = {"image": torch.rand(64, 3, 16, 16), "action": q}
    aug = Augmenter("standard", True, robot, seed=1)
    a, b = aug(batch, 5), aug(batch, 5)
    assert torch.equal(a["image"], b["image"]) and torch.equal(a["action"], b["action"])
    assert not torch.equal(aug(batch, 6)["image"], a["image"])
    flipped = (a["action"] != q).any(1)
    assert 16 < int(flipped.sum()) < 48
    assert torch.equal(a["action"][flipped], mirror_actions(q[flipped], robot))
    assert a["image"].min() >= 0 and a["image"].max() <= 1


def test_hue_augmentation_keeps_grey_and_brightness_order_changes_colour():
    from dirigent.training.augment import _apply_hue, _hue_matrices

    m = _hue_matrices(64, torch.Generator().manual_seed(0))
    grey = torch.full((64, 3, 2, 2), 0.4)
    assert torch.allclose(_apply_hue(grey, m), grey, atol=1e-6)  # no tint: only hue turns
    red = torch.zeros(64, 3, 1, 1)
    red[:, 0] = 0.8
    out = _apply_hue(red, m).flatten(1)
    assert (out.argmax(1) != 0).sum() > 20  # most frames no longer show red
    assert 4 <= int((out.std(1) < 1e-6).sum()) <= 24  # about a fifth turned grey


def test_top_noise_fraction_biases_the_noise_levels():
    from dirigent.models.diffusion import ActionDiffusion

    diff = ActionDiffusion(DirigentConfig(top_noise_fraction=0.5))
    t = diff.sample_timesteps(4000, torch.device("cpu"), torch.Generator().manual_seed(0))
    assert 0.45 < (t == 999).float().mean() < 0.55
    uniform = ActionDiffusion(DirigentConfig()).sample_timesteps(4000, torch.device("cpu"))
    assert (uniform == 999).float().mean() < 0.01


def test_dataset_normalisation_spans_the_data_within_the_limits():
    robot = load_robot("nicol")
    q = robot.sample(100, generator=torch.Generator().manual_seed(0)) * 0.3
    norm = DirigentPolicy.dataset_normalization(robot, DirigentConfig(), q)
    low, high = robot.limits
    lo, hi = torch.tensor(norm["action_low"]), torch.tensor(norm["action_high"])
    assert (lo >= low).all() and (hi <= high).all() and (lo <= q.amin(0)).all() and (hi >= q.amax(0)).all()
    policy = DirigentPolicy(DirigentConfig.preset("tiny"), robot, normalization=norm)
    x = policy.normalize_actions(q)
    assert x.abs().max() <= 1.0 and x.abs().max() > 0.85


def test_aux_depth_on_data_without_depths_names_the_column(tiny_data: Path, tmp_path: Path, capsys):
    rc = main(
        [
            "train",
            "--data",
            str(tiny_data),
            "--out",
            str(tmp_path / "r"),
            *STEPS,
            *TINY,
            "--model.aux-depth",
            "1",
        ]
    )
    assert rc != 0
    assert "observation.human_keypoints_depth" in capsys.readouterr().err
