"""The robot's demonstration: both end effectors bounce slowly through a box each, driven by IK.

Per recording the end effectors start at random points of their boxes and move along x, y and z at random
speeds, turning only at the box limits (the DIRI protocol). The path is sampled at `n_targets` target
positions. Like CycleIK (a learned, smooth IK) every target is reached with a consistent posture: a batched
Levenberg-Marquardt solve of position, a soft hand orientation and a pull towards a rest posture, then a
position-only refinement that keeps the null-space choice. The rest posture and the hand orientation are the
arm's nominal ones (reached at the centre of the box) plus a small per-recording offset (`PostureSpread`),
so one position is reached with slightly different configurations across recordings, never with arbitrary
redundancy. The hands hold one relaxed posture per recording. The joint log interpolates the IK solutions
(PCHIP, no overshoot, so it stays inside the limits).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.interpolate import PchipInterpolator

# The arm IK and workspaces moved to dirigent.robots.ik; link_origins is re-exported for sim.recording.
from dirigent.robots.ik import arm_ik, link_origins, robot_setup  # noqa: F401


@dataclasses.dataclass(frozen=True)
class PostureSpread:
    """How much the robot's posture varies between recordings (CycleIK's non-determinism).

    A few degrees: enough that the same position is reached with different joint values in different
    recordings (the elbow swivel moves by up to ~10 degrees), small enough that the configuration stays a
    smooth function of what a person sees, as in the paper's data, where a learned IK gave "a variety of
    joint configurations" around one smooth solution.
    """

    joint_sd: float = float(np.radians(3.0))
    """Std (rad) of the per-recording offset of each arm joint's rest posture."""
    orientation_sd: float = float(np.radians(4.0))
    """Std (rad) of the per-recording tilt of the hand orientation, per axis."""
    hand_sd: float = 0.05
    """Std (rad, motor units) of the per-recording hand posture around the relaxed hand."""


SPREAD = PostureSpread()


@dataclasses.dataclass
class DemoPlan:
    """The random choices of one recording's demonstration (before IK)."""

    seed: int
    n_targets: int
    target_interval: float
    start: dict[str, np.ndarray]
    """arm -> [3] start position."""
    velocity: dict[str, np.ndarray]
    """arm -> [3] signed speed (m/s) per axis."""
    posture: dict[str, np.ndarray]
    """arm -> [dof] offset (rad) of this recording's rest posture from the nominal one."""
    tilt: dict[str, np.ndarray]
    """arm -> [3] axis-angle tilt (rad) of this recording's hand orientation from the nominal one."""
    hand: np.ndarray
    """[n_motors] the hand motor values held through the recording."""


@dataclasses.dataclass
class Demonstration:
    plan: DemoPlan
    target_times: np.ndarray
    """[T] seconds from the recording start."""
    targets: dict[str, np.ndarray]
    """arm -> [T, 3] commanded end-effector positions."""
    q_targets: np.ndarray
    """[T, n_actions] IK solutions, hand motors included."""
    ik_error: dict[str, np.ndarray]
    """arm -> [T] position error (m) of the IK solution."""

    @property
    def duration(self) -> float:
        return float(self.target_times[-1])


def make_plan(
    robot,
    seed: int,
    n_targets: int | None,
    seconds: float | None,
    interval_range: tuple[float, float] = (0.3, 0.5),
    speed_range: tuple[float, float] = (0.02, 0.07),
    spread: PostureSpread = SPREAD,
) -> DemoPlan:
    """Draw one recording's start points, speeds, posture and target pacing (600 targets take 3 to 5 min)."""
    setup = robot_setup(robot)
    rng = np.random.default_rng(seed)
    interval = float(rng.uniform(*interval_range))
    if seconds is not None:
        n_targets = max(2, int(round(seconds / interval)) + 1)
    n_targets = 600 if n_targets is None else int(n_targets)
    if n_targets < 2:
        raise ValueError(f"a recording needs at least 2 targets, got {n_targets}")
    if (n_targets - 1) * interval < 1.0:
        raise ValueError(
            f"{n_targets} targets at {interval:.2f} s each last under a second; use more targets or seconds"
        )
    start, vel, posture, tilt = {}, {}, {}, {}
    for arm in robot.arms:
        lo, hi = (np.array(c) for c in setup.boxes[arm])
        start[arm] = rng.uniform(lo, hi)
        vel[arm] = rng.uniform(*speed_range, size=3) * rng.choice([-1.0, 1.0], size=3)
        posture[arm] = rng.normal(0.0, spread.joint_sd, len(robot.arm_joint_indices(arm)))
        tilt[arm] = rng.normal(0.0, spread.orientation_sd, 3)
    n_motors = sum(len(robot.hand_motor_indices(a)) for a in robot.arms)
    hand = np.asarray(setup.hand_rest, dtype=np.float64) + rng.normal(0.0, spread.hand_sd, n_motors)
    return DemoPlan(
        seed=seed,
        n_targets=n_targets,
        target_interval=interval,
        start=start,
        velocity=vel,
        posture=posture,
        tilt=tilt,
        hand=hand,
    )


def bounce(
    start: np.ndarray, velocity: np.ndarray, low: np.ndarray, high: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Positions [N, 3] at times t [N] moving at `velocity` and reflecting at the box limits."""
    span = high - low
    s = np.mod(start - low + np.outer(t, velocity), 2 * span)
    return low + np.where(s <= span, s, 2 * span - s)


def hand_motors(robot, plan: DemoPlan, t: np.ndarray) -> np.ndarray:
    """[N, n_motors] the recording's hand posture, held, inside the motor limits."""
    low, high = (x.numpy().astype(np.float64) for x in robot.limits)
    idx = [i for a in robot.arms for i in robot.hand_motor_indices(a)]
    v = np.broadcast_to(plan.hand, (len(t), len(idx)))
    return np.clip(v, low[idx] + 1e-3, high[idx] - 1e-3)


def solve_demonstrations(robot, plans: list[DemoPlan]) -> list[Demonstration]:
    """Targets and IK solutions of several recordings; each recording's result depends only on its plan."""
    threads = torch.get_num_threads()
    # The matrices are tiny: extra threads only add synchronisation, which stalls badly on a busy machine.
    torch.set_num_threads(1)
    try:
        return [_solve(robot, p) for p in plans]
    finally:
        torch.set_num_threads(threads)


def _solve(robot, plan: DemoPlan) -> Demonstration:
    setup = robot_setup(robot)
    times = np.arange(plan.n_targets) * plan.target_interval
    q = np.zeros((plan.n_targets, robot.n_actions))
    targets, err = {}, {}
    for arm in robot.arms:
        ik = arm_ik(robot, arm)
        targets[arm] = bounce(
            plan.start[arm], plan.velocity[arm], *(np.array(c) for c in setup.boxes[arm]), times
        )
        rest, rot = ik.recording_posture(plan.posture[arm], plan.tilt[arm])
        q[:, ik.idx], err[arm] = ik.solve(targets[arm], rest, rot)
    q[:, [i for a in robot.arms for i in robot.hand_motor_indices(a)]] = hand_motors(robot, plan, times)
    return Demonstration(plan=plan, target_times=times, targets=targets, q_targets=q, ik_error=err)


def joint_values(robot, demo: Demonstration, t: np.ndarray) -> np.ndarray:
    """[N, n_actions] joint values at times t [N] (s): PCHIP through the IK solutions, hand motors added."""
    t = np.clip(t, 0.0, demo.duration)
    q = PchipInterpolator(demo.target_times, demo.q_targets, axis=0)(t)
    idx = [i for a in robot.arms for i in robot.hand_motor_indices(a)]
    q[:, idx] = hand_motors(robot, demo.plan, t)
    low, high = (x.numpy().astype(np.float64) for x in robot.limits)
    return np.clip(q, low, high)


def end_effector_positions(robot, q: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """[N, n_arms, 3] end-effector positions for q [N, n_actions] (metres, base frame)."""
    out = []
    with torch.no_grad():
        for s in range(0, len(q), chunk):
            out.append(
                robot.forward_kinematics(torch.as_tensor(q[s : s + chunk], dtype=torch.float64)).position
            )
    return torch.cat(out).numpy()


def arm_points(robot, q: np.ndarray, chunk: int = 4096) -> dict[str, np.ndarray]:
    """arm -> [N, 4, 3] what a person sees of the arm (shoulder, elbow, wrist, hand tip) at q [N, A]."""
    setup = robot_setup(robot)
    links = [name for arm in robot.arms for name in setup.arm_points[arm]]
    parts: dict[str, list[np.ndarray]] = {arm: [] for arm in robot.arms}
    with torch.no_grad():
        for s in range(0, len(q), chunk):
            poses = robot.link_poses(torch.as_tensor(q[s : s + chunk], dtype=torch.float64), links)
            for arm in robot.arms:
                parts[arm].append(np.stack([poses[n][:, :3, 3].numpy() for n in setup.arm_points[arm]], 1))
    return {arm: np.concatenate(p).astype(np.float64) for arm, p in parts.items()}
