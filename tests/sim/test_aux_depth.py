"""The auxiliary depth loss: its target, that it changes training on simulated recordings, that the mirror
swaps the person's keypoints with the image, and a clear error on data without keypoint depths."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from aux_training import train_with_and_without

from dirigent.data.keypoints import DETECTED_3D_KEY, KEYPOINTS_DEPTH_KEY
from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.models.policy import AUX_DEPTH_SCALE_M
from dirigent.training.augment import Augmenter
from dirigent.training.config import dataset_kwargs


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
    world = torch.arange(51.0).repeat(64, 1)  # [17 x (x, y, z)]: keypoint i holds 3i, 3i + 1, 3i + 2
    batch = {
        "image": torch.rand(64, 3, 8, 8),
        "action": robot.sample(64),
        KEYPOINTS_DEPTH_KEY: depth,
        DETECTED_3D_KEY: world,
    }
    out = Augmenter("none", True, robot, seed=0)(batch, 0)
    flipped = (out["action"] != batch["action"]).any(1)
    assert 0 < int(flipped.sum()) < 64
    assert torch.equal(out[KEYPOINTS_DEPTH_KEY][~flipped], depth[~flipped])
    assert out[KEYPOINTS_DEPTH_KEY][flipped][0, [5, 6, 9, 10]].tolist() == [6.0, 5.0, 10.0, 9.0]
    # a world landmark's x changes sign: the left shoulder (5) is now the right one's (6) mirrored
    assert out[DETECTED_3D_KEY][flipped][0, 15:18].tolist() == [-18.0, 19.0, 20.0]
    assert torch.equal(out[DETECTED_3D_KEY][~flipped], world[~flipped])


def test_aux_depth_changes_training_on_simulated_recordings(tiny_dataset, tmp_path: Path):
    runs = train_with_and_without(tiny_dataset[0], tmp_path, ["--model.aux-depth", "1.0"])
    assert any("aux_head" in k for k in runs["aux"]) and not any("aux_head" in k for k in runs["plain"])
