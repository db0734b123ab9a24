"""The auxiliary depth loss: its target, that it changes training on simulated recordings, that the mirror
swaps the person's keypoints with the image, and a clear error on data without keypoint depths."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from dirigent.cli import main
from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY
from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.models.policy import AUX_DEPTH_SCALE_M
from dirigent.training.augment import Augmenter
from dirigent.training.config import dataset_kwargs

TINY = [
    "--preset", "tiny", "--model.image-size", "16", "--model.attention-32", "false",
    "--model.precision", "fp32", "--model.channels-last", "false", "--num-workers", "0", "--cache", "false",
    "--val-frames", "0", "--epochs", "1", "--batch-size", "8", "--lr", "2e-3", "--max-steps", "3",
    "--save-every-steps", "0", "--seed", "0",
]  # fmt: skip
WEIGHTS = "checkpoints/last/pretrained_model/model.safetensors"


def _policy(**kw) -> DirigentPolicy:
    from dirigent.robots import load_robot

    torch.manual_seed(0)
    return DirigentPolicy(
        DirigentConfig.preset("tiny", image_size=16, precision="fp32", **kw), load_robot("nicol")
    )


def test_target_is_elbow_and_wrist_depth_in_front_of_the_shoulders():
    depth = torch.full((2, 17), 2.0)
    depth[:, 5], depth[:, 6] = 1.9, 2.1  # shoulders: mean 2.0
    depth[0, 9] = 1.7  # left wrist 30 cm in front of them
    target = _policy(aux_depth=1.0).aux_depth_target({KEYPOINTS_DEPTH_KEY: depth})
    expected = torch.zeros(2, 4)
    expected[0, 2] = -0.3 / AUX_DEPTH_SCALE_M
    assert torch.allclose(target, expected, atol=1e-6)
    with pytest.raises(ValueError, match=KEYPOINTS_DEPTH_KEY):
        _policy(aux_depth=1.0).aux_depth_target({"image": torch.zeros(1)})


def test_only_training_reads_the_depth_column():
    cfg = DirigentConfig.preset("tiny", aux_depth=1.0)
    assert KEYPOINTS_DEPTH_KEY in dataset_kwargs(cfg, training=True)["extra_keys"]
    assert KEYPOINTS_DEPTH_KEY not in dataset_kwargs(cfg)["extra_keys"]  # eval works on data without it
    assert dataset_kwargs(DirigentConfig.preset("tiny"), training=True)["extra_keys"] == ()


def test_mirror_swaps_left_and_right_keypoints_with_the_image():
    from dirigent.robots import load_robot

    robot = load_robot("nicol")
    depth = torch.arange(17.0).repeat(64, 1)
    batch = {"image": torch.rand(64, 3, 8, 8), "action": robot.sample(64), KEYPOINTS_DEPTH_KEY: depth}
    out = Augmenter("none", True, robot, seed=0)(batch, 0)
    flipped = (out["action"] != batch["action"]).any(1)
    assert 0 < int(flipped.sum()) < 64
    assert torch.equal(out[KEYPOINTS_DEPTH_KEY][~flipped], depth[~flipped])
    assert out[KEYPOINTS_DEPTH_KEY][flipped][0, [5, 6, 9, 10]].tolist() == [6.0, 5.0, 10.0, 9.0]


def test_aux_depth_changes_training_on_simulated_recordings(tiny_dataset, tmp_path: Path):
    import shutil

    data = tmp_path / "data"  # a copy: eval writes a frame cache, the session's dataset must stay as recorded
    shutil.copytree(tiny_dataset[0], data)
    runs = {}
    for name, flags in (("plain", []), ("aux", ["--model.aux-depth", "1.0"])):
        run = tmp_path / name
        assert main(["train", "--data", str(data), "--out", str(run), *TINY, *flags]) == 0
        runs[name] = load_file(str(run / WEIGHTS))
    aux_keys = [k for k in runs["aux"] if "aux_head" in k]
    assert aux_keys and not any("aux_head" in k for k in runs["plain"])
    shared = [k for k in runs["plain"] if "encoder_c" in k]
    assert any(
        not torch.equal(runs["plain"][k], runs["aux"][k]) for k in shared
    )  # the loss reached the encoder
    assert main(["eval", "--run", str(tmp_path / "aux"), "--max-frames", "8"]) == 0
