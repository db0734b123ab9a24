"""The spec's `sim` section, derived at import (`dirigent robots import`): where each arm moves in a recording
(a box in front of its shoulder), the links a person sees of it, the relaxed hand, and where the person
stands (`dirigent.sim.placement`: seen by the eye camera as NICOL's sees them, clear of the robot's hands).
"""

from __future__ import annotations

import numpy as np

from .capsules import CapsuleChecker
from .ik import box_corners
from .urdf_tree import UrdfTree, words

SIDES = ("right", "left")


# NICOL's DIRI boxes relative to its right shoulder, in units of its arm length (shoulder -> hand tip,
# 0.92 m): 0.36-0.68 ahead, 0.015 inwards to 0.56 outwards, 0.28 below to 0.16 above.
BOX_AHEAD, BOX_OUT, BOX_UP = (0.36, 0.68), (-0.015, 0.56), (-0.28, 0.16)
BOX_MIN_DEPTH = 0.2
"""The least depth (m, along x) of a box: a shorter arm's box is deepened towards the body. A person judges a
hand's depth with centimetres of error (sim/participants.py: perception noise 1-3 cm, 1.3-2.2x worse along the
view) whatever the robot's size; G1's NICOL-scaled box is 12 cm deep, where even a pose oracle on the person's
exact 3D keypoints reads depth no better than the mean pose (32 against 30 mm; 28 against 53 at 21 cm deep:
`dirigent sim record --robot ... --participants 10 --recordings 1 --seconds 30 --resolution 64` and
`dirigent sim difficulty --per-participant false`, 2026-12-21, Zen 3)."""


def _point(tree: UrdfTree, arm: list[str], word: str, fallback: int) -> str:
    links = [tree.joints[j].child for j in arm]
    hits = [x for j, x in zip(arm, links, strict=True) if word in words(j) or word in words(x)]
    return hits[0] if hits else links[fallback]


def _arm_lm(robot, arm: str, goal, q, rest, weight: float, damping: float, iterations: int):
    """Damped least squares on one arm's end-effector position with a pull of `weight` towards `rest`
    (float64 tensors [G, dof]); returns the joints and their position error [G]."""
    import torch

    chain = robot.arm_chain(arm).to(dtype=torch.float64)
    idx = robot.arm_joint_indices(arm)
    low, high = (t[idx].double() for t in robot.limits)
    eye = torch.eye(len(idx), dtype=torch.float64)
    for _ in range(iterations):
        J, m = chain.jacobian(q, ret_eef_pose=True)
        Jp = J[:, :3]
        e = goal - m[:, :3, 3]
        A = Jp.transpose(1, 2) @ Jp + damping * eye
        q = torch.clamp(
            q + torch.linalg.solve(A, (Jp.transpose(1, 2) @ e[..., None])[..., 0] + weight * (rest - q)),
            low,
            high,
        )
    err = (goal - chain.forward_kinematics(q).get_matrix()[:, :3, 3]).norm(dim=1)
    return q, err


def _reach_error(robot, arm: str, goals: np.ndarray, starts: int = 8, iterations: int = 80) -> np.ndarray:
    """[G] the smallest position error (m) IK reaches for each goal from `starts` random arm poses."""
    import torch

    low, high = (t[robot.arm_joint_indices(arm)].double() for t in robot.limits)
    g = torch.as_tensor(goals, dtype=torch.float64).repeat_interleave(starts, 0)
    gen = torch.Generator().manual_seed(0)
    q = low + torch.rand(len(g), len(low), generator=gen, dtype=torch.float64) * (high - low)
    _, err = _arm_lm(robot, arm, g, q, q, 0.0, 1e-3, iterations)
    return err.reshape(len(goals), starts).min(1).values.numpy()


def _demo_free(robot, boxes: dict, collision: dict | None, n: int = 4) -> float:
    """The share of n^3 mirrored box points, reached by both arms at once from the box centre's posture (as
    the simulator's IK does), that the collision model calls free."""
    import torch

    if collision is None:
        return 1.0
    q = robot.mid_configuration().double().repeat(n**3, 1)
    g = np.linspace(0.0, 1.0, n)
    unit = np.array([[a, b, c] for a in g for b in g for c in g])
    for s in SIDES:
        lo, hi = (np.array(v) for v in boxes[s])
        u = unit.copy()
        if s == "left":
            u[:, 1] = 1 - u[:, 1]  # the mirrored point: inner edge with inner edge
        idx = robot.arm_joint_indices(s)
        q[:, idx] = torch.as_tensor(_posture_solve(robot, s, lo + u * (hi - lo), (lo + hi) / 2))
    gaps = CapsuleChecker(robot, collision).gaps(q.float())
    return float((gaps.min(dim=1).values >= 0.01).float().mean())


DEPTH_SLACK = 0.01
"""A box this much shallower than the least depth is left as it is (TALOS's is 0.198 m deep)."""


def _deepen(robot, boxes: dict, free: float, collision: dict | None, min_depth: float):
    """Boxes shallower than `min_depth` deepened towards the body, where every corner stays reachable and at
    least 95 % of the demonstration poses keep clear of the body; else the boxes as they were."""
    if all(hi[0] - lo[0] >= min_depth - DEPTH_SLACK for lo, hi in boxes.values()):
        return boxes, free, []
    deep = {s: [[min(lo[0], hi[0] - min_depth), *lo[1:]], list(hi)] for s, (lo, hi) in boxes.items()}
    for s, (lo, hi) in deep.items():
        corners = box_corners(lo, hi)
        if not (_reach_error(robot, s, corners) < 0.005).all():
            return boxes, free, [f"sim boxes kept {_depths(boxes)} deep: the arm cannot reach {min_depth} m"]
    deep_free = _demo_free(robot, deep, collision)
    if deep_free < 0.95:
        note = f"sim boxes kept {_depths(boxes)} deep: {min_depth} m deep, {deep_free:.0%} of poses are clear"
        return boxes, free, [note]
    return deep, deep_free, [f"sim boxes deepened towards the body from {_depths(boxes)} to {min_depth} m"]


def _depths(boxes: dict) -> str:
    return "/".join(f"{hi[0] - lo[0]:.3f}" for lo, hi in boxes.values()) + " m"


def _posture_solve(
    robot, arm: str, goals: np.ndarray, centre: np.ndarray, iterations: int = 60
) -> np.ndarray:
    """[G, dof] arm joints reaching goals from the posture that reaches the box centre from mid-limits (the
    way robots/ik.py PostureIK poses a recording, orientation left free)."""
    import torch

    low, high = (t[robot.arm_joint_indices(arm)].double() for t in robot.limits)
    mid = ((low + high) / 2)[None]
    c = torch.as_tensor(centre, dtype=torch.float64)[None]
    rest, _ = _arm_lm(robot, arm, c, mid, mid, 1e-4, 2e-4, 200)
    g = torch.as_tensor(goals, dtype=torch.float64)
    r = rest.expand(len(g), -1)
    q, _ = _arm_lm(robot, arm, g, r.clone(), r, 5e-4, 6e-4, iterations)
    return q.numpy()


def sim_setup(
    robot,
    tree: UrdfTree,
    arm_joints: dict[str, list[str]],
    hands: dict[str, str],
    collision: dict | None = None,
    min_depth: float = BOX_MIN_DEPTH,
) -> tuple[dict, list[str]]:
    """The spec's `sim` section: NICOL's boxes scaled by the arm's length, at least `min_depth` deep (deepened
    towards the body), shrunk until IK from random arm poses reaches every corner; the person mirrors each arm
    and stands where `dirigent.sim.placement.person_distance` puts them."""
    import torch

    zero = robot.link_poses(torch.zeros(1, robot.n_actions, dtype=torch.float64))
    pos = {k: v[0, :3, 3].numpy() for k, v in zero.items()}
    points, shoulders, lengths = {}, {}, {}
    for s in SIDES:
        joints = arm_joints[s]
        pts = [
            tree.joints[joints[0]].child,
            _point(tree, joints, "elbow", len(joints) // 2),
            _point(tree, joints, "wrist", max(len(joints) - 3, 1)),
            hands[s],
        ]
        points[s], shoulders[s] = pts, pts[0]
        lengths[s] = sum(np.linalg.norm(pos[b] - pos[a]) for a, b in zip(pts, pts[1:], strict=False))
    best = None
    # Moved outwards and forwards until the robot's own demonstration poses keep clear of its body (the
    # collision model): a short arm's box, scaled from NICOL's, can pass through the chest.
    for step in range(6):
        boxes, notes = {}, []
        for s in SIDES:
            length, sh = lengths[s], pos[points[s][0]]
            out = -1.0 if s == "right" else 1.0
            y = sorted(sh[1] + out * (np.array(BOX_OUT) + 0.08 * step) * length)
            ahead = np.array(BOX_AHEAD) + 0.05 * step
            lo = np.array([sh[0] + ahead[0] * length, y[0], sh[2] + BOX_UP[0] * length])
            hi = np.array([sh[0] + ahead[1] * length, y[1], sh[2] + BOX_UP[1] * length])
            for shrink in range(8):
                c, h = (lo + hi) / 2, (hi - lo) / 2 * 0.9**shrink
                corners = box_corners(c - h, c + h)
                if (_reach_error(robot, s, np.concatenate([corners, c[None]])) < 0.005).all():
                    break
            else:
                raise ValueError(f"{tree.path}: the {s} arm cannot reach a box in front of its shoulder")
            boxes[s] = [[float(v) for v in c - h], [float(v) for v in c + h]]
            notes.append(
                f"sim {s} box: {np.round(c - h, 3).tolist()} - {np.round(c + h, 3).tolist()} m "
                f"(arm {length:.2f} m"
                + (f", shrunk to {0.9**shrink:.0%}" if shrink else "")
                + (
                    f", moved out by {0.08 * step:.2f} and forward by {0.05 * step:.2f} arm lengths"
                    if step
                    else ""
                )
                + f"); the person sees {points[s]}"
            )
        free = _demo_free(robot, boxes, collision)
        if best is None or free > best[0]:
            best = (free, boxes, notes)
        if free >= 0.99:
            break
    free, boxes, notes = best
    boxes, free, deep_notes = _deepen(robot, boxes, free, collision, min_depth)
    notes.extend(deep_notes)
    notes.append(f"sim: {free:.0%} of demonstration poses over the boxes keep clear of the robot's body")
    motors = [m for s in SIDES for m in robot.spec.arms[SIDES.index(s)].hand_motors]
    low, high = (t.numpy() for t in robot.limits)
    rest = {
        m: float(np.clip(0.0, low[robot.action_names.index(m)], high[robot.action_names.index(m)]))
        for m in motors
    }
    sim = {
        "boxes": boxes,
        "shoulder_link": shoulders,
        "mirror": {"right": "l", "left": "r"},
        "arm_points": points,
        "hand_rest": rest,
    }
    from dirigent.sim.placement import person_distance

    from .ik import RobotSetup

    setup = RobotSetup(boxes, shoulders, sim["mirror"], points, 0.0)
    distance, why = person_distance(robot, setup)
    sim["person_distance"] = list(distance)
    return sim, notes + why
