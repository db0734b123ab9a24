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

from dirigent.robots.capsules import CapsuleChecker, segment_distance
from dirigent.robots.capsules import load as load_model

__all__ = ["CAPSULES", "CollisionReport", "SelfCollision", "collision_model", "segment_distance"]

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


def _pairs(names: list[str]) -> list[tuple[str, str]]:
    left = [n for n in names if n.startswith("l_")]
    right = [n for n in names if n.startswith("r_")]
    pairs = [(a, b) for a in left for b in right]
    for arm in (left, right):
        for n in arm:
            if n.split("_", 1)[1] in DISTAL:
                pairs += [(n, body) for body in ("torso", "head") if body in names]
    return pairs


def builtin_model(robot: Any) -> dict:
    """CAPSULES[robot.name] in the collision.json form: link origins and fixed base points as ends."""
    spec = CAPSULES[robot.name]

    def end(p: Point) -> list:
        return [p, [0.0, 0.0, 0.0]] if isinstance(p, str) else [robot.base_link, list(p)]

    caps = {n: {"a": end(a), "b": end(b), "radius": r} for n, (a, b, r) in spec.items()}
    return {"capsules": caps, "pairs": [list(p) for p in _pairs(list(spec))]}


def collision_model(robot: Any) -> dict | None:
    """The robot's capsule model: built in (NICOL), its spec's `collision` file, or None."""
    if robot.name in CAPSULES:
        return builtin_model(robot)
    path = getattr(getattr(robot, "spec", None), "collision_path", None)
    return None if path is None else load_model(path)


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
        self.robot = robot
        self.margin = float(margin)
        self.model = collision_model(robot)
        if self.model is None:
            raise ValueError(
                f"no self-collision model for robot {robot.name!r}: built in for {sorted(CAPSULES)}; "
                "`dirigent robots import` fits one from a URDF (the spec's `collision` file)"
            )
        self._checker = CapsuleChecker(robot, self.model)
        self.names = self._checker.names
        self.pair_names = self._checker.pair_names
        self.home = self._home()

    @torch.no_grad()
    def check(self, q: np.ndarray | torch.Tensor) -> CollisionReport:
        """Commands [N, n] (or [n]) -> which are free, their clearance and closest pair."""
        qt = torch.from_numpy(np.array(q, dtype=np.float32)).reshape(-1, len(self.robot.action_names))
        gap = self._checker.gaps(qt)  # [N, P]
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
            raise ValueError(
                f"{self.robot.name}: the middle of the joint limits collides; fix its collision model"
            )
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
