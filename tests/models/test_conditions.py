"""Condition images: keypoint drawings (2D, depth-coloured 3D) and the past-frame overlay."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dirigent.models.conditions import (
    DEPTH_FAR_M,
    DEPTH_NEAR_M,
    depth_colour,
    draw_keypoint_batch,
    draw_keypoints,
    normalise_depth,
    overlay_past_frames,
)


def _pose(visible: bool = True) -> np.ndarray:
    kp = np.zeros((17, 3))
    kp[:, 0] = np.linspace(0.2, 0.8, 17)
    kp[:, 1] = 0.5
    kp[:, 2] = 2.0 if visible else 0.0
    return kp


def test_pose2d_draws_visible_keypoints_only():
    kp = _pose()
    img = draw_keypoints(kp, 32, "pose2d")
    assert img.shape == (3, 32, 32) and img.dtype == torch.float32 and img.min() >= 0 and img.max() <= 1
    assert img[:, 16, :].sum() > 0 and img[:, 2, :].sum() == 0  # drawn along v = 0.5 only
    hidden = kp.copy()
    hidden[:, 2] = 0
    assert draw_keypoints(hidden, 32, "pose2d").sum() == 0
    # A single visible wrist lights up exactly around its position.
    one = hidden.copy()
    one[9] = (0.25, 0.75, 1.0)
    img = draw_keypoints(one, 32, "pose2d")
    ys, xs = torch.nonzero(img.sum(0), as_tuple=True)
    assert abs(xs.float().mean().item() - 8) <= 1 and abs(ys.float().mean().item() - 24) <= 1


def test_pose3d_colours_by_depth():
    near = draw_keypoints(_pose(), 32, "pose3d", depth=np.full(17, DEPTH_NEAR_M))
    far = draw_keypoints(_pose(), 32, "pose3d", depth=np.full(17, DEPTH_FAR_M + 1.0))  # clipped to blue
    assert near[0].sum() > 0 and near[2].sum() == 0  # red
    assert far[2].sum() > 0 and far[0].sum() == 0  # blue
    assert depth_colour(0.5) == (0, 255, 0)
    assert np.allclose(
        normalise_depth(np.array([0.5, DEPTH_NEAR_M, 1.75, DEPTH_FAR_M, 9.0])), [0, 0, 0.5, 1, 1]
    )


def test_pose3d_changes_with_depth_alone():
    kp = _pose()
    a = draw_keypoints(kp, 32, "pose3d", depth=np.full(17, 1.5))
    b = draw_keypoints(kp, 32, "pose3d", depth=np.full(17, 2.0))
    assert not torch.allclose(a, b)
    assert torch.equal(a.sum(0) > 0, b.sum(0) > 0)  # same shape, other colours
    # Each keypoint's own depth matters, not just a global one.
    ramp = draw_keypoints(kp, 32, "pose3d", depth=np.linspace(1.0, 2.5, 17))
    assert ramp[0, :, :10].sum() > ramp[0, :, 22:].sum() and ramp[2, :, 22:].sum() > ramp[2, :, :10].sum()
    # pose2d ignores the depth.
    assert torch.equal(
        draw_keypoints(kp, 32, "pose2d", depth=np.full(17, 1.5)), draw_keypoints(kp, 32, "pose2d")
    )
    batch = draw_keypoint_batch(np.stack([kp, kp]), 32, "pose3d", depths=np.stack([np.full(17, 1.5)] * 2))
    assert torch.equal(batch[0], a) and torch.equal(batch[1], a)


def test_pose3d_skips_invisible_keypoints_and_needs_depth():
    depth = np.full(17, 1.5)
    assert draw_keypoints(_pose(visible=False), 32, "pose3d", depth=depth).sum() == 0
    one = _pose(visible=False)
    one[9] = (0.25, 0.75, 2.0)
    img = draw_keypoints(one, 32, "pose3d", depth=depth)
    ys, xs = torch.nonzero(img.sum(0), as_tuple=True)
    assert abs(xs.float().mean().item() - 8) <= 1 and abs(ys.float().mean().item() - 24) <= 1
    nan_depth = depth.copy()
    nan_depth[9] = np.nan
    assert draw_keypoints(one, 32, "pose3d", depth=nan_depth).sum() == 0
    with pytest.raises(ValueError, match="human_keypoints_depth"):
        draw_keypoints(_pose(), 32, "pose3d")
    with pytest.raises(ValueError, match="17 values"):
        draw_keypoints(_pose(), 32, "pose3d", depth=np.ones(5))
    with pytest.raises(ValueError, match=r"\[B, 17\]"):
        draw_keypoint_batch(np.stack([_pose()] * 2), 32, "pose3d", depths=np.ones((3, 17)))


def test_keypoint_batch_and_bad_input():
    batch = draw_keypoint_batch(torch.rand(3, 51), 16)
    assert batch.shape == (3, 3, 16, 16)
    with pytest.raises(ValueError, match="17 x 3"):
        draw_keypoints(np.zeros((10, 3)), 16)


def test_past_frames_overlay_at_opacity():
    cur = torch.zeros(2, 3, 4, 4)
    past = torch.stack([torch.full((2, 3, 4, 4), v) for v in (0.9, 0.2, 0.4)], dim=1)
    out = overlay_past_frames(cur, past, frames=2, opacity=0.5)
    assert torch.allclose(out, torch.full_like(cur, 0.5 * 0.3))  # mean of the last two past frames
    assert overlay_past_frames(cur, None, frames=0) is cur
    with pytest.raises(ValueError, match="holds 3"):
        overlay_past_frames(cur, past, frames=5)
