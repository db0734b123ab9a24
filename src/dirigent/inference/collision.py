"""`SelfCollision`: NICOL's arms, torso and head as capsules on the differentiable FK; a command is free when
no checked pair of capsules comes closer than `margin`.

Capsules run between link origins of the project's URDF (so they move with the FK), with radii that cover
the links' collision boxes of the reference URDF plus a little: the torso column and the head are fixed, each
arm has upper arm, elbow, forearm and hand capsules. Checked pairs: every left-arm capsule against every
right-arm capsule, and each arm's elbow, forearm and hand against the torso and the head (an upper arm always
touches the shoulder it hangs from). `first_free` finds, on the straight path from a free command to a new
one, the farthest point that is still free: what `SafeCommand` sends instead of a colliding command.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

# name -> (start, end, radius m); a start/end is a link name or a fixed point in the base frame.
Point = str | tuple[float, float, float]
CAPSULES: dict[str, dict[str, tuple[Point, Point, float]]] = {
    "nicol": {
        "torso": ((-0.02, 0.0, 0.80), (-0.02, 0.0, 1.20), 0.07),
        "head": ("neck_link", "face_link", 0.10),
        **{
            f"{s}_{part}": spec
            for s in ("l", "r")
            for part, spec in {
                "upper_arm": (f"{s}_link3", f"{s}_link4", 0.05),
                "elbow": (f"{s}_link4", f"{s}_link6", 0.045),
                "forearm": (f"{s}_link6", f"{s}_palm", 0.045),
                "hand": (f"{s}_palm", f"{s}_Mtip", 0.045),
                "thumb": (f"{s}_palm", f"{s}_Ttip", 0.03),
            }.items()
        },
    }
}
DISTAL = ("elbow", "forearm", "hand", "thumb")


def _pairs(names: list[str]) -> list[tuple[int, int]]:
    idx = {n: i for i, n in enumerate(names)}
    left = [n for n in names if n.startswith("l_")]
    right = [n for n in names if n.startswith("r_")]
    pairs = [(idx[a], idx[b]) for a in left for b in right]
    for arm in (left, right):
        for n in arm:
            if n.split("_", 1)[1] in DISTAL:
                pairs += [(idx[n], idx[body]) for body in ("torso", "head") if body in idx]
    return pairs


def segment_distance(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """Closest distance between segments p1-q1 and p2-q2 ([..., 3] each) -> [...] (Ericson, RTCD 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    eps = 1e-12
    denom = a * e - b * b
    s = torch.where(denom > eps, ((b * f - c * e) / denom.clamp_min(eps)).clamp(0, 1), torch.zeros_like(a))
    t = (b * s + f) / e.clamp_min(eps)
    s = torch.where(
        t < 0,
        (-c / a.clamp_min(eps)).clamp(0, 1),
        torch.where(t > 1, ((b - c) / a.clamp_min(eps)).clamp(0, 1), s),
    )
    t = t.clamp(0, 1)
    s = torch.where(a <= eps, torch.zeros_like(s), s)
    t = torch.where(e <= eps, torch.zeros_like(t), t)
    return (p1 + d1 * s[..., None] - p2 - d2 * t[..., None]).norm(dim=-1)


@dataclasses.dataclass
class CollisionReport:
    free: np.ndarray
    """[N] bool"""
    clearance: np.ndarray
    """[N] metres: the smallest capsule-surface gap over the checked pairs (negative: overlap)."""
    closest: list[str]
    """[N] the pair with that gap, "a|b"."""


class SelfCollision:
    """See the module docstring. `margin`: the clearance (m) a free command keeps between capsule surfaces."""

    def __init__(self, robot: Any, margin: float = 0.01) -> None:
        if robot.name not in CAPSULES:
            raise ValueError(f"no self-collision model for robot {robot.name!r} (have {sorted(CAPSULES)})")
        self.robot = robot
        self.margin = float(margin)
        spec = CAPSULES[robot.name]
        self.names = list(spec)
        links = sorted({p for a, b, _ in spec.values() for p in (a, b) if isinstance(p, str)})
        self.links = links
        self.radius = torch.tensor([r for _, _, r in spec.values()], dtype=torch.float32)
        self._ends = [(a, b) for a, b, _ in spec.values()]
        pairs = _pairs(self.names)
        self.pairs = torch.tensor(pairs, dtype=torch.long)
        self.pair_names = [f"{self.names[i]}|{self.names[j]}" for i, j in pairs]
        self.home = self._home()

    def _points(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        poses = self.robot.link_poses(q, self.links)
        n = q.shape[0]

        def point(p: Point) -> torch.Tensor:
            if isinstance(p, str):
                return poses[p][..., :3, 3].float()
            return torch.tensor(p, dtype=torch.float32).expand(n, 3)

        starts = torch.stack([point(a) for a, _ in self._ends], dim=1)
        ends = torch.stack([point(b) for _, b in self._ends], dim=1)
        return starts, ends  # [N, C, 3]

    @torch.no_grad()
    def check(self, q: np.ndarray | torch.Tensor) -> CollisionReport:
        """Commands [N, n] (or [n]) -> which are free, their clearance and closest pair."""
        qt = torch.from_numpy(np.array(q, dtype=np.float32)).reshape(-1, len(self.robot.action_names))
        starts, ends = self._points(qt)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        dist = segment_distance(starts[:, i], ends[:, i], starts[:, j], ends[:, j])  # [N, P]
        gap = dist - self.radius[i] - self.radius[j]
        clearance, which = gap.min(dim=1)
        return CollisionReport(
            free=(clearance >= self.margin).numpy(),
            clearance=clearance.numpy(),
            closest=[self.pair_names[k] for k in which.tolist()],
        )

    def free(self, q: np.ndarray | torch.Tensor) -> bool | np.ndarray:
        out = self.check(q).free
        return bool(out[0]) if np.asarray(q).ndim == 1 else out

    def _home(self) -> np.ndarray:
        """A free command to start paths from when there is no last command: the middle of the limits."""
        home = self.robot.mid_configuration().reshape(-1).float().numpy()
        if not self.check(home).free[0]:
            raise ValueError(f"{self.robot.name}: the middle of the joint limits collides; fix CAPSULES")
        return home

    def first_free(
        self, start: np.ndarray, target: np.ndarray, samples: int = 16
    ) -> tuple[np.ndarray, float]:
        """The farthest free point on start -> target before the first colliding sample, and its fraction.

        `start` must be free; returns (start, 0.0) when even the first sample collides."""
        s = np.linspace(0.0, 1.0, samples + 1, dtype=np.float64)[1:]
        path = start[None] + s[:, None] * (target - start)[None]
        free = self.check(path).free
        if free.all():
            return target.astype(np.float32), 1.0
        k = int(np.argmin(free))  # the first colliding sample
        if k == 0:
            return start.astype(np.float32), 0.0
        return path[k - 1].astype(np.float32), float(s[k - 1])
