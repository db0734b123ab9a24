"""The simulated person's arms: a 6-DOF hinge model per arm (numpy FK) and its numeric IK (`arm_ik`).

Joint order per arm: shoulder flexion, shoulder abduction, humeral rotation, elbow flexion, wrist flexion,
wrist deviation. Joint zero = arm hanging straight down. Axes are in the person frame (x = the person's
left, -y = forward, z up); the MuJoCo scene (scene.py) uses the same axes and composition order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import arm_ik
from .arm_ik import HIGH, LOW  # noqa: F401  (the joint limits, used by callers of this module)
from .participants import SIDES, Participant

N_ARM = 6


@dataclasses.dataclass
class Guides:
    """Where the person wants their elbow and wrist, besides the palm (rows match the palm targets)."""

    elbow: np.ndarray
    """[N, 3] elbow guide points (person frame)."""
    wrist: np.ndarray
    """[N, 3] wrist guide points (person frame)."""
    elbow_weight: float = 0.3
    wrist_weight: float = 0.3

    def rows(self, sel) -> Guides:
        return dataclasses.replace(
            self, elbow=self.elbow[sel].reshape(-1, 3), wrist=self.wrist[sel].reshape(-1, 3)
        )


def side_sign(side: str) -> float:
    """+1 for the person's left arm (at +x), -1 for the right."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return 1.0 if side == "l" else -1.0


def joint_axes(side: str) -> np.ndarray:
    """[6, 3] hinge axes, each in its body's frame at joint zero (which equals the person frame)."""
    s = side_sign(side)
    return np.array([[-1.0, 0, 0], [0, -s, 0], [0, 0, s], [-1.0, 0, 0], [0, s, 0], [-1.0, 0, 0]])


def _skew(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, K @ K) of the cross-product matrix K of `axis` [3]."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return k, k @ k


_EYE3 = np.eye(3)


def rotations(
    angles: np.ndarray, axis: np.ndarray, skew: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """[N, 3, 3] rotations by `angles` [N] about the fixed unit `axis` [3] (Rodrigues); `skew` is
    `_skew(axis)` when the caller has it cached (the IK calls this for tiny N, where setup dominates)."""
    k, kk = _skew(axis) if skew is None else skew
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return _EYE3 + s * k + (1 - c) * kk


def sway_rotations(sway: np.ndarray) -> np.ndarray:
    """[N, 3, 3] the body's lean about the feet for sway [N, 2] (forward about x, sideways about y), in the
    person frame, composed as the scene's two sway hinges are."""
    sway = np.asarray(sway, dtype=np.float64).reshape(-1, 2)
    return rotations(sway[:, 0], np.array([1.0, 0, 0])) @ rotations(sway[:, 1], np.array([0, 1.0, 0]))


class ArmModel:
    """Both arms of one participant, in the person frame."""

    def __init__(self, person: Participant):
        self.person = person
        self.rest = {side: person.joints[i].astype(np.float64) for i, side in enumerate(SIDES)}
        self.axes = {side: joint_axes(side) for side in SIDES}
        # [6, 3, 3] each joint's K and K @ K (Rodrigues), for all six rotations in one expression.
        skews = {side: [_skew(a) for a in self.axes[side]] for side in SIDES}
        self._skews = {
            side: (np.stack([k for k, _ in v]), np.stack([kk for _, kk in v])) for side, v in skews.items()
        }

    def reach(self, side: str) -> float:
        return self.person.reach(side)

    def fk(self, q: np.ndarray, side: str) -> tuple[np.ndarray, list[np.ndarray]]:
        """Joint positions [N, 4, 3] (shoulder, elbow, wrist, palm) for q [N, 6]; also the 6 world axes."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, N_ARM)
        S, E0, W0, P0 = self.rest[side]
        ax = self.axes[side]
        K, KK = self._skews[side]
        # [6, N, 3, 3]: rotations() for every joint at once; R[i] stays a contiguous [N, 3, 3] block.
        qt = q.T[:, :, None, None]
        R = _EYE3 + np.sin(qt) * K[:, None] + (1 - np.cos(qt)) * KK[:, None]
        Ra = R[0]
        Rb = Ra @ R[1]
        Ru = Rb @ R[2]
        Rf = Ru @ R[3]
        Rw = Rf @ R[4]
        Rh = Rw @ R[5]
        E = S + Ru @ (E0 - S)
        W = E + Rf @ (W0 - E0)
        P = W + Rh @ (P0 - W0)
        n = len(q)
        pts = np.stack([np.broadcast_to(S, (n, 3)), E, W, P], axis=1)
        world_axes = [
            np.broadcast_to(ax[0], (n, 3)),
            Ra @ ax[1],
            Rb @ ax[2],
            Ru @ ax[3],
            Rf @ ax[4],
            Rw @ ax[5],
        ]
        return pts, world_axes

    def _geometry(self, side: str) -> tuple[np.ndarray, ...]:
        K, KK = self._skews[side]
        return self.rest[side], self.axes[side], K, KK

    def ik(
        self,
        targets: np.ndarray,
        side: str,
        q_pref: np.ndarray,
        iterations: int = 20,
        reg: float = 3e-4,
        damping: float = 1e-4,
        q_init: np.ndarray | None = None,
        guides: Guides | None = None,
    ) -> np.ndarray:
        """Joint values [N, 6] putting the palm centre at targets [N, 3] (each row solved alone, `arm_ik`).

        Damped Gauss-Newton with a pull towards the personal posture q_pref [N, 6]. Without `guides` the four
        proximal joints are solved (the pull resolves the elbow redundancy) and the wrist keeps q_pref's
        values; with guides the elbow and wrist are also pulled towards their guide points and all six joints
        are solved, and then the palm is refined with the wrist held. The search starts at q_init (default:
        q_pref).
        """
        t = _rows(targets, 3)
        pref = _rows(np.broadcast_to(np.asarray(q_pref, dtype=np.float64), (len(t), N_ARM)), N_ARM)
        q0 = pref if q_init is None else _rows(q_init, N_ARM)
        el, wr, ew, ww = _guide_rows(guides, len(t))
        return arm_ik.solve(
            t, pref, q0, guides is not None, el, wr, ew, ww, int(iterations), float(reg), float(damping),
            *self._geometry(side),
        )  # fmt: skip

    def track(
        self,
        targets: np.ndarray,
        side: str,
        q_pref: np.ndarray,
        stride: int = 4,
        max_jump: float = 0.3,
        tolerance: float = 5e-3,
        guides: Guides | None = None,
    ) -> np.ndarray:
        """`ik` for a time series that stays on one branch of the redundant arm (guides: see `ik`).

        Every `stride`-th frame is solved warm-started from the previous one; all frames then start from
        the interpolation of those. Frames that still miss their target or jump away from their
        predecessor are solved again from it (`arm_ik.track`).
        """
        t = _rows(targets, 3)
        pref = _rows(np.broadcast_to(np.asarray(q_pref, dtype=np.float64), (len(t), N_ARM)), N_ARM)
        el, wr, ew, ww = _guide_rows(guides, len(t))
        return arm_ik.track(
            t, pref, guides is not None, el, wr, ew, ww, int(stride), float(max_jump), float(tolerance),
            *self._geometry(side),
        )  # fmt: skip


def _rows(a: np.ndarray, width: int) -> np.ndarray:
    """A C-contiguous float64 [N, width] copy (the compiled solver gets one array type only)."""
    return np.array(a, dtype=np.float64, order="C").reshape(-1, width)


def _guide_rows(guides: Guides | None, n: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    if guides is None:
        z = np.zeros((1, 3))
        return z, z, 0.0, 0.0
    el, wr = _rows(guides.elbow, 3), _rows(guides.wrist, 3)
    if len(el) != n or len(wr) != n:
        raise ValueError(f"guides: {len(el)} elbow and {len(wr)} wrist points for {n} targets")
    return el, wr, float(guides.elbow_weight), float(guides.wrist_weight)


def reachable(
    targets: np.ndarray,
    shoulder: np.ndarray,
    reach: float,
    forward_min: float = 0.15,
    fraction: float = 0.96,
    near_fraction: float = 0.42,
) -> np.ndarray:
    """Targets moved into the arm's workspace: in front of the body (-y is forward), no farther than
    `fraction` of the reach and no nearer than `near_fraction` (the elbow cannot fold further)."""
    d = np.array(targets, dtype=np.float64) - shoulder
    d[:, 1] = np.minimum(d[:, 1], -forward_min)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    d = d * np.clip(n, near_fraction * reach, fraction * reach) / np.maximum(n, 1e-9)
    return shoulder + d
