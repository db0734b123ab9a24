"""Pieces of exact resume: optimizer and RNG round trips, atomic checkpoints, the sharded sampler, configs."""

from __future__ import annotations

import argparse
import json
import random
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from dirigent.training.checkpoint import (
    TrainingState,
    capture_rng,
    load_rng_file,
    load_training_state,
    optimizer_from_flat,
    optimizer_to_flat,
    resolve_checkpoint,
    restore_rng,
    save_checkpoint,
    save_rng_file,
)
from dirigent.training.cli import config_from_args, configure
from dirigent.training.config import save_train_config
from dirigent.training.loop import EpochBatchSampler, evenly_spaced


def _adam_steps(model: torch.nn.Module, opt: torch.optim.Optimizer, n: int, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    for _ in range(n):
        loss = model(torch.randn(4, 3, generator=g)).pow(2).mean()
        loss.backward()
        opt.step()
        opt.zero_grad()


def test_optimizer_state_round_trip_continues_identically(tmp_path: Path):
    torch.manual_seed(0)
    a = torch.nn.Sequential(torch.nn.Linear(3, 5), torch.nn.Linear(5, 2))
    opt_a = torch.optim.Adam(a.parameters(), lr=1e-2, betas=(0.8, 0.99))
    _adam_steps(a, opt_a, 3, seed=1)
    tensors, meta = optimizer_to_flat(opt_a.state_dict())
    assert {"state.0.exp_avg", "state.0.exp_avg_sq", "state.0.step"} <= set(tensors)
    save_file(tensors, str(tmp_path / "opt.safetensors"))
    meta = json.loads(json.dumps(meta))
    tensors = load_file(str(tmp_path / "opt.safetensors"))
    b = torch.nn.Sequential(torch.nn.Linear(3, 5), torch.nn.Linear(5, 2))
    b.load_state_dict(a.state_dict())
    opt_b = torch.optim.Adam(b.parameters(), lr=1.0)
    opt_b.load_state_dict(optimizer_from_flat(tensors, meta))
    assert opt_b.param_groups[0]["lr"] == 1e-2 and opt_b.param_groups[0]["betas"] == (0.8, 0.99)
    _adam_steps(a, opt_a, 2, seed=2)
    _adam_steps(b, opt_b, 2, seed=2)
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(pa, pb)


def test_rng_states_round_trip(tmp_path: Path):
    torch.manual_seed(3)
    np.random.seed(4)
    random.seed(5)
    np.random.normal()  # leaves a cached gaussian in numpy's state
    save_rng_file(tmp_path / "rng.safetensors", [capture_rng(), capture_rng()])
    first = (torch.rand(3), np.random.rand(3), random.random(), np.random.normal())
    restore_rng(load_rng_file(tmp_path / "rng.safetensors", rank=1))
    again = (torch.rand(3), np.random.rand(3), random.random(), np.random.normal())
    assert torch.equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert first[2:] == again[2:]
    # a rank the file does not hold falls back to rank 0's state
    assert load_rng_file(tmp_path / "rng.safetensors", rank=5)["python"]


class _FakePolicy:
    def __init__(self, value: str, fail: bool = False):
        self.value, self.fail = value, fail

    def save_pretrained(self, directory: Path) -> Path:
        directory.mkdir(parents=True)
        (directory / "config.json").write_text(f'{{"v": "{self.value}"}}')
        if self.fail:
            raise OSError("disk full")
        return directory


def test_checkpoint_write_is_atomic(tmp_path: Path):
    model = torch.nn.Linear(2, 2)
    opt = torch.optim.Adam(model.parameters())
    model(torch.ones(1, 2)).sum().backward()
    opt.step()
    ckpt = tmp_path / "checkpoints" / "last"
    save_checkpoint(ckpt, _FakePolicy("one"), opt, TrainingState(step=1), [capture_rng()], {"history": [1]})
    save_checkpoint(ckpt, _FakePolicy("two"), opt, TrainingState(step=2, epoch=1), [capture_rng()])
    assert sorted(p.name for p in ckpt.parent.iterdir()) == ["last"]
    assert '"two"' in (ckpt / "pretrained_model" / "config.json").read_text()
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(ckpt, _FakePolicy("three", fail=True), opt, TrainingState(step=3), [capture_rng()])
    assert sorted(p.name for p in ckpt.parent.iterdir()) == ["last"]  # the old one stays whole
    state, opt_state, rng, extra = load_training_state(ckpt)
    assert (state.step, state.epoch) == (2, 1) and "param_groups" in opt_state and "torch_cpu" in rng
    assert resolve_checkpoint(tmp_path, "last") == ckpt
    with pytest.raises(FileNotFoundError, match="the run has: \\['last'\\]"):
        resolve_checkpoint(tmp_path, "best")


def test_sampler_shards_deterministically():
    n, bs = 11, 3
    ranks = [EpochBatchSampler(n, bs, seed=7, rank=r, world_size=2) for r in range(2)]
    assert ranks[0].batches_per_epoch == 2  # ceil(ceil(11 / 2) / 3)
    shards = [[i for b in s.epoch_batches(0) for i in b] for s in ranks]
    assert len(shards[0]) == len(shards[1]) == 6
    assert set(shards[0]) | set(shards[1]) == set(range(n))  # padded by wrapping: 12 slots for 11 frames
    assert ranks[0].epoch_batches(0) == EpochBatchSampler(n, bs, seed=7, rank=0, world_size=2).epoch_batches(
        0
    )
    assert ranks[0].epoch_batches(0) != ranks[0].epoch_batches(1)
    single = EpochBatchSampler(n, bs, seed=7)
    single.set_epoch(2, start_batch=2)
    assert list(single) == single.epoch_batches(2)[2:] and len(single) == 2
    assert evenly_spaced(np.arange(10), 3).tolist() == [0, 4, 9]
    assert evenly_spaced(np.arange(4), 0).tolist() == [0, 1, 2, 3]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure(parser)
    return parser.parse_args(argv)


def test_config_from_flags_preset_and_resume(tmp_path: Path):
    cfg = config_from_args(
        _parse(
            [
                "--data",
                "d",
                "--out",
                str(tmp_path),
                "--preset",
                "tiny",
                "--model.widths",
                "4",
                "8",
                "8",
                "--lr",
                "3e-4",
                "--max-steps",
                "5",
            ]
        )
    )
    assert cfg.model.image_size == 32 and cfg.model.widths == (4, 8, 8)  # preset, then the flag
    assert (cfg.lr, cfg.max_steps, cfg.epochs, cfg.batch_size) == (3e-4, 5, 20, 6)
    save_train_config(cfg, tmp_path)
    resumed = config_from_args(_parse(["--out", str(tmp_path), "--resume", "--epochs", "30"]))
    assert resumed.model.widths == (4, 8, 8) and resumed.lr == 3e-4 and resumed.epochs == 30
    assert resumed.max_steps is None and resumed.resume  # session limits are not inherited
    with pytest.raises(ValueError, match="cannot change on --resume"):
        config_from_args(_parse(["--out", str(tmp_path), "--resume", "--model.w-joint", "0"]))
    # the same model flags again (an interrupted study row resuming) are no change
    again = config_from_args(_parse(["--out", str(tmp_path), "--resume", "--model.image-size", "32"]))
    assert again.model.image_size == 32
    with pytest.raises(ValueError, match="--data is required"):
        config_from_args(_parse(["--out", str(tmp_path)])).validate()


def test_train_help_shows_field_docs():
    parser = argparse.ArgumentParser()
    configure(parser)
    text = parser.format_help()
    for flag in (
        "--split",
        "--resume",
        "--max-steps",
        "--time-budget",
        "--preset",
        "--model.widths",
        "--model.inference-steps",
    ):
        assert flag in text
    assert "Adam learning rate" in text


def test_run_config_written_before_the_block_options_resumes_with_its_old_wiring(tmp_path: Path):
    from dirigent.models import DirigentConfig
    from dirigent.training.config import CONFIG_FILE, TrainConfig, load_train_config

    cfg = TrainConfig(data=tmp_path, out=tmp_path / "run", model=DirigentConfig.preset("predecessor"))
    save_train_config(cfg, tmp_path)
    data = json.loads((tmp_path / CONFIG_FILE).read_text())
    for name in ("attention_32_kv_pool", "decoder_attention", "up_block"):
        del data["model"][name]
    (tmp_path / CONFIG_FILE).write_text(json.dumps(data))
    assert load_train_config(tmp_path).model == DirigentConfig.preset("predecessor")
