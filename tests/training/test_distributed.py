"""The same training command under torchrun: 2 CPU processes (gloo) shard the data, rank 0 alone writes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import torch
from tinyrun import TINY

from dirigent.models import DirigentPolicy


def test_torchrun_two_cpu_processes(tiny_data: Path, tmp_path: Path):
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent)) or shutil.which("torchrun")
    assert torchrun, "torchrun not found next to the interpreter"
    run = tmp_path / "ddp"
    env = {**os.environ, "DIRIGENT_PROGRESS": "0", "OMP_NUM_THREADS": "1"}
    cmd = [
        torchrun,
        "--standalone",
        "--nproc-per-node=2",
        "-m",
        "dirigent.training.cli",
        "--data",
        str(tiny_data),
        "--out",
        str(run),
        "--epochs",
        "1",
        "--batch-size",
        "4",
        *TINY,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=180)
    assert proc.returncode == 0, proc.stderr[-4000:]
    err = proc.stderr
    # Both ranks ran, each on its half of the 65 frames to fit (72 training frames, 7 of them held back for
    # validation): 9 batches of 4, the last of one frame padded to two; effective batch 8.
    assert "rank 0/2: 33 of 65 training frames, 9 batches of 4" in err
    assert "rank 1/2: 33 of 65 training frames, 9 batches of 4" in err
    assert "effective batch 8 = 4 x 2 process(es)" in err
    assert err.count("epoch 1/1: train loss") == 1  # rank 0 alone reports and writes
    assert [p.name for p in (run / "checkpoints").iterdir()] == ["last"]
    state = json.loads((run / "checkpoints/last/training_state/training_state.json").read_text())
    ts = state["training_state"]
    assert (ts["world_size"], ts["step"], ts["samples_seen"], ts["finished"]) == (2, 9, 68, True)
    from safetensors import safe_open

    with safe_open(str(run / "checkpoints/last/training_state/rng_state.safetensors"), framework="pt") as f:
        assert f.metadata()["world_size"] == "2"
        # the ranks drew from different noise streams
        assert not torch.equal(f.get_tensor("rank0.torch_cpu"), f.get_tensor("rank1.torch_cpu"))
    history = json.loads((run / "history.json").read_text())
    assert len(history) == 1 and history[0]["val_frames"] == 7  # validation reduced over both ranks
    policy = DirigentPolicy.from_pretrained(run / "checkpoints/last/pretrained_model")
    assert policy.cfg.image_size == 16
