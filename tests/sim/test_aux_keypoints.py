"""The auxiliary keypoint loss of the spatial read-out: its target follows the image through the mirror and
the shift / scale / rotation, it changes training on simulated recordings, and data without keypoints gets a
clear error."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from aux_training import train_with_and_without

from dirigent.data.keypoints import COCO17, COCO17_ARMS, KEYPOINTS_KEY
from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot
from dirigent.training.augment import Augmenter
from dirigent.training.config import dataset_kwargs

WRISTS = (COCO17.index("left_wrist"), COCO17.index("right_wrist"))


def _policy(**kw) -> DirigentPolicy:
    torch.manual_seed(0)
    cfg = DirigentConfig.preset(
        "tiny", image_size=16, precision="fp32", head="spatial", spatial_keypoints=6, **kw
    )
    return DirigentPolicy(cfg, load_robot("nicol"))


def test_keypoints_follow_the_image_through_mirror_and_affine():
    robot, b, s = load_robot("nicol"), 32, 48
    gen = torch.Generator().manual_seed(0)
    kp = torch.zeros(b, 17, 3)
    kp[..., :2] = 0.3 + 0.4 * torch.rand(b, 17, 2, generator=gen)
    kp[..., 2] = 1.0
    img = torch.zeros(b, 3, s, s)
    for i in range(b):  # a bright 3 x 3 spot at the left wrist only
        cx, cy = (kp[i, WRISTS[0], :2] * s).long().tolist()
        img[i, :, cy - 1 : cy + 2, cx - 1 : cx + 2] = 1.0
    batch = {"image": img, "action": robot.sample(b), KEYPOINTS_KEY: kp.reshape(b, -1)}
    out = Augmenter("standard", True, robot, seed=3)(batch, 0)
    flipped = (out["action"] != batch["action"]).any(1)
    assert 0 < int(flipped.sum()) < b
    moved = out[KEYPOINTS_KEY].reshape(b, 17, 3)
    for i in range(b):
        heat = out["image"][i].sum(0)
        row, col = divmod(int(heat.argmax()), s)
        # the mirrored person's left wrist is the original right one: the spot is now the "right" wrist
        uv = moved[i, WRISTS[1] if flipped[i] else WRISTS[0], :2] * s - 0.5
        assert abs(float(uv[0]) - col) <= 1.5 and abs(float(uv[1]) - row) <= 1.5, (i, uv, col, row)
    assert torch.equal(moved[..., 2], kp[..., 2])  # visibility travels unchanged


def test_target_is_the_arm_keypoints_in_view():
    kp = torch.zeros(2, 17, 3)
    kp[..., :2], kp[..., 2] = 0.75, 1.0
    kp[1, COCO17.index("left_wrist"), 2] = 0.0  # out of view
    target, seen = _policy(aux_keypoints=1.0).aux_keypoint_target({KEYPOINTS_KEY: kp.reshape(2, -1)})
    assert target.shape == (2, len(COCO17_ARMS), 2) and torch.allclose(target, torch.full_like(target, 0.5))
    assert seen.sum() == 11 and seen[1, COCO17_ARMS.index("left_wrist")] == 0
    with pytest.raises(ValueError, match=KEYPOINTS_KEY):
        _policy(aux_keypoints=1.0).aux_keypoint_target({"image": torch.zeros(1)})
    with pytest.raises(ValueError, match="aux_keypoints"):
        DirigentConfig(aux_keypoints=1.0)  # the linear head has no keypoints
    cfg = DirigentConfig.preset("small-spatial", aux_keypoints=1.0)
    assert KEYPOINTS_KEY in dataset_kwargs(cfg, training=True)["extra_keys"]
    assert KEYPOINTS_KEY not in dataset_kwargs(cfg)["extra_keys"]  # eval and inference need no keypoints


def test_aux_keypoints_change_training_on_simulated_recordings(tiny_dataset, tmp_path: Path):
    spatial = ("--model.head", "spatial", "--model.spatial-keypoints", "6")
    train_with_and_without(tiny_dataset[0], tmp_path, ["--model.aux-keypoints", "1.0"], base=spatial)
