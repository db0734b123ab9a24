"""Shared by the auxiliary-loss tests: train the tiny network with and without a flag on a copy of the
session's simulated recordings."""

from __future__ import annotations

import shutil
from pathlib import Path

import torch
from safetensors.torch import load_file

from dirigent.cli import main

TINY = [
    "--preset", "tiny", "--model.image-size", "16", "--model.attention-32", "false",
    "--model.precision", "fp32", "--model.channels-last", "false", "--num-workers", "0", "--cache", "false",
    "--val-frames", "0", "--epochs", "1", "--batch-size", "8", "--lr", "2e-3", "--max-steps", "3",
    "--save-every-steps", "0", "--seed", "0",
]  # fmt: skip
WEIGHTS = "checkpoints/last/pretrained_model/model.safetensors"


def train_with_and_without(
    dataset: Path, tmp_path: Path, flags: list[str], base: tuple[str, ...] = ()
) -> dict[str, dict[str, torch.Tensor]]:
    """Weights of runs `tmp_path/plain` (TINY + base) and `tmp_path/aux` (+ flags); asserts the flags
    changed the condition encoder and that `dirigent eval` works on the aux run."""
    data = tmp_path / "data"  # a copy: eval writes a frame cache, the session's dataset must stay as recorded
    shutil.copytree(dataset, data)
    runs = {}
    for name, extra in (("plain", []), ("aux", flags)):
        run = tmp_path / name
        assert main(["train", "--data", str(data), "--out", str(run), *TINY, *base, *extra]) == 0
        runs[name] = load_file(str(run / WEIGHTS))
    shared = [k for k in runs["plain"] if "encoder_c" in k]
    assert any(not torch.equal(runs["plain"][k], runs["aux"][k]) for k in shared)  # the loss reached it
    assert main(["eval", "--run", str(tmp_path / "aux"), "--max-frames", "8"]) == 0
    return runs
