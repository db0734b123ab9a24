"""The pose3d ablation end to end: a tiny model trains on simulated keypoints + depth, then predicts."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from dirigent.cli import main
from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.inference.imitator import Imitator
from dirigent.training.config import TrainConfig

# fp32, 16 px, no workers or cache: one epoch of ~5 steps of ~50 ms.
TINY_RUN = [
    "--preset", "tiny", "--model.image-size", "16", "--model.attention-32", "false",
    "--model.precision", "fp32", "--model.channels-last", "false", "--num-workers", "0", "--cache", "false",
    "--val-frames", "8", "--val-batch-size", "8", "--log-every", "1", "--device", "cpu",
]  # fmt: skip


@pytest.fixture
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_dataset_kwargs_request_the_condition_features():
    for cond, keys in (
        ("rgb", ()),
        ("pose2d", (KEYPOINTS_KEY,)),
        ("pose3d", (KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY)),
    ):
        cfg = TrainConfig()
        cfg.model.condition = cond
        assert cfg.dataset_kwargs()["extra_keys"] == keys


def test_pose3d_model_trains_on_simulated_keypoints(tiny_dataset, tmp_path, one_thread):
    root, _ = tiny_dataset
    run = tmp_path / "run"
    args = ["train", "--data", str(root), "--out", str(run), "--model.condition", "pose3d"]
    assert main([*args, "--epochs", "1", "--batch-size", "16", *TINY_RUN]) == 0
    history = json.loads((run / "history.json").read_text())
    assert len(history) == 1  # one full epoch: training and the held-out validation both drew pose3d images
    assert np.isfinite(history[0]["train_loss"]) and np.isfinite(history[0]["val_joint_mse"])
    assert history[0]["val_frames"] > 0
    imitator = Imitator.from_pretrained(run)
    assert imitator.policy.cfg.condition == "pose3d"
    table = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
    kp = np.array(table.column(KEYPOINTS_KEY).to_pylist()[:2], dtype=np.float32).reshape(2, 17, 3)
    depth = np.array(table.column(KEYPOINTS_DEPTH_KEY).to_pylist()[:2], dtype=np.float32)
    q = imitator.from_keypoints(kp, depth)
    assert q.shape == (2, len(imitator.action_names)) and np.isfinite(q).all()
    assert imitator.from_keypoints(kp[0], depth[0]).shape == (len(imitator.action_names),)
    with pytest.raises(ValueError, match="depth"):
        imitator.from_keypoints(kp)
