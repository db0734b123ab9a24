"""Empty rooms from NICOL's eye: the simulator's scenes with nobody in them.

What `dirigent calibrate` measures the hold on (frames that should be held: nothing to imitate), and what
tests use as unfamiliar scenes. Lives here so that `dirigent.inference` needs nothing of the simulator: the
calibration takes these frames (or a function making them) as an input.
"""

from __future__ import annotations

import numpy as np


def empty_rooms(count: int, resolution: int, seed: int = 100) -> list[np.ndarray]:
    """`count` uint8 [resolution, resolution, 3] frames of random simulated rooms, the person hidden."""
    if count <= 0:
        return []
    from dirigent.robots import load_robot
    from dirigent.sim.participants import load_participants
    from dirigent.sim.scene import SceneRenderer, scene_style

    people = load_participants(None, 10)
    cam = load_robot("nicol").camera_pose().double().numpy()
    pose = {"l": np.zeros(6), "r": np.zeros(6)}
    frames = []
    for k in range(count):
        style = scene_style("random", np.random.default_rng(seed + k))
        renderer = SceneRenderer(people[k % len(people)], style, cam, resolution)
        frames.append(renderer.render(pose, person_visible=False))
    return frames
