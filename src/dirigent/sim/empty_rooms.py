"""Empty rooms from a robot's eye: the simulator's scenes with nobody in them.

What `dirigent calibrate` measures the hold on (frames that should be held: nothing to imitate), and what
tests use as unfamiliar scenes. Lives here so that `dirigent.inference` needs nothing of the simulator: the
calibration takes these frames (or a function making them) as an input and names the run's robot.
"""

from __future__ import annotations

import numpy as np


def empty_rooms(count: int, resolution: int, seed: int = 100, robot=None) -> list[np.ndarray]:
    """`count` uint8 [resolution, resolution, 3] frames of random simulated rooms, the person hidden, from
    `robot`'s eye camera (default NICOL) with the room placed as in its recordings (the wall stands behind
    where its people stand: `sim.person_distance`). A robot without an eye camera (NICO, whose EMIL frames
    come from an external camera) gets NICOL's eye, as before robots had their own."""
    if count <= 0:
        return []
    from dirigent.robots import load_robot
    from dirigent.robots.ik import robot_setup
    from dirigent.sim.participants import STANCE_DISTANCE, load_participants, place
    from dirigent.sim.scene import SceneRenderer, scene_style

    robot = robot if robot is not None and robot.camera_link is not None else load_robot("nicol")
    try:
        distance = robot_setup(robot).person_distance
    except ValueError:  # a spec robot without a `sim:` section: where NICOL's people stand
        distance = STANCE_DISTANCE
    people = [place(p, distance) for p in load_participants(None, 10)]
    cam = robot.camera_pose().double().numpy()
    pose = {"l": np.zeros(6), "r": np.zeros(6)}
    frames = []
    for k in range(count):
        style = scene_style("random", np.random.default_rng(seed + k))
        renderer = SceneRenderer(people[k % len(people)], style, cam, resolution)
        frames.append(renderer.render(pose, person_visible=False))
        renderer.close()
    return frames
