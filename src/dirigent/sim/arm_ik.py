"""The person's arm IK compiled with numba: one frame at a time, with no per-call numpy overhead.

`human.ArmModel` is the interface and holds the numpy FK (batched, for keypoints and checks); this module is
the solver behind `ArmModel.ik` and `ArmModel.track`. The IK's unit of work is a single frame (a warm-started
sequence, restarts from a spread of postures, a continuity fix-up), so numpy spent ~0.3 ms of call overhead
per Gauss-Newton iteration on 6 x 6 systems (benchmarks/sim_fps.py: 6 of 21 ms per frame, Zen 3); compiled,
an iteration costs about a microsecond. The steps are those of the numpy solver this replaced (simulator 3):
the floors of `sim difficulty` were measured before and after (benchmarks/sim_floors.py).

Geometry of one arm (`geometry`): rest [4, 3] (shoulder, elbow, wrist, palm at joint zero), axes [6, 3],
K and KK [6, 3, 3] (each hinge's cross-product matrix and its square, for Rodrigues).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Limits (rad) relative to the hanging arm.
LOW = np.array([-0.6, -0.35, -1.3, 0.0, -0.9, -0.35])
HIGH = np.array([2.9, 2.5, 1.3, 2.45, 0.9, 0.35])
POSTURE_WEIGHT = np.array([0.3, 1.0, 1.0, 0.2, 0.5, 0.5])
"""The pull towards the personal posture per joint (times `reg`)."""
PIVOT = np.array([0, 0, 0, 1, 2, 2])
"""The point each hinge turns about: shoulder (0), elbow (1), wrist (2)."""
# Postures to restart a stuck arm IK from: flexion x abduction x humeral rotation, elbow half bent.
RESTARTS = np.array(
    [[f, a, r, 1.0, 0.0, 0.0] for f in (0.2, 1.2) for a in (0.3, 1.5) for r in (-0.8, 0.6)], dtype=np.float64
)


@njit(cache=True)
def _matmul3(a, b, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def _apply(R, v, out):
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]


@njit(cache=True)
def fk1(q, rest, axes, K, KK, pts, wax):
    """One frame's FK: pts [4, 3] (shoulder, elbow, wrist, palm) and the hinges' world axes wax [6, 3]."""
    R = np.empty((6, 3, 3))
    for j in range(6):
        s, c = np.sin(q[j]), 1.0 - np.cos(q[j])
        for a in range(3):
            for b in range(3):
                R[j, a, b] = (1.0 if a == b else 0.0) + s * K[j, a, b] + c * KK[j, a, b]
    chain = np.empty((6, 3, 3))  # Ra, Rb, Ru, Rf, Rw, Rh
    chain[0] = R[0]
    for j in range(1, 6):
        _matmul3(chain[j - 1], R[j], chain[j])
    v = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        pts[0, i] = rest[0, i]
        v[i] = rest[1, i] - rest[0, i]
    _apply(chain[2], v, w)
    for i in range(3):
        pts[1, i] = rest[0, i] + w[i]
        v[i] = rest[2, i] - rest[1, i]
    _apply(chain[3], v, w)
    for i in range(3):
        pts[2, i] = pts[1, i] + w[i]
        v[i] = rest[3, i] - rest[2, i]
    _apply(chain[5], v, w)
    for i in range(3):
        pts[3, i] = pts[2, i] + w[i]
        wax[0, i] = axes[0, i]
    for j in range(1, 6):
        _apply(chain[j - 1], axes[j], wax[j])


@njit(cache=True)
def _column(axis, point, pivot, out, j):
    """out[:, j] = axis x (point - pivot)."""
    dx, dy, dz = point[0] - pivot[0], point[1] - pivot[1], point[2] - pivot[2]
    out[0, j] = axis[1] * dz - axis[2] * dy
    out[1, j] = axis[2] * dx - axis[0] * dz
    out[2, j] = axis[0] * dy - axis[1] * dx


@njit(cache=True)
def _add_normal(A, g, J, e, k, weight):
    """A += weight J^T J, g += weight J^T e over the first k columns."""
    for a in range(k):
        for b in range(k):
            A[a, b] += weight * (J[0, a] * J[0, b] + J[1, a] * J[1, b] + J[2, a] * J[2, b])
        g[a] += weight * (J[0, a] * e[0] + J[1, a] * e[1] + J[2, a] * e[2])


@njit(cache=True)
def _guide(A, g, Jp, e, wax, pts, point, goal, weight, n, k):
    """The pull of the elbow (point 1, moved by 3 joints) or the wrist (2, by 4) towards its guide point."""
    Jp[:, :] = 0.0
    for j in range(n):
        _column(wax[j], pts[point], pts[PIVOT[j]], Jp, j)
    for i in range(3):
        e[i] = goal[i] - pts[point, i]
    _add_normal(A, g, Jp, e, k, weight * weight)


@njit(cache=True)
def _solve_spd(A, g, k, out):
    """Solve A x = g (A symmetric positive definite, k x k) by Cholesky."""
    L = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = A[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    y = np.empty(k)
    for i in range(k):
        s = g[i]
        for m in range(i):
            s -= L[i, m] * y[m]
        y[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, k):
            s -= L[m, i] * out[m]
        out[i] = s / L[i, i]


@njit(cache=True)
def _gauss_newton(t, pref, q, guided, elbow, wrist, ew, ww, iterations, reg, damping, rest, axes, K, KK):
    """Damped Gauss-Newton on q [6] in place (see ArmModel.ik): 4 joints without guides, 6 with."""
    k = 6 if guided else 4
    if not guided:
        q[4:] = pref[4:]
    pts = np.empty((4, 3))
    wax = np.empty((6, 3))
    J = np.empty((3, 6))
    Jp = np.zeros((3, 6))
    A = np.empty((k, k))
    g = np.empty(k)
    dq = np.empty(k)
    e = np.empty(3)
    for _ in range(iterations):
        fk1(q, rest, axes, K, KK, pts, wax)
        for j in range(k):
            _column(wax[j], pts[3], pts[PIVOT[j]], J, j)
        A[:, :] = 0.0
        for a in range(k):
            A[a, a] = POSTURE_WEIGHT[a] * reg + damping
            g[a] = -POSTURE_WEIGHT[a] * reg * (q[a] - pref[a])
        for i in range(3):
            e[i] = t[i] - pts[3, i]
        _add_normal(A, g, J, e, k, 1.0)
        if guided:
            _guide(A, g, Jp, e, wax, pts, 1, elbow, ew, 3, k)
            _guide(A, g, Jp, e, wax, pts, 2, wrist, ww, 4, k)
        _solve_spd(A, g, k, dq)
        for a in range(k):
            q[a] = min(max(q[a] + dq[a], LOW[a]), HIGH[a])


@njit(cache=True)
def solve1(t, pref, q0, guided, elbow, wrist, ew, ww, iterations, reg, damping, rest, axes, K, KK):
    """One frame's IK from q0 (a copy is returned); with guides the palm is then refined, wrist held."""
    q = q0.copy()
    _gauss_newton(t, pref, q, guided, elbow, wrist, ew, ww, iterations, reg, damping, rest, axes, K, KK)
    if guided:
        held = q.copy()
        _gauss_newton(
            t,
            held,
            q,
            False,
            elbow,
            wrist,
            ew,
            ww,
            max(4, iterations // 3),
            reg * 0.1,
            damping,
            rest,
            axes,
            K,
            KK,
        )
    return q


@njit(cache=True)
def solve(T, PREF, Q0, guided, EL, WR, ew, ww, iterations, reg, damping, rest, axes, K, KK):
    """solve1 for every row of T [N, 3] (PREF, Q0 [N, 6]; EL, WR [N, 3] guide points when guided)."""
    out = np.empty_like(Q0)
    for n in range(T.shape[0]):
        r = n if guided else 0
        out[n] = solve1(
            T[n], PREF[n], Q0[n], guided, EL[r], WR[r], ew, ww, iterations, reg, damping, rest, axes, K, KK
        )
    return out


@njit(cache=True)
def palm_error(q, t, rest, axes, K, KK):
    pts = np.empty((4, 3))
    wax = np.empty((6, 3))
    fk1(q, rest, axes, K, KK, pts, wax)
    return np.sqrt((pts[3, 0] - t[0]) ** 2 + (pts[3, 1] - t[1]) ** 2 + (pts[3, 2] - t[2]) ** 2)


@njit(cache=True)
def best1(t, pref, prev, iterations, tolerance, guided, elbow, wrist, ew, ww, rest, axes, K, KK):
    """Solve one frame from the previous posture; if that gets stuck (e.g. at a joint limit), restart from a
    spread of postures and keep the accurate solution nearest the previous posture. -> (q, palm error)"""
    q = solve1(t, pref, prev, guided, elbow, wrist, ew, ww, iterations, 3e-4, 1e-4, rest, axes, K, KK)
    err = palm_error(q, t, rest, axes, K, KK)
    if err <= tolerance:
        return q, err
    m = 2 + RESTARTS.shape[0]
    many = np.empty((m, 6))
    errs = np.empty(m)
    for i in range(m):
        init = prev.copy() if i == 0 else (pref.copy() if i == 1 else RESTARTS[i - 2].copy())
        init[4:] = pref[4:]
        many[i] = solve1(t, pref, init, guided, elbow, wrist, ew, ww, 30, 3e-4, 1e-4, rest, axes, K, KK)
        errs[i] = palm_error(many[i], t, rest, axes, K, KK)
    ok = max(errs.min() + 1e-3, tolerance)
    best, best_dist = 0, np.inf
    for i in range(m):
        if errs[i] <= ok:
            d = np.abs(many[i, :4] - prev[:4]).max()
            if d < best_dist:
                best, best_dist = i, d
    return many[best].copy(), errs[best]


@njit(cache=True)
def track(T, PREF, guided, EL, WR, ew, ww, stride, max_jump, tolerance, rest, axes, K, KK):
    """ArmModel.track for T [n, 3], PREF [n, 6] (and guide points EL, WR [n, 3] when guided)."""
    n = T.shape[0]
    moving = 6 if guided else 4
    step = max(1, stride)
    n_keys = (n - 1) // step + 1
    last = (n_keys - 1) * step
    keys = np.empty(n_keys + (1 if last != n - 1 else 0), dtype=np.int64)
    for j in range(n_keys):
        keys[j] = j * step
    keys[-1] = n - 1 if last != n - 1 else keys[-1]
    prev = solve1(T[0], PREF[0], PREF[0], guided, EL[0], WR[0], ew, ww, 40, 3e-4, 1e-4, rest, axes, K, KK)
    qk = np.empty((keys.shape[0], 6))
    for j in range(keys.shape[0]):
        k = keys[j]
        r = k if guided else 0
        prev, _ = best1(T[k], PREF[k], prev, 5, tolerance, guided, EL[r], WR[r], ew, ww, rest, axes, K, KK)
        qk[j] = prev
    frames = np.arange(n).astype(np.float64)
    init = np.empty((n, 6))
    for i in range(6):
        init[:, i] = np.interp(frames, keys.astype(np.float64), qk[:, i])
    q = solve(T, PREF, init, guided, EL, WR, ew, ww, 6, 3e-4, 1e-4, rest, axes, K, KK)
    err = np.empty(n)
    for k in range(n):
        err[k] = palm_error(q[k], T[k], rest, axes, K, KK)
    for k in range(1, n):
        jump = np.abs(q[k, :moving] - q[k - 1, :moving]).max()
        if err[k] <= tolerance and jump <= max_jump:
            continue
        r = k if guided else 0
        # First the nearest solution: from the previous frame, pulled towards it (near the shoulder's gimbal,
        # at 90 degrees of abduction, flexion and humeral rotation trade off freely).
        cand = solve1(
            T[k], q[k - 1], q[k - 1], guided, EL[r], WR[r], ew, ww, 10, 1e-2, 1e-4, rest, axes, K, KK
        )
        cand_err = palm_error(cand, T[k], rest, axes, K, KK)
        cand_jump = np.abs(cand[:moving] - q[k - 1, :moving]).max()
        # A person does not flip their arm over to get a centimetre closer.
        if cand_jump <= max_jump and cand_err <= max(err[k], tolerance) + 1e-2:
            q[k], err[k] = cand, cand_err
            continue
        cand, cand_err = best1(
            T[k], PREF[k], q[k - 1], 12, tolerance, guided, EL[r], WR[r], ew, ww, rest, axes, K, KK
        )
        if cand_err <= max(err[k], tolerance):
            q[k], err[k] = cand, cand_err
    return q


def warm_up() -> None:
    """Compile `track` (or load it from numba's cache) for the argument types `ArmModel.track` passes: done
    once before `sim record` starts worker processes, so that they load it instead of each compiling it
    (about 45 s on a 2-core Zen 3, once per install)."""
    z = np.zeros((2, 3))
    geometry = (np.eye(4, 3), np.eye(3)[[0, 1, 2, 0, 1, 0]].copy(), np.zeros((6, 3, 3)), np.zeros((6, 3, 3)))
    for guided in (False, True):
        track(z, np.zeros((2, 6)), guided, z, z, 0.3, 0.3, 4, 0.3, 5e-3, *geometry)
