"""Condition images: the RGB frame with past frames overlaid, or an image drawn from COCO-17 keypoints.

Keypoints are [17, 3] rows (u, v, visibility) with u, v in [0, 1] (image width / height fractions, origin
top left), as stored in ``observation.human_keypoints``; a keypoint with visibility <= 0 (or a non-finite
value) is not drawn, for both pose conditions. ``pose2d`` draws the skeleton with a fixed colour per limb.
``pose3d`` also takes each keypoint's depth along the camera's optical axis in metres
(``observation.human_keypoints_depth``, [17]), normalised to [0, 1] over the fixed range DEPTH_NEAR_M ..
DEPTH_FAR_M (1.0 - 2.5 m, clipped outside it) and drawn as colour, from red (near) through green to blue
(far); a bone takes the mean depth of its two ends. Drawing is done at 4x resolution and downsampled with
antialiasing, so thin limbs survive at 64x64.

Past frames (the paper's 'time' ablation): the mean of the past frames is laid over the current frame with the
given opacity, image = (1 - opacity) * current + opacity * mean(past).
"""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image, ImageDraw

from dirigent.data.keypoints import COCO17_SKELETON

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
# The simulated people's keypoints lie 1.3-2.1 m from the eye camera (10 participants, all keypoints); the
# range leaves room for arms reaching towards the robot and for people standing a little farther away.
DEPTH_NEAR_M = 1.0
DEPTH_FAR_M = 2.5


def depth_colour(d: float) -> tuple[int, int, int]:
    """Colour ramp for normalised depth d in [0, 1]: red (near) -> green -> blue (far)."""
    d = float(min(max(d, 0.0), 1.0))
    if d < 0.5:
        a = d / 0.5
        return int(255 * (1 - a)), int(255 * a), 0
    a = (d - 0.5) / 0.5
    return 0, int(255 * (1 - a)), int(255 * a)


def normalise_depth(depth_m: np.ndarray | torch.Tensor) -> np.ndarray:
    """Depth in metres -> [0, 1] over DEPTH_NEAR_M .. DEPTH_FAR_M (clipped; NaN stays NaN)."""
    arr = depth_m.detach().cpu().numpy() if isinstance(depth_m, torch.Tensor) else np.asarray(depth_m)
    d = (arr.astype(np.float64) - DEPTH_NEAR_M) / (DEPTH_FAR_M - DEPTH_NEAR_M)
    return np.clip(d, 0.0, 1.0)


def _as_array(x: np.ndarray | torch.Tensor) -> np.ndarray:
    arr = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
    return arr.astype(np.float64)


def _as_keypoints(kp: np.ndarray | torch.Tensor) -> np.ndarray:
    arr = _as_array(kp).reshape(-1)
    if arr.size != 17 * 3:
        raise ValueError(f"keypoints must hold 17 x 3 values (COCO-17 u, v, visibility), got {arr.size}")
    return arr.reshape(17, 3)


def _as_depth(depth: np.ndarray | torch.Tensor | None, kind: str) -> np.ndarray | None:
    if kind != "pose3d":
        return None
    if depth is None:
        raise ValueError(
            "pose3d needs each keypoint's depth (metres, [17]: observation.human_keypoints_depth)"
        )
    arr = _as_array(depth).reshape(-1)
    if arr.size != 17:
        raise ValueError(f"keypoint depth must hold 17 values (metres), got {arr.size}")
    return arr


def draw_keypoints(
    kp: np.ndarray | torch.Tensor,
    size: int,
    kind: str = "pose2d",
    radius: float = 1.5,
    depth: np.ndarray | torch.Tensor | None = None,
) -> torch.Tensor:
    """Draw one COCO-17 skeleton on black; returns float32 [3, size, size] in [0, 1].

    kp: [17, 3] or [51] (u, v, visibility). depth: [17] metres along the optical axis, needed for pose3d
    (ignored for pose2d).
    """
    if kind not in ("pose2d", "pose3d"):
        raise ValueError(f"kind must be pose2d or pose3d, got {kind!r}")
    pts = _as_keypoints(kp)
    z = _as_depth(depth, kind)
    big = size * _SUPERSAMPLE
    img = Image.new("RGB", (big, big))
    draw = ImageDraw.Draw(img)
    uv = pts[:, :2] * big
    seen = np.isfinite(pts).all(axis=1) & (pts[:, 2] > 0)
    if z is not None:
        seen &= np.isfinite(z)
        d = normalise_depth(np.where(np.isfinite(z), z, DEPTH_NEAR_M))
    r = max(radius * _SUPERSAMPLE, 1.0)
    for (a, b), colour in zip(COCO17_SKELETON, _LIMB_COLOURS, strict=True):
        if seen[a] and seen[b]:
            col = colour if z is None else depth_colour(0.5 * (d[a] + d[b]))
            draw.line([tuple(uv[a]), tuple(uv[b])], fill=col, width=max(int(round(r)), 1))
    for i in np.flatnonzero(seen):
        col = (255, 255, 255) if z is None else depth_colour(d[i])
        x, y = uv[i]
        draw.ellipse([x - r, y - r, x + r, y + r], fill=col)
    small = img.resize((size, size), Image.Resampling.BOX)
    return torch.from_numpy(np.asarray(small, dtype=np.float32) / 255.0).permute(2, 0, 1).contiguous()


def draw_keypoint_batch(
    kps: np.ndarray | torch.Tensor,
    size: int,
    kind: str = "pose2d",
    radius: float = 1.5,
    depths: np.ndarray | torch.Tensor | None = None,
) -> torch.Tensor:
    """[B, 17, 3] or [B, 51] keypoints (+ [B, 17] depths, metres, for pose3d) -> [B, 3, size, size]."""
    arr = _as_array(kps)
    arr = arr.reshape(arr.shape[0], -1)
    z = None if depths is None or kind != "pose3d" else _as_array(depths)
    if z is None:  # pose3d without depths fails in draw_keypoints with a message naming the feature
        return torch.stack([draw_keypoints(k, size, kind, radius) for k in arr])
    if z.size != 17 * len(arr):
        raise ValueError(f"keypoint depths must be [B, 17] for {len(arr)} keypoint rows, got {list(z.shape)}")
    z = z.reshape(len(arr), 17)
    return torch.stack([draw_keypoints(k, size, kind, radius, dk) for k, dk in zip(arr, z, strict=True)])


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
