"""Where the simulated person stands in front of a robot: the spec's `sim.person_distance`, derived at import.

The participants are built to stand 1.9-2.2 m in front of NICOL (`participants.STANCE_DISTANCE`), whose eye
camera is 0.3 m in front of its base. Another robot's people stand (`person_distance`):

1. as far from its eye camera as NICOL's people stand from NICOL's (the simulated camera has one field of
   view for every robot, so a person then fills as much of the frame as in NICOL's recordings);
2. no nearer than the robot's farthest hand target plus the longest participant arm plus a gap, so the
   person's outstretched hands never reach into the robot's;
3. no nearer than where every participant's upper body (head, shoulders, hips, the hands at every corner of
   the imitated boxes) is inside the eye camera's frame with a margin, for the nearest, most sideways stance
   of a recording and the narrowest view a recording draws; the legs may leave it, as in NICOL's.

`check_fit` is rule 3 on its own (the tests render the person to confirm it).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dirigent.robots.ik import RobotSetup
from dirigent.sim.human import reachable
from dirigent.sim.imitation import RobotReference, mirror
from dirigent.sim.participants import SIDES, STANCE_DISTANCE, TORSO_KEYPOINTS, Participant
from dirigent.sim.recording import STANCE_JITTER, robot_reference
from dirigent.sim.scene import SceneStyle, camera_depth, look_at_camera, person_transform, project

FIT_MARGIN = 0.02
"""Share of the frame kept free at each side of the upper body (the camera's random tilt, sd 0.015 rad, is
about 1.5 % of the frame). The check is a worst case (every extreme at once); NICOL's own people, at its
nearest stance, would miss it: a hand at a box's outer corner may leave NICOL's frame by up to 5 %."""
CLEARANCE = 0.15
"""Metres between the robot's farthest hand target and the nearest person's outstretched hand."""
STEP = 0.05
"""Metres the near distance moves back while a person does not fit."""
NARROWEST_FOVY = 52.0
"""The narrowest vertical field of view a recording draws (scene.random_style: 52-56 degrees)."""
LOOK_HEIGHTS = (0.71, 0.77)
"""The range of the camera's aim on the person, as a share of their height (scene.random_style)."""
SIDEWAYS = 0.18
"""The farthest a person stands to one side (m; 0.12 at most per person, 0.06 more per recording)."""
TURN = 0.18
"""The farthest a person turns (rad; 0.12 per person, 0.06 more per recording)."""
SCALE = 1.08
"""The largest personal factor on the hand's displacement from the box centre (participants.draw_traits)."""
FACE = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_hip", "right_hip")


def upper_body(person: Participant, ref: RobotReference, boxes: dict) -> np.ndarray:
    """[K, 3] points of `person` (person frame) that must be seen: the top of the head, the face and hips,
    the shoulders and the palm at every corner of each box the robot's hands move in, as the imitation maps
    them (`imitation.imitate`, its personal scale at its largest)."""
    pts = [person.vertices[int(np.argmax(person.vertices[:, 2]))].astype(np.float64)]
    pts += [person.torso_keypoints[TORSO_KEYPOINTS.index(k)].astype(np.float64) for k in FACE]
    for arm, side in ref.mirror.items():
        lo, hi = (np.asarray(c, dtype=np.float64) for c in boxes[arm])
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        sh_r, centre = ref.shoulder[arm], ref.centre[arm]
        k = 0.5 * (1.0 + person.reach(side) / ref.reach[arm])
        d = k * (centre - sh_r) + k * SCALE * (corners - centre)
        shoulder = person.joints[SIDES.index(side), 0].astype(np.float64)
        pts.append(shoulder)
        pts.extend(reachable(shoulder + mirror(d, sh_r[1], side), shoulder, person.reach(side)))
    return np.stack(pts)


def fit_margin(
    camera_pose: np.ndarray, people: list[Participant], ref: RobotReference, boxes: dict, near: float
) -> float:
    """The smallest free share of the frame at any side over every participant standing at
    `near` m (the nearest a recording puts them), turned and stepped sideways at most, and both ends of the
    camera's aim; negative where a point leaves the frame."""
    worst = np.inf
    for person in people:
        pts = upper_body(person, ref, boxes)
        for lateral in (-SIDEWAYS, SIDEWAYS):
            for yaw in (-TURN, TURN):
                stood = dataclasses.replace(person, stance={"distance": near, "lateral": lateral, "yaw": yaw})
                R, t = person_transform(stood)
                world = pts @ R.T + t
                for look in LOOK_HEIGHTS:
                    style = SceneStyle(look_height=look, fovy=NARROWEST_FOVY)
                    target = R @ np.array([0.0, 0.0, look * person.height]) + t
                    cam = look_at_camera(camera_pose, target, style)
                    if camera_depth(world, cam).min() < 0.1:
                        return -1.0  # at or behind the camera
                    u, v = project(world, cam, style.fovy)[:, :2].T
                    worst = min(worst, u.min(), 1.0 - u.max(), v.min(), 1.0 - v.max())
    return float(worst)


def nearest_stance(distance: tuple[float, float]) -> float:
    """The nearest a recording puts a person when people stand `distance` away (their own nearest distance,
    mapped, less a recording's step forward, scaled with the range)."""
    a, b = STANCE_DISTANCE
    scale = (distance[1] - distance[0]) / (b - a)
    return float(distance[0] - STANCE_JITTER * scale)


def person_distance(
    robot, setup: RobotSetup, people: list[Participant] | None = None
) -> tuple[tuple[float, float], list[str]]:
    """(near, far) m for the spec's `sim.person_distance` of `robot` with `setup` (its boxes and shoulders;
    `person_distance` is ignored) and a note of how it was decided (the module docstring's three rules)."""
    from dirigent.robots import load_robot
    from dirigent.sim.participants import load_participants

    people = people if people is not None else load_participants(None)
    a, b = STANCE_DISTANCE
    camera = robot.camera_pose().double().numpy()
    nicol_x = float(load_robot("nicol").camera_pose()[0, 3])
    by_camera = round(float(camera[0, 3]) + (a - nicol_x), 2)
    ref = robot_reference(robot, setup)
    reach = max(p.reach(s) for p in people for s in SIDES)
    hands = max(float(setup.boxes[arm][1][0]) for arm in robot.arms)
    by_reach = float(np.ceil((hands + reach + CLEARANCE + STANCE_JITTER) * 100) / 100)
    near = max(by_camera, by_reach)
    why = "its eye camera" if by_camera >= by_reach else "the robot's and the person's reach"
    for _ in range(60):
        margin = fit_margin(camera, people, ref, setup.boxes, nearest_stance((near, near + b - a)))
        if margin >= FIT_MARGIN:
            break
        near = round(near + STEP, 2)
        why = "every participant's upper body in the eye camera's frame"
    else:
        raise ValueError(
            f"robot {robot.name!r}: no distance up to {near:.1f} m shows the person in its camera"
        )
    out = (near, round(near + b - a, 2))
    note = (
        f"sim person distance: {out[0]:.2f}-{out[1]:.2f} m in front of the base (set by {why}; "
        f"camera {float(camera[0, 3]):+.2f} m, hands to {hands:.2f} m; {margin:.0%} of the frame free around "
        "the nearest person's upper body)"
    )
    return out, [note]
