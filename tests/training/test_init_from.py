"""`dirigent train --init-from RUN`: fine-tuning starts from RUN's saved weights and normalisation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file
from tinyrun import TINY

from dirigent.cli import main

WEIGHTS = "checkpoints/last/pretrained_model/model.safetensors"
CONFIG = "checkpoints/last/pretrained_model/config.json"


def _train(data: Path, out: Path, *extra: str) -> None:
    args = ["train", "--data", str(data), "--out", str(out), "--epochs", "1", "--batch-size", "8", *TINY]
    assert main([*args, "--ema-decay", "0", *extra]) == 0


def test_fine_tuning_starts_from_the_runs_weights_and_normalisation(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--split", "person=p2", "--normalization", "dataset", "--max-steps", "4",
           "--lr", "1e-2")  # fmt: skip
    # a tiny learning rate: after one step the weights are still the base run's, a fresh init's are not
    tuned, fresh = tmp_path / "tuned", tmp_path / "fresh"
    flags = ("--split", "random", "--normalization", "dataset", "--max-steps", "1", "--lr", "1e-12")
    _train(tiny_data, tuned, *flags, "--init-from", str(base), "--warmup-steps", "0")
    _train(tiny_data, fresh, *flags, "--warmup-steps", "0")
    w_base, w_tuned, w_fresh = (load_file(str(r / WEIGHTS)) for r in (base, tuned, fresh))
    assert all(torch.allclose(w_base[k], w_tuned[k], atol=1e-6) for k in w_base)
    assert not all(torch.allclose(w_base[k], w_fresh[k], atol=1e-3) for k in w_base)
    # the normalisation travels with the weights: the base run's, not that of the tuned run's own frames
    norm = {r: json.loads((r / CONFIG).read_text())["normalization"] for r in (base, tuned, fresh)}
    assert norm[tuned] == norm[base] and norm[fresh] != norm[base]
    saved = json.loads((tuned / "train_config.json").read_text())
    assert saved["init_from"] == str(base)


def test_a_network_of_another_shape_is_refused_by_name(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--max-steps", "1")
    with pytest.raises(ValueError, match="--init-from .*wrong shape|--init-from .*missing"):
        _train(tiny_data, tmp_path / "other", "--max-steps", "1", "--init-from", str(base),
               "--model.head-channels", "3")  # fmt: skip


def test_a_frozen_image_encoder_keeps_the_runs_weights_while_the_rest_trains(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--max-steps", "2")
    tuned = tmp_path / "tuned"
    _train(tiny_data, tuned, "--max-steps", "3", "--lr", "1e-2", "--warmup-steps", "0",
           "--init-from", str(base), "--freeze-image-encoder")  # fmt: skip
    w_base, w_tuned = (load_file(str(r / WEIGHTS)) for r in (base, tuned))
    frozen = [k for k in w_base if k.startswith("encoder_c.")]
    rest = [k for k in w_base if not k.startswith("encoder_c.")]
    assert frozen and rest
    assert all(torch.equal(w_base[k], w_tuned[k]) for k in frozen)
    assert not all(torch.allclose(w_base[k], w_tuned[k], atol=1e-6) for k in rest)


def test_l2_sp_at_full_strength_keeps_the_initial_weights(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--max-steps", "2")
    flags = ("--max-steps", "3", "--lr", "1e-2", "--warmup-steps", "0", "--init-from", str(base))
    # lr x l2_sp = 1: every step is pulled all the way back; without the pull the weights move
    _train(tiny_data, tmp_path / "anchored", *flags, "--l2-sp", "100")
    _train(tiny_data, tmp_path / "free", *flags)
    w_base, w_anchored, w_free = (load_file(str(r / WEIGHTS)) for r in (base, tmp_path / "anchored",
                                                                        tmp_path / "free"))  # fmt: skip
    assert all(torch.allclose(w_base[k], w_anchored[k], atol=1e-6) for k in w_base)
    assert not all(torch.allclose(w_base[k], w_free[k], atol=1e-4) for k in w_base)


def test_l2_sp_needs_init_from():
    from dirigent.training.config import TrainConfig

    with pytest.raises(ValueError, match="l2_sp .*needs --init-from"):
        TrainConfig(data=Path("d"), out=Path("o"), l2_sp=1.0).validate()


def test_replay_mixes_its_share_of_another_recording_into_training(tiny_data: Path, tmp_path: Path):
    from tinyrun import write_learnable_dataset

    from dirigent.training.config import TrainConfig
    from dirigent.training.loop import replay_dataset, replay_frames

    picked = replay_frames(100, 30, 0.25)  # 10 frames, a quarter of the 40, spread over the recording
    assert len(picked) == 10 and picked[0] == 0 and picked[-1] == 99
    assert len(replay_frames(5, 30, 0.5)) == 5  # fewer than asked: all of them
    other = write_learnable_dataset(tmp_path / "other", seed=3, people=("q1", "q2"))
    cfg = TrainConfig(data=tiny_data, out=tmp_path / "run", replay=other, replay_fraction=0.5, cache=False)
    from dirigent.data import DiriDataset, dataset_robot, load_meta

    meta = load_meta(tiny_data)
    fit = DiriDataset(tiny_data, list(range(40)), meta=meta, image_size=16, cache=False)
    mixed = replay_dataset(fit, cfg, dataset_robot(meta), {"image_size": 16, "cache": False})
    assert len(mixed) == 80  # 40 + 40: half of the mix
    first, last = mixed[0], mixed[79]
    assert set(first) == set(last)
    # a run with --replay trains (and records the share in its saved config)
    _train(tiny_data, tmp_path / "replayed", "--max-steps", "2", "--replay", str(other),
           "--replay-fraction", "0.3")  # fmt: skip
    saved = json.loads((tmp_path / "replayed" / "train_config.json").read_text())
    assert saved["replay"] == str(other) and saved["replay_fraction"] == 0.3


def test_wise_ft_saves_the_mix_of_initial_and_fine_tuned_weights(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--max-steps", "2")
    flags = ("--max-steps", "3", "--lr", "1e-2", "--warmup-steps", "0", "--init-from", str(base))
    _train(tiny_data, tmp_path / "tuned", *flags)
    _train(tiny_data, tmp_path / "wise", *flags, "--wise-ft", "0.25")
    w0, w1, mix = (load_file(str(r / WEIGHTS)) for r in (base, tmp_path / "tuned", tmp_path / "wise"))
    # training is the same; only what is saved is 0.25 x tuned + 0.75 x initial
    assert all(torch.allclose(mix[k], 0.25 * w1[k] + 0.75 * w0[k], atol=1e-6) for k in w0)
    assert not all(torch.allclose(mix[k], w1[k], atol=1e-4) for k in w0)


def test_wise_ft_with_ema_resumes_exactly(tiny_data: Path, tmp_path: Path):
    base = tmp_path / "base"
    _train(tiny_data, base, "--max-steps", "2")
    args = ["train", "--data", str(tiny_data), "--epochs", "1", "--batch-size", "8", *TINY, "--lr", "1e-2",
            "--ema-decay", "0.9", "--wise-ft", "0.5", "--init-from", str(base)]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "plain"), "--max-steps", "4"]) == 0
    assert main([*args, "--out", str(tmp_path / "cut"), "--max-steps", "2"]) == 0
    assert main(["train", "--out", str(tmp_path / "cut"), "--resume", "--max-steps", "4"]) == 0
    plain, cut = (load_file(str(tmp_path / r / WEIGHTS)) for r in ("plain", "cut"))
    assert all(torch.allclose(plain[k], cut[k], atol=1e-6) for k in plain)
    ema = tmp_path / "cut" / "checkpoints/last/training_state/ema_weights.safetensors"
    assert ema.is_file()  # the EMA is kept apart: pretrained_model holds the mix
