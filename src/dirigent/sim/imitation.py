"""Human imitation with human error: perception (P_P), mapping onto the body (P_M) and action (P_A).

The person watches the robot's arms and imitates the pose as a whole, mirrored (the robot's right arm is
copied with the person's left, facing each other):
- P_P: the perceived hand position drifts slowly (worst along the viewing axis); the person sees with a
  delay but anticipates the slow, predictable motion by extrapolating the hand's smoothed velocity, so away
  from the robot's reversals the effective lag is short (~0.1 s), and where the robot reverses the person
  overshoots briefly and comes back.
- P_M: the hand's displacement from the centre of the robot's box is scaled to the person's arm with a
  personal factor (+-8 %) and offset (~15 mm); the robot's elbow swivel (where its elbow points around the
  shoulder-wrist line) and its hand direction are mirrored onto the person's arm, with a personal swivel
  offset and slow noise.
- P_A: motor noise and tremor, then the person's own arm IK that places palm, elbow and wrist.
The robot's joint values are never copied: only what a person sees of the robot's arm crosses over.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.signal import lfilter

from .human import N_ARM, ArmModel, Guides, reachable, side_sign, sway_rotations
from .participants import SIDES, Participant


def smooth_noise(
    rng: np.random.Generator, n: int, dt: float, tau: float, sigma: float, dims: int = 1
) -> np.ndarray:
    """[n, dims] smooth Gaussian noise with std `sigma` that varies over about `tau` seconds (dt grid).

    White noise low-passed by a Gaussian kernel: unlike an Ornstein-Uhlenbeck process it has no rough
    frame-to-frame steps, so a slowly drifting error does not become jitter.
    """
    from scipy.ndimage import gaussian_filter1d

    width = max(tau / dt, 1e-3)
    pad = int(4 * width) + 1
    white = rng.normal(0.0, 1.0, (n + 2 * pad, dims))
    out = gaussian_filter1d(white, width, axis=0, mode="wrap")[pad : pad + n]
    # A Gaussian filter of width w scales unit white noise to std (2 w sqrt(pi))^-1/2.
    return out * sigma * np.sqrt(2.0 * width * np.sqrt(np.pi))


@dataclasses.dataclass
class RobotReference:
    """What the mapping needs to know about the robot: shoulders, box centres and arm reach."""

    shoulder: dict[str, np.ndarray]
    """robot arm -> [3] shoulder reference point (base frame)."""
    reach: dict[str, float]
    mirror: dict[str, str]
    """robot arm -> person side (l/r)."""
    centre: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    """robot arm -> [3] centre of its motion box (base frame); the personal scale acts about it."""


@dataclasses.dataclass
class Imitation:
    q: dict[str, np.ndarray]
    """person side -> [F, 6] arm joint angles at the frame times (of the leaning torso: see `sway`)."""
    targets: dict[str, np.ndarray]
    """person side -> [F, 3] palm targets in the upright person frame (after the reach clamp)."""
    lag: np.ndarray
    """[F] perception delay (s) at each frame (before anticipation)."""
    sway: np.ndarray | None = None
    """[F, 2] the body's lean about the feet (rad; forward, sideways) at each frame."""

    def pose(self, k: int) -> dict[str, np.ndarray]:
        """What the renderer needs for frame k: both arms' joint values and the sway."""
        out = {s: v[k] for s, v in self.q.items()}
        if self.sway is not None:
            out["sway"] = self.sway[k]
        return out

    def poses(self) -> dict[str, np.ndarray]:
        """All frames at once (for the keypoints)."""
        out = dict(self.q)
        if self.sway is not None:
            out["sway"] = self.sway
        return out


def mirror(v: np.ndarray, robot_shoulder_y: float, side: str) -> np.ndarray:
    """Robot-base vectors [..., 3] -> the person frame of `side`, mirrored (x = the person's left, -y
    forward): forward stays forward, outward (away from the midline) stays outward, up stays up."""
    robot_out = 1.0 if robot_shoulder_y >= 0 else -1.0
    s = side_sign(side)
    return np.stack([s * robot_out * v[..., 1], -v[..., 0], v[..., 2]], axis=-1)


def anticipate(x: np.ndarray, t_grid: np.ndarray, lead: float, smoothing: float) -> np.ndarray:
    """x [G, D] extrapolated `lead` seconds ahead with its causally smoothed velocity (time constant
    `smoothing` s): what a person expects the robot to be doing."""
    dt = float(np.median(np.diff(t_grid))) if len(t_grid) > 1 else 0.02
    v = np.gradient(x, t_grid, axis=0) if len(t_grid) > 1 else np.zeros_like(x)
    alpha = min(1.0, dt / max(smoothing, 1e-6))
    zi = (1 - alpha) * v[:1]
    v_hat, _ = lfilter([alpha], [1.0, alpha - 1.0], v, axis=0, zi=zi)
    return x + lead * v_hat


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _about(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate rows v [N, 3] about unit rows axis [N, 3] by angle [N] (Rodrigues)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis * v).sum(1, keepdims=True) * (1 - c)


def swivel_direction(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """[N, 3] unit direction of the elbow away from the shoulder-wrist line (the arm's swivel)."""
    axis = _unit(wrist - shoulder)
    off = elbow - shoulder
    return _unit(off - (off * axis).sum(1, keepdims=True) * axis)


def imitate(
    person: Participant,
    ref: RobotReference,
    t_grid: np.ndarray,
    arms: dict[str, np.ndarray],
    frame_times: np.ndarray,
    rng: np.random.Generator,
) -> Imitation:
    """Arm angles of `person` at `frame_times` imitating the robot's arms sampled at t_grid.

    arms[arm] is [G, 4, 3] (the robot's shoulder, elbow, wrist and hand tip, base frame) or [G, 3] (the
    hand tip only: then the person's elbow and wrist follow their own habit)."""
    tr = person.traits
    model = ArmModel(person)
    dt = float(np.median(np.diff(t_grid))) if len(t_grid) > 1 else 0.02
    g, f = len(t_grid), len(frame_times)
    lag_grid = np.clip(tr.lag + smooth_noise(rng, g, dt, 3.0, tr.lag_jitter)[:, 0], 0.05, 1.2)
    lag = np.interp(frame_times, t_grid, lag_grid)
    seen_t = np.clip(frame_times - lag, t_grid[0], t_grid[-1])
    # The body sways slowly about the feet; the arm IK works in the leaning torso's frame, and the person
    # compensates most of the lean, so the hand stays nearly where they mean it to be.
    sway_grid = smooth_noise(rng, g, dt, 5.0, tr.sway, 2)
    sway = np.stack([np.interp(frame_times, t_grid, sway_grid[:, k]) for k in range(2)], axis=1)
    R_sway = sway_rotations(sway)

    def to_torso(x: np.ndarray) -> np.ndarray:
        return x + tr.sway_compensation * (np.einsum("nji,nj->ni", R_sway, x) - x)

    out_q, out_t = {}, {}
    for arm, side in ref.mirror.items():
        pts = np.asarray(arms[arm], dtype=np.float64)
        pts = pts[:, None] if pts.ndim == 2 else pts
        hand = pts[:, -1]
        # P_P: perceived robot hand (base frame); x is the viewing direction, judged worst.
        pn = smooth_noise(rng, g, dt, 1.5, tr.perception_noise, 3) * [tr.depth_noise_factor, 1.0, 1.0]
        expected = anticipate(
            np.concatenate([hand + pn, pts.reshape(g, -1)], 1), t_grid, tr.anticipation, tr.velocity_smoothing
        )
        seen_all = np.stack([np.interp(seen_t, t_grid, expected[:, k]) for k in range(expected.shape[1])], 1)
        seen = seen_all[:, :3]
        seen_pts = seen_all[:, 3:].reshape(f, -1, 3)
        # P_M: the displacement from the box centre, scaled to the person's arm, mirrored.
        shoulder_r = ref.shoulder[arm]
        centre = ref.centre.get(arm, shoulder_r)
        k_arm = 0.5 * (1.0 + person.reach(side) / ref.reach[arm])  # people stretch further than arm ratios
        d = k_arm * (centre - shoulder_r) + k_arm * np.array(tr.scale) * (seen - centre)
        off = np.array(tr.offset_l if side == "l" else tr.offset_r)
        rel = mirror(d + _offset_base(off, shoulder_r[1]), shoulder_r[1], side)
        # P_A: motor noise and tremor.
        mn = smooth_noise(rng, g, dt, 0.6, tr.motor_noise, 3)
        rel = rel + np.stack([np.interp(frame_times, t_grid, mn[:, k]) for k in range(3)], axis=1)
        rel = rel + rng.normal(0.0, tr.tremor, rel.shape)
        shoulder = person.joints[SIDES.index(side), 0].astype(np.float64)
        target = reachable(shoulder + rel, shoulder, person.reach(side))
        pref = np.zeros((f, N_ARM))
        pref[:, 0] = 0.9
        pref[:, 1] = tr.elbow_abduction
        pref[:, 2] = tr.humeral_rotation
        pref[:, 3] = 0.9
        pref[:, 4:] = np.array(tr.wrist)
        guides = None
        if pts.shape[1] == 4:
            guides = arm_guides(model, side, target, seen_pts, shoulder_r[1], tr, rng, t_grid, frame_times)
            guides = Guides(elbow=to_torso(guides.elbow), wrist=to_torso(guides.wrist))
        aim = reachable(to_torso(target), shoulder, person.reach(side))  # in the leaning torso's frame
        out_q[side] = model.track(aim, side, pref, guides=guides)
        out_t[side] = target
    return Imitation(q=out_q, targets=out_t, lag=lag, sway=sway)


def _offset_base(off: np.ndarray, shoulder_y: float) -> np.ndarray:
    """A personal (forward, outward, up) offset as a robot-base vector (mirror() turns it back)."""
    out = 1.0 if shoulder_y >= 0 else -1.0
    return np.array([off[0], out * off[1], off[2]])


def arm_guides(
    model: ArmModel,
    side: str,
    palm: np.ndarray,
    robot_pts: np.ndarray,
    shoulder_y: float,
    tr,
    rng: np.random.Generator,
    t_grid: np.ndarray,
    frame_times: np.ndarray,
) -> Guides:
    """Elbow and wrist guide points [F, 3] for palm targets [F, 3] that copy the robot arm's swivel and
    hand direction (robot_pts [F, 4, 3]: shoulder, elbow, wrist, hand tip as seen), mirrored."""
    S_r, E_r, W_r, H_r = (robot_pts[:, i] for i in range(4))
    dt = float(np.median(np.diff(t_grid))) if len(t_grid) > 1 else 0.02
    noise = smooth_noise(rng, len(t_grid), dt, 2.0, tr.arm_noise, 3)
    noise = np.stack([np.interp(frame_times, t_grid, noise[:, k]) for k in range(3)], axis=1)
    S, E0, W0, P0 = model.rest[side]
    l_upper = float(np.linalg.norm(E0 - S))
    l_lower = float(np.linalg.norm(P0 - E0))
    l_hand = float(np.linalg.norm(P0 - W0))
    # Elbow: the robot's swivel direction, mirrored, made perpendicular to the person's shoulder-palm line.
    axis = _unit(palm - S)
    u = mirror(swivel_direction(S_r, E_r, W_r), shoulder_y, side)
    u = _unit(u - (u * axis).sum(1, keepdims=True) * axis)
    u = _about(u, axis, tr.swivel_offset * side_sign(side) + noise[:, 0])
    dist = np.linalg.norm(palm - S, axis=1)
    cos_b = np.clip((l_upper**2 + dist**2 - l_lower**2) / (2 * l_upper * np.maximum(dist, 1e-6)), -1.0, 1.0)
    elbow = S + l_upper * (cos_b[:, None] * axis + np.sqrt(1 - cos_b**2)[:, None] * u)
    # Wrist: behind the palm along the robot's mirrored hand direction, tilted a little by the noise.
    h = _unit(mirror(H_r - W_r, shoulder_y, side))
    tilt_axis = _unit(np.cross(h, np.array([0.0, 0.0, 1.0])) + 1e-9)
    h = _about(h, tilt_axis, noise[:, 1])
    h = _about(h, np.broadcast_to([0.0, 0.0, 1.0], h.shape), noise[:, 2])
    wrist = palm - l_hand * h
    return Guides(elbow=elbow, wrist=wrist)
