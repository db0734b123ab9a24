"""Training-time augmentation of the condition image, and the left-right mirror of a two-armed robot.

`Augmenter(kind, mirror, robot, seed)(batch, step)` changes a training batch in place of the loader:

- ``colour``: per sample, brightness and contrast x U(0.75, 1.25), saturation x U(0.7, 1.3), a lighting tint
  of x U(0.9, 1.1) per channel.
- ``shift``: colour, and the frame shifted by up to 6% of its side and rotated by up to 5 degrees (border
  pixels repeat). The action is unchanged: the person stood a little elsewhere, the robot did not move.
- ``standard``: shift, and scaled by U(0.9, 1.1). A scale change is also what a step towards the camera looks
  like, so it blurs the depth cue of the robot's x axis (benchmarks/learning_curve.py measures the cost).
- ``hue``: standard, and per sample the hue rotated by U(-180, 180) degrees about the grey axis and a
  fifth of the frames turned grey: each simulated person wears one shirt colour, so without it colour alone
  tells a network who it sees (and lets it learn per-person offsets that a new person does not share).
- ``mirror``: with probability 1/2, the image is flipped left-right and the robot's arms swapped with the sign
  of each arm joint that a reflection about the robot's sagittal plane (y -> -y) flips. The signs are found
  by forward kinematics (`mirror_map`), not written down: the reflected end-effector positions must match to
  1e-4 m, otherwise the robot is refused. The camera is NICOL's left eye, 3 cm off the sagittal plane, so a
  flipped frame shows the mirrored person about 6 cm further to the side than a real recording would;
  the per-recording stance varies more than that. Keypoint columns in the batch (the auxiliary losses')
  swap the person's left and right keypoints with the image; image keypoints (u, v) also follow the flip
  and the shift / scale / rotation.

The random draws come from a generator seeded by (seed, step), so a resumed run augments exactly as an
uninterrupted one.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import torch
import torch.nn.functional as F

from dirigent.data.keypoints import (
    COCO17_FLIP,
    DETECTED_3D_KEY,
    DETECTED_KEY,
    KEYPOINTS_DEPTH_KEY,
    KEYPOINTS_KEY,
)

AUGMENT_KINDS = ("none", "colour", "shift", "standard", "hue")
IMAGE_KEYPOINTS = (KEYPOINTS_KEY, DETECTED_KEY)  # [17 * 3] u, v in [0, 1], visibility / score
# (column, values per keypoint, reflection of the first value) of the keypoint columns the mirror changes
MIRRORED_KEYPOINTS = (
    (KEYPOINTS_DEPTH_KEY, 1, None),
    (DETECTED_3D_KEY, 3, 0.0),
    *((key, 3, 1.0) for key in IMAGE_KEYPOINTS),
)


def mirror_map(robot: Any, tol: float = 1e-4) -> tuple[torch.Tensor, torch.Tensor]:
    """(permutation, signs) with `mirrored = q[:, perm] * signs`: the robot's arms swapped and reflected
    about its y = 0 plane. Found by FK over 64 random configurations; raises ValueError when the robot has
    no exact mirror (not two arms of the same length, or no sign pattern reflects the end effectors)."""
    key = (robot.name, tuple(robot.action_names))
    if key in _MIRROR_CACHE:
        return _MIRROR_CACHE[key]
    arms = robot.arms
    if len(arms) != 2:
        raise ValueError(f"mirror: robot {robot.name!r} has {len(arms)} arm(s); the mirror needs two")
    a_joints, b_joints = robot.arm_joint_indices(arms[0]), robot.arm_joint_indices(arms[1])
    a_hand, b_hand = robot.hand_motor_indices(arms[0]), robot.hand_motor_indices(arms[1])
    if len(a_joints) != len(b_joints) or len(a_hand) != len(b_hand):
        raise ValueError(f"mirror: the arms of {robot.name!r} differ in their number of joints")
    n = robot.n_actions
    perm = list(range(n))
    for i, j in zip(a_joints + a_hand, b_joints + b_hand, strict=True):
        perm[i], perm[j] = j, i
    gen = torch.Generator().manual_seed(0)
    q = robot.sample(64, generator=gen)
    with torch.no_grad():
        target = robot.forward_kinematics(q).position.flip(1) * torch.tensor([1.0, -1.0, 1.0])
        best: tuple[float, torch.Tensor] | None = None
        for pattern in itertools.product((1.0, -1.0), repeat=len(a_joints)):
            signs = torch.ones(n)
            for k, s in enumerate(pattern):
                signs[a_joints[k]] = signs[b_joints[k]] = s
            mirrored = q[:, perm] * signs
            err = (robot.forward_kinematics(mirrored).position - target).abs().max().item()
            if best is None or err < best[0]:
                best = (err, signs)
    assert best is not None
    if best[0] > tol:
        raise ValueError(
            f"mirror: no sign pattern of {robot.name!r}'s arm joints reflects its end effectors "
            f"(best {1000 * best[0]:.1f} mm off)"
        )
    low, high = robot.limits
    a, b = low[perm] * best[1], high[perm] * best[1]
    if (a.minimum(b) - low).abs().max() > 1e-6 or (a.maximum(b) - high).abs().max() > 1e-6:
        raise ValueError(f"mirror: the mirrored joint limits of {robot.name!r} are not the other arm's")
    out = (torch.tensor(perm), best[1])
    _MIRROR_CACHE[key] = out
    return out


_MIRROR_CACHE: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}


def mirror_actions(q: torch.Tensor, robot: Any) -> torch.Tensor:
    """Actions [B, n] of the mirrored pose (see `mirror_map`)."""
    perm, signs = mirror_map(robot)
    return q[:, perm.to(q.device)] * signs.to(q.device, q.dtype)


def _mirror_keypoints(
    kp: torch.Tensor, width: int, flip: torch.Tensor, reflect: float | None
) -> torch.Tensor:
    """Per-keypoint values [B, 17 * width] of the mirrored person where `flip` [B] is set: left and right
    swapped, and with `reflect` the first value x -> reflect - x (world landmarks: 0, x negated; image
    keypoints: 1, u -> 1 - u)."""
    b = kp.shape[0]
    per = kp.reshape(b, 17, width)[:, list(COCO17_FLIP)].clone()
    if reflect is not None:
        per[..., 0] = reflect - per[..., 0]
    return torch.where(flip.view(-1, 1).to(kp.device), per.reshape(b, -1), kp)


def _affine_uv(kp: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """Image keypoints [B, 17 * 3] moved with the frame that `theta` [B, 2, 3] resampled: the grid maps an
    output point p to the input point A p + t, so a keypoint k lands at A^-1 (k - t) (coordinates in
    [-1, 1])."""
    b = kp.shape[0]
    per = kp.reshape(b, 17, 3).clone()
    theta = theta.to(per.device, per.dtype)
    k = 2.0 * per[..., :2] - 1.0
    p = torch.linalg.solve(theta[:, :, :2].unsqueeze(1), (k - theta[:, None, :, 2]).unsqueeze(-1)).squeeze(-1)
    per[..., :2] = (p + 1.0) / 2.0
    return per.reshape(b, -1)


def _colour_factors(b: int, gen: torch.Generator) -> list[torch.Tensor]:
    """Saturation, contrast, brightness [B, 1, 1, 1] and tint [B, 3, 1, 1] per sample."""

    def u(lo: float, hi: float, channels: int = 1) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand((b, channels, 1, 1), generator=gen)

    return [u(0.7, 1.3), u(0.75, 1.25), u(0.75, 1.25), u(0.9, 1.1, 3)]


def _colour(img: torch.Tensor, factors: list[torch.Tensor]) -> torch.Tensor:
    """Apply `_colour_factors` to [B, 3, H, W] (or [B, K, 3, H, W]: the same change for all K frames)."""
    sat, con, bri, tint = (
        f.to(img.device).view(f.shape[0], *([1] * (img.ndim - 4)), *f.shape[1:]) for f in factors
    )
    luma = torch.tensor([0.299, 0.587, 0.114], device=img.device).view(3, 1, 1)
    grey = (img * luma).sum(-3, keepdim=True)
    img = grey + (img - grey) * sat
    mean = img.mean(dim=(-3, -2, -1), keepdim=True)
    img = mean + (img - mean) * con
    return (img * bri * tint).clamp(0.0, 1.0)


def _hue_matrices(b: int, gen: torch.Generator, grey_p: float = 0.2) -> torch.Tensor:
    """[B, 3, 3] colour matrices: a rotation by U(-pi, pi) about the grey axis (1, 1, 1) / sqrt(3)
    (Rodrigues), or, with probability `grey_p`, the projection onto it (the luma weights)."""
    angle = math.pi * (2 * torch.rand(b, generator=gen) - 1)
    k = torch.full((3,), 1 / math.sqrt(3.0))
    cross = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    outer = torch.outer(k, k)
    c, s = torch.cos(angle).view(b, 1, 1), torch.sin(angle).view(b, 1, 1)
    rot = c * torch.eye(3) + s * cross + (1 - c) * outer
    grey = torch.tensor([0.299, 0.587, 0.114]).expand(3, 3)
    is_grey = (torch.rand(b, generator=gen) < grey_p).view(b, 1, 1)
    return torch.where(is_grey, grey, rot)


def _apply_hue(img: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """[B, 3, H, W] (or [B, K, 3, H, W]) through per-sample colour matrices [B, 3, 3], clamped to [0, 1]."""
    flat = img.reshape(img.shape[0], -1, 3, *img.shape[-2:])
    out = torch.einsum("bij,bkjhw->bkihw", m, flat)
    return out.reshape(img.shape).clamp(0.0, 1.0)


def _affine(
    imgs: list[torch.Tensor], gen: torch.Generator, scale_range: float
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """The same random similarity transform per sample for every image tensor [B, C, H, W] in `imgs`
    (scale in 1 +- scale_range), and its sampling matrices theta [B, 2, 3]."""
    b = imgs[0].shape[0]
    scale = 1 - scale_range + 2 * scale_range * torch.rand(b, generator=gen)
    angle = math.radians(5.0) * (2 * torch.rand(b, generator=gen) - 1)
    shift = 0.12 * (2 * torch.rand(b, 2, generator=gen) - 1)  # normalised coords span 2: 6% of the side
    cos, sin = torch.cos(angle) / scale, torch.sin(angle) / scale
    theta = torch.stack(
        [torch.stack([cos, -sin, shift[:, 0]], 1), torch.stack([sin, cos, shift[:, 1]], 1)], 1
    )
    out = []
    for img in imgs:
        flat = img.reshape(b, -1, *img.shape[-2:])
        grid = F.affine_grid(theta.to(flat.device, flat.dtype), list(flat.shape), align_corners=False)
        warped = F.grid_sample(flat, grid, mode="bilinear", padding_mode="border", align_corners=False)
        out.append(warped.reshape(img.shape))
    return out, theta


class Augmenter:
    """Augment a training batch ("image" [B, 3, H, W] in [0, 1], optional "past_images", "action")."""

    def __init__(self, kind: str, mirror: bool, robot: Any, seed: int):
        if kind not in AUGMENT_KINDS:
            raise ValueError(f"augment must be one of {list(AUGMENT_KINDS)}, got {kind!r}")
        self.kind, self.mirror, self.robot, self.seed = kind, mirror, robot, seed
        if mirror:
            mirror_map(robot)  # refuse a robot without a mirror before training starts

    @property
    def active(self) -> bool:
        return self.kind != "none" or self.mirror

    def __call__(self, batch: dict[str, Any], step: int) -> dict[str, Any]:
        if not self.active:
            return batch
        gen = torch.Generator().manual_seed((self.seed * 1_000_003 + step) % (2**63))
        out = dict(batch)
        img = torch.as_tensor(batch["image"]).float()
        past = batch.get("past_images")
        past = None if past is None else torch.as_tensor(past).float()
        if self.mirror:  # the draws come from a CPU generator, the work runs where the batch is
            flip = (torch.rand(img.shape[0], generator=gen) < 0.5).to(img.device)
            img = torch.where(flip.view(-1, 1, 1, 1), img.flip(-1), img)
            if past is not None:
                past = torch.where(flip.view(-1, 1, 1, 1, 1), past.flip(-1), past)
            q = torch.as_tensor(batch["action"])
            mirrored = mirror_actions(q.float(), self.robot).to(q.dtype)
            out["action"] = torch.where(flip.view(-1, 1).to(q.device), mirrored, q)
            for key, width, reflect in MIRRORED_KEYPOINTS:
                if key in batch:
                    out[key] = _mirror_keypoints(torch.as_tensor(batch[key]).float(), width, flip, reflect)
        if self.kind != "none":
            factors = _colour_factors(img.shape[0], gen)
            img = _colour(img, factors)
            if past is not None:
                past = _colour(past, factors)
        if self.kind == "hue":
            hue = _hue_matrices(img.shape[0], gen).to(img.device, img.dtype)
            img = _apply_hue(img, hue)
            if past is not None:
                past = _apply_hue(past, hue)
        if self.kind in ("shift", "standard", "hue"):
            scale = 0.0 if self.kind == "shift" else 0.1
            if past is not None:
                (img, past), theta = _affine([img, past], gen, scale)
            else:
                (img,), theta = _affine([img], gen, scale)
            for key in IMAGE_KEYPOINTS:
                if key in out:
                    out[key] = _affine_uv(torch.as_tensor(out[key]).float(), theta)
        out["image"] = img
        if past is not None:
            out["past_images"] = past
        return out
