"""The robot's demonstration: both end effectors bounce slowly through a box each, driven by IK.

Per recording the end effectors start at random points of their boxes and move along x, y and z at random
speeds, turning only at the box limits (the DIRI protocol). The path is sampled at `n_targets` target
positions; each is solved with pytorch-kinematics' damped least squares (`pk.PseudoInverseIK`, position
only), warm-started from the current configuration and drifting towards a posture that occasional random
restarts re-draw, so the same hand position is reached with different joint configurations. The joint log
interpolates the IK solutions (PCHIP, no overshoot, so it stays inside the limits).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytorch_kinematics as pk
import torch
from scipy.interpolate import PchipInterpolator


@dataclasses.dataclass(frozen=True)
class RobotSetup:
    """Where a robot's arms move during a recording, in its base frame (m)."""

    boxes: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]
    """arm -> (low corner, high corner)."""
    shoulder_link: dict[str, str]
    """arm -> link whose origin (at joint zero) is the shoulder reference for the person's mapping."""
    mirror: dict[str, str]
    """robot arm -> the person's arm that imitates it (facing each other, as in a mirror)."""


# Boxes of 40 x 50 x 30 cm (the paper's range) inside CycleIK's workspace; every corner was checked reachable.
SETUPS = {
    "nicol": RobotSetup(
        boxes={
            "right": ((0.25, -0.70, 0.97), (0.65, -0.20, 1.27)),
            "left": ((0.25, 0.20, 0.97), (0.65, 0.70, 1.27)),
        },
        shoulder_link={"right": "r_link2", "left": "l_link2"},
        mirror={"right": "l", "left": "r"},
    ),
}


def robot_setup(robot) -> RobotSetup:
    if robot.name not in SETUPS:
        raise ValueError(f"no simulated recording setup for robot {robot.name!r}; known: {sorted(SETUPS)}")
    return SETUPS[robot.name]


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
    hand_params: np.ndarray
    """[n_motors, 3, 3] per motor three (amplitude, period, phase) sinusoids."""
    hand_centre: np.ndarray
    """[n_motors] centre of each hand motor's slow motion."""


@dataclasses.dataclass
class Demonstration:
    plan: DemoPlan
    target_times: np.ndarray
    """[T] seconds from the recording start."""
    targets: dict[str, np.ndarray]
    """arm -> [T, 3] commanded end-effector positions."""
    q_targets: np.ndarray
    """[T, n_actions] IK solutions (hand motor columns zero; they come from `hand_motors`)."""
    ik_error: dict[str, np.ndarray]
    """arm -> [T] position error (m) of the IK solution."""
    restarts: int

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
) -> DemoPlan:
    """Draw one recording's start points, speeds and target pacing (600 targets take 3 to 5 minutes)."""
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
    start, vel = {}, {}
    for arm in robot.arms:
        lo, hi = (np.array(c) for c in setup.boxes[arm])
        start[arm] = rng.uniform(lo, hi)
        vel[arm] = rng.uniform(*speed_range, size=3) * rng.choice([-1.0, 1.0], size=3)
    n_motors = sum(len(robot.hand_motor_indices(a)) for a in robot.arms)
    hp = np.stack(
        [
            rng.uniform(0.05, 0.18, (n_motors, 3)),
            rng.uniform(8.0, 40.0, (n_motors, 3)),
            rng.uniform(0, 2 * np.pi, (n_motors, 3)),
        ],
        axis=2,
    )
    return DemoPlan(
        seed=seed,
        n_targets=n_targets,
        target_interval=interval,
        start=start,
        velocity=vel,
        hand_params=hp,
        hand_centre=rng.uniform(-1.0, 1.0, n_motors),
    )


def bounce(
    start: np.ndarray, velocity: np.ndarray, low: np.ndarray, high: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Positions [N, 3] at times t [N] moving at `velocity` and reflecting at the box limits."""
    span = high - low
    s = np.mod(start - low + np.outer(t, velocity), 2 * span)
    return low + np.where(s <= span, s, 2 * span - s)


def hand_motors(robot, plan: DemoPlan, t: np.ndarray) -> np.ndarray:
    """[N, n_motors] slow hand motor values (sum of sinusoids) inside the motor limits."""
    low, high = (x.numpy().astype(np.float64) for x in robot.limits)
    idx = [i for a in robot.arms for i in robot.hand_motor_indices(a)]
    a, p, ph = plan.hand_params[..., 0], plan.hand_params[..., 1], plan.hand_params[..., 2]
    half = (high[idx] - low[idx]) / 2
    v = plan.hand_centre + (a[None] * np.sin(2 * np.pi * t[:, None, None] / p[None] + ph[None])).sum(2) * half
    return np.clip(v, low[idx] + 1e-3, high[idx] - 1e-3)


class ArmIK:
    """Damped-least-squares IK (pk.PseudoInverseIK) for one arm, batched over recordings."""

    def __init__(self, robot, arm: str, iterations: int = 12, retries: int = 12):
        self.robot = robot
        self.chain = robot.arm_chain(arm)
        self.idx = robot.arm_joint_indices(arm)
        low, high = robot.limits
        self.low, self.high = low[self.idx].double(), high[self.idx].double()
        self.limits = torch.stack([low[self.idx], high[self.idx]], dim=1)
        self.retries = retries
        self.dof = len(self.idx)
        kw = dict(
            joint_limits=self.limits,
            orientation_weight=0.0,
            enforce_joint_limits=False,
            clamp_to_limits=True,
            pos_tolerance=5e-4,
            rot_tolerance=1e3,  # position only: a solution counts as converged on its position error
        )
        self.warm = pk.PseudoInverseIK(
            self.chain, retry_configs=torch.zeros(1, self.dof), max_iterations=iterations, **kw
        )
        self.cold = pk.PseudoInverseIK(
            self.chain,
            retry_configs=torch.zeros(retries, self.dof),
            max_iterations=30,
            **kw,
        )

    def _solve(self, ik, init: torch.Tensor, goal: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        ik.initial_config = init.float()
        sol = ik.solve(pk.Transform3d(pos=torch.as_tensor(goal, dtype=torch.float32)))
        return sol.solutions.double(), sol.err_pos.double()

    def solve_warm(self, q: torch.Tensor, goal: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """One solution per row from the warm start q [M, dof]; returns (q [M, dof], error [M])."""
        s, e = self._solve(self.warm, q.reshape(len(q), 1, self.dof), goal)
        return torch.clamp(s[:, 0], self.low, self.high), e[:, 0]

    def solve_random(
        self, goal: np.ndarray, gen: torch.Generator, near: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Restarts from random configurations in the middle of the joint ranges (or around `near` [M, dof]);
        per row a random one of the accurate solutions, preferring those far from the joint limits."""
        m = len(goal)
        u = torch.rand(m, self.retries, self.dof, generator=gen, dtype=torch.float64)
        span = self.high - self.low
        if near is None:
            init = self.low + (0.15 + 0.7 * u) * span
        else:
            init = torch.clamp(near[:, None] + (u - 0.5) * 0.6 * span, self.low, self.high)
        s, e = self._solve(self.cold, init, goal)
        good = e <= torch.minimum(e.min(1, keepdim=True).values + 1e-3, torch.full_like(e[:, :1], 2e-3))
        margin = torch.minimum(s - self.low, self.high - s).div(span).min(dim=2).values  # [M, R]
        if near is None:
            weight = good.double() * (margin.clamp(min=0) + 1e-3) ** 2 + 1e-12
        else:  # a fallback: stay close to where the arm is
            dist = (s - near[:, None]).abs().max(dim=2).values
            weight = good.double() * torch.exp(-dist / 0.1) + 1e-12
        pick = torch.multinomial(weight, 1, generator=gen)[:, 0]
        rows = torch.arange(m)
        return torch.clamp(s[rows, pick], self.low, self.high), e[rows, pick]


_IK_CACHE: dict[tuple[int, str], ArmIK] = {}


def arm_ik(robot, arm: str) -> ArmIK:
    """One ArmIK per (robot object, arm): building the chain copies the whole URDF tree."""
    key = (id(robot), arm)
    if key not in _IK_CACHE or _IK_CACHE[key].robot is not robot:
        _IK_CACHE[key] = ArmIK(robot, arm)
    return _IK_CACHE[key]


def solve_demonstrations(
    robot,
    plans: list[DemoPlan],
    restart_probability: float = 0.01,
    drift: float = 0.08,
    fail_tolerance: float = 3e-3,
) -> list[Demonstration]:
    """Targets and IK solutions for several recordings, solved together (one batched IK call per target).

    Shorter plans are padded by continuing their path; a recording's solutions depend only on its own plan
    and on which recordings share the batch (keep that fixed for reproducible output)."""
    threads = torch.get_num_threads()
    # The matrices are tiny: extra threads only add synchronisation, which stalls badly on a busy machine.
    torch.set_num_threads(1)
    try:
        return _solve(robot, plans, restart_probability, drift, fail_tolerance)
    finally:
        torch.set_num_threads(threads)


def _solve(
    robot, plans: list[DemoPlan], restart_probability: float, drift: float, fail_tolerance: float
) -> list[Demonstration]:
    setup = robot_setup(robot)
    m, n = len(plans), max(p.n_targets for p in plans)
    times = [np.arange(n) * p.target_interval for p in plans]
    targets = {
        arm: np.stack(
            [
                bounce(p.start[arm], p.velocity[arm], *(np.array(c) for c in setup.boxes[arm]), t)
                for p, t in zip(plans, times, strict=True)
            ]
        )
        for arm in robot.arms
    }
    q_all = np.zeros((m, n, robot.n_actions))
    err = {arm: np.zeros((m, n)) for arm in robot.arms}
    restarts = np.zeros(m, dtype=np.int64)
    # One generator per recording: its random choices do not depend on its batch companions.
    gens = [torch.Generator().manual_seed(int(p.seed) + 7919) for p in plans]
    rngs = [np.random.default_rng(int(p.seed) + 104729) for p in plans]
    for arm in robot.arms:
        ik = arm_ik(robot, arm)
        goal = targets[arm]
        first = [ik.solve_random(goal[i, :1], gens[i]) for i in range(m)]
        q = torch.cat([f[0] for f in first])
        pref = q.clone()
        q_all[:, 0, ik.idx] = q.numpy()
        err[arm][:, 0] = torch.cat([f[1] for f in first]).numpy()
        for k in range(1, n):
            for i in range(m):
                if rngs[i].uniform() < restart_probability and k < plans[i].n_targets:
                    pref[i] = ik.solve_random(goal[i, k : k + 1], gens[i])[0][0]
                    restarts[i] += 1
            init = q + drift * (pref - q)
            q_new, e = ik.solve_warm(init, goal[:, k])
            for i in np.flatnonzero(e.numpy() > fail_tolerance):
                if k >= plans[i].n_targets:
                    continue
                # Stuck (usually at a joint limit): restart around the current configuration.
                qi, ei = ik.solve_random(goal[i, k : k + 1], gens[i], near=q[i : i + 1])
                if ei[0] < e[i]:
                    q_new[i], e[i] = qi[0], ei[0]
                    pref[i] = qi[0]
            q = q_new
            q_all[:, k, ik.idx] = q.numpy()
            err[arm][:, k] = e.numpy()
    out = []
    for i, p in enumerate(plans):
        k = p.n_targets
        out.append(
            Demonstration(
                plan=p,
                target_times=times[i][:k],
                targets={a: targets[a][i, :k] for a in robot.arms},
                q_targets=q_all[i, :k],
                ik_error={a: err[a][i, :k] for a in robot.arms},
                restarts=int(restarts[i]),
            )
        )
    return out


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


def link_origins(robot, links: list[str], q: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """{link: [3]} origins at q (default: all joints zero)."""
    qq = (
        torch.zeros(1, robot.n_actions)
        if q is None
        else torch.as_tensor(q, dtype=torch.float32).reshape(1, -1)
    )
    with torch.no_grad():
        poses = robot.link_poses(qq, links)
    return {k: v[0, :3, 3].double().numpy() for k, v in poses.items()}
