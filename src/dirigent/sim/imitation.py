"""Human imitation with human error: perception (P_P), mapping onto the body (P_M) and action (P_A).

The person watches the robot's hands with a slowly drifting perception error (larger in depth), reacts with
a lag that varies, mirrors the movement (the robot's right hand is copied with the person's left hand, facing
each other), scales it to their own arm length with personal offsets, adds motor noise and tremor, then
finds arm angles with a small IK that follows their personal elbow habit. The robot's joint configuration is
never copied: only hand positions cross over, so the redundancy stays.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .human import N_ARM, ArmModel, reachable, side_sign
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
    """What the mapping needs to know about the robot: shoulders and arm reach."""

    shoulder: dict[str, np.ndarray]
    """robot arm -> [3] shoulder reference point (base frame)."""
    reach: dict[str, float]
    mirror: dict[str, str]
    """robot arm -> person side (l/r)."""


@dataclasses.dataclass
class Imitation:
    q: dict[str, np.ndarray]
    """person side -> [F, 6] arm joint angles at the frame times."""
    targets: dict[str, np.ndarray]
    """person side -> [F, 3] palm targets in the person frame (after the reach clamp)."""
    lag: np.ndarray
    """[F] reaction lag (s) at each frame."""


def imitate(
    person: Participant,
    ref: RobotReference,
    t_grid: np.ndarray,
    ee: dict[str, np.ndarray],
    frame_times: np.ndarray,
    rng: np.random.Generator,
) -> Imitation:
    """Arm angles of `person` at `frame_times` imitating the robot hands ee[arm] [G, 3] sampled at t_grid."""
    tr = person.traits
    arms = ArmModel(person)
    dt = float(np.median(np.diff(t_grid))) if len(t_grid) > 1 else 0.02
    g = len(t_grid)
    lag_grid = np.clip(tr.lag + smooth_noise(rng, g, dt, 3.0, tr.lag_jitter)[:, 0], 0.12, 1.2)
    lag = np.interp(frame_times, t_grid, lag_grid)
    seen_t = np.clip(frame_times - lag, t_grid[0], t_grid[-1])
    out_q, out_t = {}, {}
    for arm, side in ref.mirror.items():
        s = side_sign(side)
        # P_P: perceived robot hand (base frame); x is the viewing direction, judged worst.
        pn = smooth_noise(rng, g, dt, 1.5, tr.perception_noise, 3) * [tr.depth_noise_factor, 1.0, 1.0]
        seen = np.stack([np.interp(seen_t, t_grid, ee[arm][:, k] + pn[:, k]) for k in range(3)], axis=1)
        d = seen - ref.shoulder[arm]
        # P_M: mirror onto the person frame (x = person's left, -y forward), scaled to the person's arm.
        # Halfway between copying the distance and scaling it to the arm: people stretch further than the
        # ratio of arm lengths says, and the reach clamp below catches what they cannot reach.
        scale = 0.5 * (1.0 + person.reach(side) / ref.reach[arm])
        fwd, lat, up = np.array(tr.scale) * scale
        off = np.array(tr.offset_l if side == "l" else tr.offset_r)
        # Outward = away from the body midline: -y for the robot's right arm, the person's +x for their left.
        robot_out = 1.0 if ref.shoulder[arm][1] >= 0 else -1.0
        forward = fwd * d[:, 0] + off[0]
        outward = lat * d[:, 1] * robot_out + off[1]
        vertical = up * d[:, 2] + off[2]
        rel = np.stack([s * outward, -forward, vertical], axis=1)
        # P_A: motor noise and tremor.
        mn = smooth_noise(rng, g, dt, 0.6, tr.motor_noise, 3)
        rel = rel + np.stack([np.interp(frame_times, t_grid, mn[:, k]) for k in range(3)], axis=1)
        rel = rel + rng.normal(0.0, tr.tremor, rel.shape)
        shoulder = person.joints[SIDES.index(side), 0].astype(np.float64)
        target = reachable(shoulder + rel, shoulder, person.reach(side))
        wrist = np.stack(
            [
                np.interp(frame_times, t_grid, w)
                for w in (smooth_noise(rng, g, dt, 4.0, 0.12, 2) + np.array(tr.wrist)).T
            ],
            axis=1,
        )
        pref = np.zeros((len(frame_times), N_ARM))
        pref[:, 0] = 0.9
        pref[:, 1] = tr.elbow_abduction
        pref[:, 2] = tr.humeral_rotation
        pref[:, 3] = 0.9
        pref[:, 4:] = wrist
        out_q[side] = arms.track(target, side, pref)
        out_t[side] = target
    return Imitation(q=out_q, targets=out_t, lag=lag)
