"""Condition images: keypoint drawings (2D, depth-coloured 3D) and the past-frame overlay."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dirigent.models.conditions import depth_colour, draw_keypoint_batch, draw_keypoints, overlay_past_frames


def _pose(depth: float = 0.5, visible: float = 1.0) -> np.ndarray:
    kp = np.zeros((17, 3))
    kp[:, 0] = np.linspace(0.2, 0.8, 17)
    kp[:, 1] = 0.5
    kp[:, 2] = depth if visible else 0.0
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
    near = draw_keypoints(_pose(depth=0.0), 32, "pose3d")
    far = draw_keypoints(_pose(depth=1.0), 32, "pose3d")
    assert near[0].sum() > 0 and near[2].sum() == 0  # red
    assert far[2].sum() > 0 and far[0].sum() == 0  # blue
    assert depth_colour(0.5) == (0, 255, 0)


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
