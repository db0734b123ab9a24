"""Losing nothing on interruption: checkpoints every N steps, and SIGINT / SIGTERM stop after a whole step."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp
from safetensors.torch import load_file
from tinyrun import TINY

from dirigent.cli import main
from dirigent.models import DirigentPolicy
from dirigent.training import loop
from dirigent.training.checkpoint import load_training_state
from dirigent.training.stop import GracefulStop, agreed_stop

# 72 training frames in batches of 8: 9 steps per epoch, 18 in all.
EPOCHS = ["--epochs", "2", "--batch-size", "8", "--lr", "2e-3"]
STEPS_PER_EPOCH = 9


def _args(data: Path, run: Path, *extra: str) -> list[str]:
    return ["train", "--data", str(data), "--out", str(run), *EPOCHS, *TINY, *extra]


def _assert_same_weights(a_run: Path, b_run: Path) -> None:
    rel = "checkpoints/last/pretrained_model/model.safetensors"
    a, b = load_file(str(a_run / rel)), load_file(str(b_run / rel))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def plain_run(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted reference run, without step checkpoints."""
    run = tmp_path_factory.mktemp("runs") / "plain"
    assert main(_args(tiny_data, run, "--save-every-steps", "0")) == 0
    return run


def test_step_checkpoints_resume_exactly(
    plain_run: Path, tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    run, kept = tmp_path / "steps", tmp_path / "kept"
    saves: list[tuple[int, int, int]] = []
    save = loop.save_checkpoint

    def recording_save(ckpt_dir, policy, optimizer, state, *rest, **kw):
        out = save(ckpt_dir, policy, optimizer, state, *rest, **kw)
        saves.append((state.epoch, state.batch_in_epoch, state.step))
        if state.step == 12:  # what a crash (SIGKILL, power loss) after step 12 would leave behind
            shutil.copytree(out, kept / "checkpoints" / "last")
        return out

    monkeypatch.setattr(loop, "save_checkpoint", recording_save)
    assert main(_args(tiny_data, run, "--save-every-steps", "4")) == 0
    # every 4 steps inside an epoch, plus the epoch ends (steps 9 and 18)
    assert saves == [(0, 4, 4), (0, 8, 8), (1, 0, 9), (1, 3, 12), (1, 7, 16), (2, 0, 18)]
    _assert_same_weights(plain_run, run)  # writing checkpoints changes nothing

    for name in ("train_config.json", "split.json"):
        shutil.copy(run / name, kept / name)
    state, _, _, extra = load_training_state(kept / "checkpoints" / "last")
    assert (state.epoch, state.batch_in_epoch, state.step, state.finished) == (1, 3, 12, False)
    assert len(extra["history"]) == 1 and extra["epoch_accum"]["n"] == 3
    monkeypatch.setattr(loop, "save_checkpoint", save)
    assert main(["train", "--out", str(kept), "--resume"]) == 0
    _assert_same_weights(plain_run, kept)
    assert (kept / "history.json").read_text() == (plain_run / "history.json").read_text()


def test_sigterm_finishes_the_step_and_resumes_exactly(
    plain_run: Path, tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
):
    run = tmp_path / "term"
    before = signal.getsignal(signal.SIGTERM)
    calls = {"n": 0}
    to_device = loop.to_device

    def signalling_to_device(batch, device):
        calls["n"] += 1
        if calls["n"] == 5:  # arrives before step 5's forward pass: step 5 still completes
            signal.raise_signal(signal.SIGTERM)
        return to_device(batch, device)

    monkeypatch.setattr(loop, "to_device", signalling_to_device)
    assert main(_args(tiny_data, run, "--save-every-steps", "0")) == 143
    err = capsys.readouterr().err
    assert "SIGTERM: stopped at epoch 1/2 (batch 5/9), step 5" in err and "--resume" in err
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is gone again
    state, _, _, _ = load_training_state(run / "checkpoints" / "last")
    assert (state.epoch, state.batch_in_epoch, state.step, state.finished) == (0, 5, 5, False)
    monkeypatch.setattr(loop, "to_device", to_device)
    assert main(["train", "--out", str(run), "--resume"]) == 0
    _assert_same_weights(plain_run, run)


def test_sigint_to_a_training_process(tiny_data: Path, tmp_path: Path):
    """A real `dirigent train` process: Ctrl-C once its first step checkpoint exists."""
    run = tmp_path / "ctrl-c"
    env = {**os.environ, "DIRIGENT_PROGRESS": "0", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "dirigent.cli", *_args(tiny_data, run, "--save-every-steps", "2")]
    cmd[cmd.index("--epochs") + 1] = "1000"  # it must not finish before the signal
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    state_file = run / "checkpoints" / "last" / "training_state" / "training_state.json"
    try:
        deadline = time.monotonic() + 90
        while not state_file.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert state_file.exists(), proc.communicate(timeout=30)[1][-3000:]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-3000:]
    assert "SIGINT: stopped at epoch" in err and f"dirigent train --out {run} --resume" in err, err[-3000:]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last"]  # no half-written folders
    state, _, _, _ = load_training_state(run / "checkpoints" / "last")
    assert state.step >= 2 and not state.finished
    assert state.step == state.epoch * STEPS_PER_EPOCH + state.batch_in_epoch
    DirigentPolicy.from_pretrained(run / "checkpoints" / "last" / "pretrained_model")
    # Resuming finishes the run (its current epoch, to keep the test short).
    assert main(["train", "--out", str(run), "--resume", "--epochs", str(state.epoch + 1)]) == 0
    done, _, _, _ = load_training_state(run / "checkpoints" / "last")
    assert done.finished and done.step == (state.epoch + 1) * STEPS_PER_EPOCH


def test_second_ctrl_c_aborts_and_handlers_are_restored():
    before = signal.getsignal(signal.SIGINT)
    with GracefulStop(verbose=False) as stop:
        signal.raise_signal(signal.SIGTERM)
        assert stop.signum == signal.SIGTERM
        signal.raise_signal(signal.SIGINT)  # a later signal does not replace the first
        assert stop.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGINT) is before
    with pytest.raises(KeyboardInterrupt), GracefulStop(verbose=False) as stop:
        signal.raise_signal(signal.SIGINT)
        assert stop.signum == signal.SIGINT
        signal.raise_signal(signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before


class _TwoRanks:
    num_processes = 2
    device = torch.device("cpu")


def _agree(rank: int, port: int, out: str) -> None:
    url = f"tcp://127.0.0.1:{port}"
    torch.distributed.init_process_group("gloo", init_method=url, rank=rank, world_size=2)
    try:
        acc = _TwoRanks()
        # rank 1 alone is signalled at the 2nd check; at the 3rd, rank 0 has SIGINT and rank 1 a spent budget
        codes = [
            agreed_stop(0, acc),
            agreed_stop(signal.SIGTERM if rank else 0, acc),
            agreed_stop(1 if rank else signal.SIGINT, acc),
        ]
    finally:
        torch.distributed.destroy_process_group()
    Path(out, f"rank{rank}.json").write_text(json.dumps(codes))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ranks_agree_on_the_stop(tmp_path: Path):
    """The all-reduce that makes every rank stop after the same step when only one was signalled."""
    # fork: the children reuse the imported torch (spawning two fresh interpreters costs seconds)
    mp.start_processes(_agree, args=(_free_port(), str(tmp_path)), nprocs=2, start_method="fork")
    got = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert got == [[0, 15, 2], [0, 15, 2]]
