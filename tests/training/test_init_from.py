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
