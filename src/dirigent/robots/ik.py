"""Arm inverse kinematics and workspaces shared by the simulator, the retargeting baseline and the robot.

`PostureIK` solves one arm's joints for end-effector positions with a soft hand orientation and a pull
towards a rest posture (batched Levenberg-Marquardt, float64, CPU); `arm_ik(robot, arm)` caches one per
robot object and arm. `robot_setup(robot)` is the robot's `RobotSetup`: the box each arm works in, its
shoulder link, which of a facing person's arms mirrors it, and the links a person sees of it. They live
here, not in `dirigent.sim`, because `dirigent.inference.retarget` (the MediaPipe + IK baseline) and a real
robot's driver need them without the simulator (docs/architecture.md).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import torch
from pytorch_kinematics.transforms import axis_angle_to_quaternion, matrix_to_axis_angle, quaternion_to_matrix


@dataclasses.dataclass(frozen=True)
class RobotSetup:
    """Where a robot's arms move during a recording, in its base frame (m)."""

    boxes: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]
    """arm -> (low corner, high corner)."""
    shoulder_link: dict[str, str]
    """arm -> link whose origin (at joint zero) is the shoulder reference for the person's mapping."""
    mirror: dict[str, str]
    """robot arm -> the person's arm that imitates it (facing each other, as in a mirror)."""
    arm_points: dict[str, tuple[str, str, str, str]]
    """arm -> links the person sees as its shoulder, elbow, wrist and hand tip."""
    hand_rest: float | tuple[float, ...]
    """Hand motor value of the relaxed hand (all motors, or one per motor in action order)."""
    person_distance: tuple[float, float] = (1.9, 2.2)
    """Where the person stands (m from the base along x, feet): each participant's own distance, built for
    NICOL on this range (sim.participants.STANCE_DISTANCE), is mapped onto it (sim.placement.place)."""


# The paper's range of motion: 40 cm on its x-axis, 50 on y, 30 on z, where its x is up-down and its z
# the depth lost in 2D images (section 5). In NICOL's base frame (x forward, z up) that is 30 cm deep x
# 50 cm wide x 40 cm high, inside CycleIK's workspace; every corner is reached (tests/sim/test_demonstration).
SETUPS = {
    "nicol": RobotSetup(
        boxes={
            "right": ((0.30, -0.70, 0.92), (0.60, -0.20, 1.32)),
            "left": ((0.30, 0.20, 0.92), (0.60, 0.70, 1.32)),
        },
        shoulder_link={"right": "r_link2", "left": "l_link2"},
        mirror={"right": "l", "left": "r"},
        arm_points={
            "right": ("r_link2", "r_link4", "r_forearm", "r_laser"),
            "left": ("l_link2", "l_link4", "l_forearm", "l_laser"),
        },
        # NIAS motor range [-pi, pi]; -2.0 bends each finger joint by (pi - 2) / 6 = 0.19 rad: a relaxed hand.
        hand_rest=-2.0,
    ),
    # EMIL (dirigent.sim.emil): NICO seated at a table; its IK's nominal posture reaches the box centre.
    "nico": RobotSetup(
        boxes={"right": ((0.13, -0.40, 0.47), (0.34, -0.06, 0.72))},
        shoulder_link={"right": "right_shoulder:11"},
        mirror={"right": "l"},
        arm_points={"right": ("right_upper_arm:11", "right_lower_arm:11", "right_wrist:11", "right_tcp")},
        hand_rest=0.0,
    ),
}


def box_corners(lo, hi) -> np.ndarray:
    """The 8 corners [8, 3] of the axis-aligned box from `lo` to `hi` (x slowest, z fastest)."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def robot_setup(robot) -> RobotSetup:
    """The built-in setup of NICOL / NICO, or the one in the robot's spec (`sim:`, which `robots import`
    writes)."""
    sim = getattr(getattr(robot, "spec", None), "sim", None)
    if sim is None and robot.name in SETUPS:
        return SETUPS[robot.name]
    if sim is None:
        raise ValueError(
            f"no simulated recording setup for robot {robot.name!r}: built in for {sorted(SETUPS)}; a spec "
            "gives one in its `sim:` section (`dirigent robots import` writes it)"
        )
    motors = [robot.action_names[i] for a in robot.arms for i in robot.hand_motor_indices(a)]
    return RobotSetup(
        boxes=dict(sim["boxes"]),
        shoulder_link=dict(sim["shoulder_link"]),
        mirror=dict(sim["mirror"]),
        arm_points=dict(sim["arm_points"]),
        hand_rest=tuple(sim["hand_rest"][m] for m in motors),
        **({"person_distance": sim["person_distance"]} if "person_distance" in sim else {}),
    )


class PostureIK:
    """Batched IK for one arm: position, a soft hand orientation and a rest posture (float64, CPU)."""

    def __init__(
        self,
        robot,
        arm: str,
        orientation_weight: float = 0.1,
        posture_weight: float = 5e-4,
        iterations: int = 40,
        refine_iterations: int = 8,
    ):
        self.robot = robot
        self.chain = robot.arm_chain(arm).to(dtype=torch.float64)
        self.idx = robot.arm_joint_indices(arm)
        low, high = robot.limits
        self.low, self.high = low[self.idx].double(), high[self.idx].double()
        self.dof = len(self.idx)
        self.orientation_weight = orientation_weight
        self.posture_weight = posture_weight
        self.iterations = iterations
        self.refine_iterations = refine_iterations
        box = robot_setup(robot).boxes[arm]
        self.centre = (np.array(box[0]) + np.array(box[1])) / 2
        # Nominal posture: the box centre reached from the middle of the joint ranges, orientation free.
        mid = ((self.low + self.high) / 2)[None]
        goal = torch.as_tensor(self.centre, dtype=torch.float64)[None]
        rest = self._lm(goal, torch.eye(3, dtype=torch.float64)[None], mid, mid.clone(), 200, 0.0, 1e-4)
        self.rest = rest[0]
        self.orientation = self._pose(rest)[1][0]

    def _pose(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.chain.forward_kinematics(q).get_matrix()
        return m[:, :3, 3], m[:, :3, :3]

    def _lm(self, goal, rot, rest, q, iterations: int, w_o: float, w_q: float) -> torch.Tensor:
        eye = torch.eye(self.dof, dtype=torch.float64)
        for _ in range(iterations):
            J, m = self.chain.jacobian(q, ret_eef_pose=True)
            e = torch.cat(
                [goal - m[:, :3, 3], w_o * matrix_to_axis_angle(rot @ m[:, :3, :3].transpose(1, 2))], 1
            )
            Jw = torch.cat([J[:, :3], w_o * J[:, 3:]], 1)
            A = Jw.transpose(1, 2) @ Jw + (w_q + 1e-4) * eye
            g = (Jw.transpose(1, 2) @ e[..., None])[..., 0] + w_q * (rest - q)
            q = torch.clamp(q + torch.linalg.solve(A, g), self.low, self.high)
        return q

    def recording_posture(self, posture: np.ndarray, tilt: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """(rest posture [dof], hand orientation [3, 3]) of a recording with these offsets."""
        rest = torch.clamp(self.rest + torch.as_tensor(posture, dtype=torch.float64), self.low, self.high)
        rot = quaternion_to_matrix(axis_angle_to_quaternion(torch.as_tensor(tilt, dtype=torch.float64)))
        rot = rot @ self.orientation
        return rest, rot

    def solve(self, goal: np.ndarray, rest: torch.Tensor, rot: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """Joint values [M, dof] reaching goal [M, 3] (m) and their position error [M] (m).

        Every row starts from the rest posture, so a solution depends only on its own target and posture."""
        g = torch.as_tensor(goal, dtype=torch.float64).reshape(-1, 3)
        m = len(g)
        r = rest.expand(m, self.dof)
        q = self._lm(
            g,
            rot.expand(m, 3, 3),
            r,
            r.clone(),
            self.iterations,
            self.orientation_weight,
            self.posture_weight,
        )
        # Position only, pulled towards the first solution: the posture choice stays, the error goes.
        q = self._lm(g, rot.expand(m, 3, 3), q, q.clone(), self.refine_iterations, 0.0, 1e-5)
        err = (g - self._pose(q)[0]).norm(dim=1)
        return q.numpy(), err.numpy()

    def track(
        self,
        goal: np.ndarray,
        previous: np.ndarray,
        rest: torch.Tensor,
        rot: torch.Tensor,
        iterations: int = 6,
    ) -> np.ndarray:
        """Joint values [dof] reaching one goal [3] from the previous frame's solution: the same objective as
        `solve`, warm-started, a few iterations (live retargeting: a frame's target is near the last one)."""
        g = torch.as_tensor(goal, dtype=torch.float64).reshape(1, 3)
        q = torch.as_tensor(previous, dtype=torch.float64).reshape(1, self.dof).clone()
        q = self._lm(g, rot[None], rest[None], q, iterations, self.orientation_weight, self.posture_weight)
        return q[0].numpy()


@functools.lru_cache(maxsize=8)
def _posture_ik(robot, arm: str) -> PostureIK:
    return PostureIK(robot, arm)


def arm_ik(robot, arm: str) -> PostureIK:
    """One PostureIK per (robot object, arm): building the chain copies the whole URDF tree."""
    return _posture_ik(robot, arm)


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
