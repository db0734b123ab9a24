import dataclasses

import numpy as np
import pytest

from dirigent.data.keypoints import COCO17, COCO17_ARMS
from dirigent.sim.participants import TORSO_KEYPOINTS
from dirigent.sim.scene import SceneRenderer, lab_style, random_style, scene_style

POSE = {"l": np.array([1.0, 0.4, 0.0, 0.8, 0.1, 0.0]), "r": np.array([0.6, 0.9, 0.2, 0.5, 0.1, 0.0])}


@pytest.fixture(scope="module")
def renderers(robot, people):
    cam = robot.camera_pose().double().numpy()
    # Without sensor noise, so that the person's pixels are exactly those that change.
    styles = [dataclasses.replace(random_style(np.random.default_rng(i)), sensor_noise=0.0) for i in range(2)]
    out = [SceneRenderer(p, s, cam, 96) for p, s in zip(people, styles, strict=True)]
    yield out
    for r in out:
        r.close()


def foreground(r: SceneRenderer, q) -> np.ndarray:
    with_person = r.render(q).astype(int)
    without = r.render(q, person_visible=False).astype(int)
    return np.abs(with_person - without).sum(axis=2) > 12


def test_person_in_view_and_centred(renderers):
    for r in renderers:
        mask = foreground(r, POSE)
        share = mask.mean()
        assert 0.08 < share < 0.6, f"{r.person.name}: person covers {share:.2f} of the frame"
        ys, xs = np.nonzero(mask)
        assert 0.3 < xs.mean() / mask.shape[1] < 0.7
        assert ys.min() > 0, "the head is cut off"  # rows from the top: the whole upper body is in view


def test_keypoints_lie_on_the_person(renderers):
    for r in renderers:
        mask = foreground(r, POSE)
        kp = r.keypoints({s: v[None] for s, v in POSE.items()})[0]
        assert kp.shape == (17, 3)
        upper = [COCO17.index(n) for n in ("nose", *COCO17_ARMS)]
        assert (kp[upper, 2] == 2).all()
        h = mask.shape[0]
        grown = mask.copy()  # allow a pixel or two: keypoints sit on joint centres, near the silhouette
        for _ in range(2):
            grown[1:] |= grown[:-1]
            grown[:-1] |= grown[1:]
            grown[:, 1:] |= grown[:, :-1]
            grown[:, :-1] |= grown[:, 1:]
        for i in upper:
            u, v = kp[i, :2]
            assert grown[min(int(v * h), h - 1), min(int(u * h), h - 1)], COCO17[i]
        # Mirror-view geometry: the person's left side appears on the image's right.
        assert kp[COCO17.index("left_shoulder"), 0] > kp[COCO17.index("right_shoulder"), 0]


def test_different_participants_look_different(renderers):
    a, b = (r.render(POSE).astype(float) for r in renderers)
    assert np.abs(a - b).mean() > 10


def test_arms_move_the_image(renderers):
    r = renderers[0]
    q2 = {"l": POSE["l"] + [0.8, 0.3, 0, -0.5, 0, 0], "r": POSE["r"]}
    assert (foreground(r, POSE) ^ foreground(r, q2)).mean() > 0.01


def test_keypoint_depth_back_projects_to_the_body(renderers):
    """(u, v) and the optical-axis depth recover the 3D keypoints: torso distances match the participant's."""
    q = {s: v[None] for s, v in POSE.items()}
    for r in renderers:
        kp, depth = r.keypoints_with_depth(q)
        assert np.array_equal(kp, r.keypoints(q)) and depth.shape == (1, 17)
        f = 1.0 / (2.0 * np.tan(np.radians(r.style.fovy) / 2.0))
        z = depth[0]
        rel = np.stack([(kp[0, :, 0] - 0.5) * z / f, (kp[0, :, 1] - 0.5) * z / f, z], axis=-1)
        torso = dict(zip(TORSO_KEYPOINTS, r.person.torso_keypoints, strict=True))
        for a, b in (("left_hip", "right_hip"), ("nose", "left_hip"), ("left_eye", "right_hip")):
            want = np.linalg.norm(torso[a] - torso[b])
            got = np.linalg.norm(rel[COCO17.index(a)] - rel[COCO17.index(b)])
            assert abs(got - want) < 1e-6, (r.person.name, a, b, got, want)


def test_sensor_noise_is_present_and_reproducible(robot, people):
    cam = robot.camera_pose().double().numpy()
    style = random_style(np.random.default_rng(5))
    assert style.sensor_noise > 0
    a, b = (SceneRenderer(people[0], style, cam, 64) for _ in range(2))
    clean = SceneRenderer(people[0], dataclasses.replace(style, sensor_noise=0.0), cam, 64)
    try:
        fa, fb, fc = a.render(POSE), b.render(POSE), clean.render(POSE)
        np.testing.assert_array_equal(fa, fb)  # same seed, same noise
        diff = fa.astype(float) - fc
        assert 0.5 * style.sensor_noise < diff.std() < 1.5 * style.sensor_noise
        assert not np.array_equal(a.render(POSE), fa), "every frame gets new noise"
    finally:
        for r in (a, b, clean):
            r.close()


def test_lab_scene_is_one_room():
    a, b = lab_style(np.random.default_rng(0)), lab_style(np.random.default_rng(1))
    assert dataclasses.replace(a, noise_seed=0) == dataclasses.replace(b, noise_seed=0)
    assert scene_style("random", np.random.default_rng(0)) != scene_style("random", np.random.default_rng(1))
    with pytest.raises(ValueError, match="unknown scene"):
        scene_style("garden", np.random.default_rng(0))


def test_sway_moves_the_rendered_body_and_its_keypoints_together(renderers):
    r = renderers[0]
    lean = dict(POSE, sway=np.array([0.0, 0.08]))  # sideways: the image shows it best
    a, b = foreground(r, POSE), foreground(r, lean)
    shift_px = np.nonzero(b)[1].mean() - np.nonzero(a)[1].mean()
    kp_a = r.keypoints({k: v[None] for k, v in POSE.items()})[0]
    kp_b = r.keypoints({k: v[None] for k, v in lean.items()})[0]
    head = [COCO17.index(n) for n in ("nose", "left_shoulder", "right_shoulder")]
    kp_shift = (kp_b[head, 0] - kp_a[head, 0]).mean() * a.shape[1]
    assert abs(kp_shift) > 1.0 and np.sign(kp_shift) == np.sign(shift_px)
