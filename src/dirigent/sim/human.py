"""The simulated person's arms: a 6-DOF hinge model per arm (numpy FK) and a small batched numeric IK.

Joint order per arm: shoulder flexion, shoulder abduction, humeral rotation, elbow flexion, wrist flexion,
wrist deviation. Joint zero = arm hanging straight down. Axes are in the person frame (x = the person's
left, -y = forward, z up); the MuJoCo scene (scene.py) uses the same axes and composition order.
"""

from __future__ import annotations

import numpy as np

from .participants import SIDES, Participant

N_ARM = 6
# Limits (rad) relative to the hanging arm.
LOW = np.array([-0.6, -0.35, -1.3, 0.0, -0.9, -0.35])
HIGH = np.array([2.9, 2.5, 1.3, 2.45, 0.9, 0.35])


def side_sign(side: str) -> float:
    """+1 for the person's left arm (at +x), -1 for the right."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return 1.0 if side == "l" else -1.0


def joint_axes(side: str) -> np.ndarray:
    """[6, 3] hinge axes, each in its body's frame at joint zero (which equals the person frame)."""
    s = side_sign(side)
    return np.array([[-1.0, 0, 0], [0, -s, 0], [0, 0, s], [-1.0, 0, 0], [0, s, 0], [-1.0, 0, 0]])


def rotations(angles: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """[N, 3, 3] rotations by `angles` [N] about the fixed unit `axis` [3] (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


class ArmModel:
    """Both arms of one participant, in the person frame."""

    def __init__(self, person: Participant):
        self.person = person
        self.rest = {side: person.joints[i].astype(np.float64) for i, side in enumerate(SIDES)}
        self.axes = {side: joint_axes(side) for side in SIDES}

    def reach(self, side: str) -> float:
        return self.person.reach(side)

    def fk(self, q: np.ndarray, side: str) -> tuple[np.ndarray, list[np.ndarray]]:
        """Joint positions [N, 4, 3] (shoulder, elbow, wrist, palm) for q [N, 6]; also the hinge axes."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, N_ARM)
        S, E0, W0, P0 = self.rest[side]
        ax = self.axes[side]
        R = [rotations(q[:, i], ax[i]) for i in range(N_ARM)]
        Ra = R[0]
        Rb = Ra @ R[1]
        Ru = Rb @ R[2]
        Rf = Ru @ R[3]
        Rh = Rf @ R[4] @ R[5]
        E = S + Ru @ (E0 - S)
        W = E + Rf @ (W0 - E0)
        P = W + Rh @ (P0 - W0)
        n = len(q)
        pts = np.stack([np.broadcast_to(S, (n, 3)), E, W, P], axis=1)
        world_axes = [np.broadcast_to(ax[0], (n, 3)), Ra @ ax[1], Rb @ ax[2], Ru @ ax[3]]
        return pts, world_axes

    def ik(
        self,
        targets: np.ndarray,
        side: str,
        q_pref: np.ndarray,
        iterations: int = 20,
        reg: float = 3e-4,
        damping: float = 1e-4,
    ) -> np.ndarray:
        """Joint values [N, 6] putting the palm centre at targets [N, 3].

        The four proximal joints are solved by damped Gauss-Newton with a pull towards the personal
        posture q_pref [N, 6] (which resolves the elbow redundancy); the wrist keeps q_pref's values.
        """
        t = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        pref = np.broadcast_to(np.asarray(q_pref, dtype=np.float64), (len(t), N_ARM)).copy()
        q = pref.copy()
        w = np.array([0.3, 1.0, 1.0, 0.2]) * reg
        for _ in range(iterations):
            pts, axes = self.fk(q, side)
            P = pts[:, 3]
            pivots = [pts[:, 0], pts[:, 0], pts[:, 0], pts[:, 1]]
            J = np.stack([np.cross(a, P - p) for a, p in zip(axes, pivots, strict=True)], axis=2)  # [N, 3, 4]
            e = t - P
            A = np.einsum("nki,nkj->nij", J, J) + np.diag(w + damping)
            g = np.einsum("nki,nk->ni", J, e) - w * (q[:, :4] - pref[:, :4])
            dq = np.linalg.solve(A, g[..., None])[..., 0]
            q[:, :4] = np.clip(q[:, :4] + dq, LOW[:4], HIGH[:4])
        return q


def reachable(
    targets: np.ndarray, shoulder: np.ndarray, reach: float, forward_min: float = 0.12, fraction: float = 0.96
) -> np.ndarray:
    """Targets pulled inside the arm's reach sphere and in front of the body (-y is forward)."""
    d = targets - shoulder
    d[:, 1] = np.minimum(d[:, 1], -forward_min)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    lim = fraction * reach
    d = np.where(n > lim, d * lim / np.maximum(n, 1e-9), d)
    return shoulder + d
