"""Condition images: the RGB frame with past frames overlaid, or an image drawn from COCO-17 keypoints.

Keypoints are [17, 3] rows (u, v, w) with u, v in [0, 1] (image width / height fractions, origin top left).
For ``pose2d`` w is the visibility (a keypoint with w <= 0 is not drawn); for ``pose3d`` w is the depth,
normalised to [0, 1] (near to far) and drawn as colour, from red (near) through green to blue (far); a NaN
depth means not seen. Drawing is done at 4x resolution and downsampled with antialiasing, so thin limbs
survive at 64x64.

Past frames (the paper's 'time' ablation): the mean of the past frames is laid over the current frame with the
given opacity, image = (1 - opacity) * current + opacity * mean(past).
"""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image, ImageDraw

COCO17_NAMES = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
COCO17_SKELETON = (
    (15, 13),
    (13, 11),
    (16, 14),
    (14, 12),
    (11, 12),
    (5, 11),
    (6, 12),
    (5, 6),
    (5, 7),
    (6, 8),
    (7, 9),
    (8, 10),
    (1, 2),
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
    (3, 5),
    (4, 6),
)
# A distinct colour per limb (left side warm, right side cool) so left and right arms stay distinguishable.
_LIMB_COLOURS = (
    (255, 128, 0),
    (255, 153, 51),
    (0, 128, 255),
    (51, 153, 255),
    (255, 255, 255),
    (255, 102, 0),
    (0, 102, 255),
    (255, 255, 0),
    (255, 51, 51),
    (51, 255, 51),
    (255, 0, 255),
    (0, 255, 255),
    (200, 200, 200),
    (220, 220, 220),
    (220, 220, 220),
    (180, 180, 180),
    (180, 180, 180),
    (160, 160, 160),
    (160, 160, 160),
)
_SUPERSAMPLE = 4


def depth_colour(d: float) -> tuple[int, int, int]:
    """Colour ramp for normalised depth d in [0, 1]: red (near) -> green -> blue (far)."""
    d = float(min(max(d, 0.0), 1.0))
    if d < 0.5:
        a = d / 0.5
        return int(255 * (1 - a)), int(255 * a), 0
    a = (d - 0.5) / 0.5
    return 0, int(255 * (1 - a)), int(255 * a)


def _as_keypoints(kp: np.ndarray | torch.Tensor) -> np.ndarray:
    arr = kp.detach().cpu().numpy() if isinstance(kp, torch.Tensor) else np.asarray(kp)
    arr = arr.astype(np.float64).reshape(-1)
    if arr.size != 17 * 3:
        raise ValueError(f"keypoints must hold 17 x 3 values (COCO-17 u, v, w), got {arr.size}")
    return arr.reshape(17, 3)


def draw_keypoints(
    kp: np.ndarray | torch.Tensor, size: int, kind: str = "pose2d", radius: float = 1.5
) -> torch.Tensor:
    """Draw one COCO-17 skeleton on black; returns float32 [3, size, size] in [0, 1]."""
    if kind not in ("pose2d", "pose3d"):
        raise ValueError(f"kind must be pose2d or pose3d, got {kind!r}")
    pts = _as_keypoints(kp)
    big = size * _SUPERSAMPLE
    img = Image.new("RGB", (big, big))
    draw = ImageDraw.Draw(img)
    uv = pts[:, :2] * big
    w = pts[:, 2]
    finite = np.isfinite(pts).all(axis=1)
    seen = finite & (w > 0) if kind == "pose2d" else finite
    r = max(radius * _SUPERSAMPLE, 1.0)
    for (a, b), colour in zip(COCO17_SKELETON, _LIMB_COLOURS, strict=True):
        if seen[a] and seen[b]:
            col = colour if kind == "pose2d" else depth_colour(0.5 * (w[a] + w[b]))
            draw.line([tuple(uv[a]), tuple(uv[b])], fill=col, width=max(int(round(r)), 1))
    for i in np.flatnonzero(seen):
        col = (255, 255, 255) if kind == "pose2d" else depth_colour(w[i])
        x, y = uv[i]
        draw.ellipse([x - r, y - r, x + r, y + r], fill=col)
    small = img.resize((size, size), Image.Resampling.BOX)
    return torch.from_numpy(np.asarray(small, dtype=np.float32) / 255.0).permute(2, 0, 1).contiguous()


def draw_keypoint_batch(
    kps: np.ndarray | torch.Tensor, size: int, kind: str = "pose2d", radius: float = 1.5
) -> torch.Tensor:
    """[B, 17, 3] or [B, 51] keypoints -> [B, 3, size, size] images."""
    arr = kps.detach().cpu().numpy() if isinstance(kps, torch.Tensor) else np.asarray(kps)
    arr = arr.reshape(arr.shape[0], -1)
    return torch.stack([draw_keypoints(k, size, kind, radius) for k in arr])


def overlay_past_frames(
    image: torch.Tensor, past: torch.Tensor | None, frames: int, opacity: float = 0.5
) -> torch.Tensor:
    """Blend the mean of the last `frames` past images [B, k, 3, H, W] over the images [B, 3, H, W]."""
    if frames <= 0:
        return image
    if past is None:
        raise ValueError(f"the model overlays {frames} past frames but the batch has no 'past_images'")
    if past.ndim != 5 or past.shape[0] != image.shape[0] or past.shape[2:] != image.shape[1:]:
        raise ValueError(
            f"past_images must be [B, k, {', '.join(map(str, image.shape[1:]))}], got {list(past.shape)}"
        )
    if past.shape[1] < frames:
        raise ValueError(f"the model overlays {frames} past frames but 'past_images' holds {past.shape[1]}")
    mean = past[:, -frames:].to(image.dtype).mean(dim=1)
    return (1.0 - opacity) * image + opacity * mean
