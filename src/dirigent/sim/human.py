"""The simulated person's arms: a 6-DOF hinge model per arm (numpy FK) and a small batched numeric IK.

Joint order per arm: shoulder flexion, shoulder abduction, humeral rotation, elbow flexion, wrist flexion,
wrist deviation. Joint zero = arm hanging straight down. Axes are in the person frame (x = the person's
left, -y = forward, z up); the MuJoCo scene (scene.py) uses the same axes and composition order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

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


# Limits (rad) relative to the hanging arm.
LOW = np.array([-0.6, -0.35, -1.3, 0.0, -0.9, -0.35])
HIGH = np.array([2.9, 2.5, 1.3, 2.45, 0.9, 0.35])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of [..., 3] arrays (np.cross's axis handling dominates these small solves)."""
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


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
        """Joint values [N, 6] putting the palm centre at targets [N, 3].

        Damped Gauss-Newton with a pull towards the personal posture q_pref [N, 6]. Without `guides` the four
        proximal joints are solved (the pull resolves the elbow redundancy) and the wrist keeps q_pref's
        values; with guides the elbow and wrist are also pulled towards their guide points and all six joints
        are solved. The search starts at q_init (default: q_pref).
        """
        t = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        pref = np.broadcast_to(np.asarray(q_pref, dtype=np.float64), (len(t), N_ARM)).copy()
        q = pref.copy() if q_init is None else np.array(q_init, dtype=np.float64).reshape(len(t), N_ARM)
        k = 4 if guides is None else N_ARM
        if guides is None:
            q[:, 4:] = pref[:, 4:]
        w = (np.array([0.3, 1.0, 1.0, 0.2, 0.5, 0.5]) * reg)[:k]
        for _ in range(iterations):
            pts, axes = self.fk(q, side)
            S, E, W, P = (pts[:, i] for i in range(4))
            # All joints' columns in one cross product (elementwise the same numbers as one call per joint).
            ax_k = np.stack(axes[:k])
            piv = np.stack([S, S, S, E, W, W][:k])
            J = np.ascontiguousarray(np.moveaxis(_cross(ax_k, P - piv), 0, 2))
            e = t - P
            A = np.einsum("nki,nkj->nij", J, J) + np.diag(w + damping)
            g = np.einsum("nki,nk->ni", J, e) - w * (q[:, :k] - pref[:, :k])
            if guides is not None:
                for point, goal, weight, n_joints in (
                    (E, guides.elbow, guides.elbow_weight, 3),
                    (W, guides.wrist, guides.wrist_weight, 4),
                ):
                    Jp = np.zeros((len(t), 3, k))
                    Jp[:, :, :n_joints] = np.moveaxis(_cross(ax_k[:n_joints], point - piv[:n_joints]), 0, 2)
                    ww = weight**2
                    A = A + ww * np.einsum("nki,nkj->nij", Jp, Jp)
                    g = g + ww * np.einsum("nki,nk->ni", Jp, goal - point)
            dq = np.linalg.solve(A, g[..., None])[..., 0]
            q[:, :k] = np.clip(q[:, :k] + dq, LOW[:k], HIGH[:k])
        if guides is not None:
            # The palm comes first: refine it with the wrist held, pulled towards the guided posture.
            q = self.ik(
                t, side, q, iterations=max(4, iterations // 3), reg=reg * 0.1, damping=damping, q_init=q
            )
        return q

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
        predecessor are solved again from it.
        """
        t = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        n = len(t)
        pref = np.broadcast_to(np.asarray(q_pref, dtype=np.float64), (n, N_ARM))
        keys = np.unique(np.append(np.arange(0, n, max(1, stride)), n - 1))
        g = (lambda sel: None) if guides is None else guides.rows
        prev = self.ik(t[:1], side, pref[:1], iterations=40, guides=g(slice(0, 1)))
        qk = np.zeros((len(keys), N_ARM))
        for j, k in enumerate(keys):
            prev, _ = self._best(t[k], side, pref[k], prev[0], 5, tolerance, g(k))
            qk[j] = prev[0]
        init = np.stack([np.interp(np.arange(n), keys, qk[:, i]) for i in range(N_ARM)], axis=1)
        q = self.ik(t, side, pref, iterations=6, q_init=init, guides=guides)
        err = np.linalg.norm(self.fk(q, side)[0][:, 3] - t, axis=1)
        moving = slice(0, 4) if guides is None else slice(0, N_ARM)
        for k in range(1, n):
            jump = np.abs(q[k, moving] - q[k - 1, moving]).max()
            if err[k] <= tolerance and jump <= max_jump:
                continue
            # First the nearest solution: from the previous frame, pulled towards it (near the shoulder's
            # gimbal, at 90 degrees of abduction, flexion and humeral rotation trade off freely).
            cand = self.ik(t[k : k + 1], side, q[k - 1 : k], 10, reg=1e-2, q_init=q[k - 1 : k], guides=g(k))
            cand_err = float(np.linalg.norm(self.fk(cand, side)[0][0, 3] - t[k]))
            cand_jump = np.abs(cand[0, moving] - q[k - 1, moving]).max()
            # A person does not flip their arm over to get a centimetre closer.
            if cand_jump <= max_jump and cand_err <= max(err[k], tolerance) + 1e-2:
                q[k], err[k] = cand[0], cand_err
                continue
            cand, cand_err = self._best(t[k], side, pref[k], q[k - 1], 12, tolerance, g(k))
            if cand_err <= max(err[k], tolerance):
                q[k], err[k] = cand[0], cand_err
        return q

    def _best(
        self,
        target: np.ndarray,
        side: str,
        pref: np.ndarray,
        prev: np.ndarray,
        iterations: int,
        tolerance: float,
        guides: Guides | None = None,
    ) -> tuple[np.ndarray, float]:
        """Solve one frame from the previous posture; if that gets stuck (e.g. at a joint limit), restart from
        a spread of postures and keep the accurate solution nearest the previous posture."""
        q = self.ik(target[None], side, pref[None], iterations=iterations, q_init=prev[None], guides=guides)
        e = float(np.linalg.norm(self.fk(q, side)[0][0, 3] - target))
        if e <= tolerance:
            return q, e
        inits = np.concatenate([prev[None], pref[None], RESTARTS])
        inits[:, 4:] = pref[4:]
        many = self.ik(
            np.tile(target, (len(inits), 1)),
            side,
            np.tile(pref, (len(inits), 1)),
            iterations=30,
            q_init=inits,
            guides=None if guides is None else guides.rows(np.zeros(len(inits), dtype=int)),
        )
        errs = np.linalg.norm(self.fk(many, side)[0][:, 3] - target, axis=1)
        ok = errs <= max(errs.min() + 1e-3, tolerance)
        dist = np.where(ok, np.abs(many[:, :4] - prev[:4]).max(axis=1), np.inf)
        k = int(np.argmin(dist))
        return many[k : k + 1], float(errs[k])


# Postures to restart a stuck arm IK from: flexion x abduction x humeral rotation, elbow half bent.
RESTARTS = np.array(
    [[f, a, r, 1.0, 0.0, 0.0] for f in (0.2, 1.2) for a in (0.3, 1.5) for r in (-0.8, 0.6)], dtype=np.float64
)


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
