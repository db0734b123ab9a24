"""The fair retargeting baseline (`dirigent.inference.retarget_fit`): per-axis gains fitted on training
people, the person's frame, the cross-validated shrink, the JSON fit, and live == offline.

Synthetic people: BlazePose world landmarks whose mirrored shoulder-to-wrist vectors are known, and robot
end effectors that are an exact per-axis affine map of them (plus, where said, an axis that is pure noise)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dirigent.inference.retarget import ROBOT_ARM_FROM
from dirigent.inference.retarget_fit import (
    SHRINKS,
    RetargetFit,
    fit_retarget,
    person_vectors,
    retarget_fair_episode,
    score_fair,
    score_historic,
)

GAIN = {"right": np.array([0.8, 1.3, 1.1]), "left": np.array([0.7, 1.2, 1.0])}
OFFSET = {"right": np.array([0.45, -0.45, 1.12]), "left": np.array([0.45, 0.45, 1.12])}


def world_of(vectors: dict[str, np.ndarray], yaw: float = 0.0) -> np.ndarray:
    """World landmarks [N, 17, 3] (x image right, y down, z away) of a person whose mirrored arm vectors in
    the robot's axes (forward, left, up) are `vectors`, turned by `yaw` about the vertical."""
    n = len(next(iter(vectors.values())))
    w = np.zeros((n, 17, 3))
    w[:, 5], w[:, 6] = [0.18, -0.45, 0.0], [-0.18, -0.45, 0.0]  # the person's left shoulder: image right
    w[:, 11], w[:, 12] = [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]
    for arm, (s, wr) in ROBOT_ARM_FROM.items():
        v = vectors[arm]
        d = np.stack([-v[:, 1], -v[:, 2], -v[:, 0]], axis=1)  # robot axes -> BlazePose's
        w[:, wr] = w[:, s] + d
        w[:, s + 2] = w[:, s] + d / 2  # the elbow half-way
    c, s_ = np.cos(yaw), np.sin(yaw)
    x, z = w[..., 0].copy(), w[..., 2].copy()
    w[..., 0], w[..., 2] = c * x - s_ * z, s_ * x + c * z  # the shoulder line's angle becomes +yaw
    return w


def people(n_people: int = 4, frames: int = 60, noise_x: bool = False, seed: int = 0, bias: float = 0.0):
    """Arrays of `fit_retarget` for n people x 1 episode: ee = OFFSET + GAIN * v, each person turned a little.
    With `noise_x` the depth component the detector reports is noise (uncorrelated with the truth); `bias`
    shifts each person's reported vectors by their own constant (a between-person bias that a pooled slope
    mistakes for motion: the people who reach further also report more)."""
    rng = np.random.default_rng(seed)
    worlds, ees, eps, who = [], [], [], []
    for p in range(n_people):
        t = np.linspace(0, 2 * np.pi, frames)
        true = {a: np.stack([0.1 * np.sin(t + k), 0.12 * np.cos(t + 2 * k), 0.1 * np.sin(2 * t + k)], 1)
                for k, a in enumerate(("right", "left"))}  # fmt: skip
        seen = {a: v.copy() + bias * (p - (n_people - 1) / 2) for a, v in true.items()}
        if noise_x:
            for a in seen:
                seen[a][:, 0] = rng.normal(0, 0.1, frames)
        worlds.append(world_of(seen, yaw=0.1 * (p - 1.5)))
        shift = 0.05 * (p - (n_people - 1) / 2) if bias else 0.0
        ees.append(np.stack([OFFSET[a] + GAIN[a] * (true[a] + shift) for a in ("right", "left")], 1))
        eps += [p] * frames
        who += [f"p{p}"] * frames
    world = np.concatenate(worlds)
    return world, np.ones(len(world), bool), np.concatenate(ees), np.array(eps), np.array(who)


def test_the_person_frame_undoes_the_stance_turn():
    v = {a: np.random.default_rng(1).normal(0, 0.1, (30, 3)) for a in ("right", "left")}
    found = np.ones(30, bool)
    turned = person_vectors(world_of(v, yaw=0.15), found, frame="shoulders")
    camera = person_vectors(world_of(v, yaw=0.15), found, frame="camera")
    for a in v:
        assert np.allclose(turned[a], v[a], atol=1e-9)
        assert not np.allclose(camera[a], v[a], atol=1e-3)  # in the camera's axes the turn stays
    with pytest.raises(ValueError, match="frame must be one of"):
        person_vectors(world_of(v), found, frame="torso")


def test_fit_recovers_known_per_axis_gains(nicol):
    world, found, ee, ep, who = people()
    fit = fit_retarget(
        nicol,
        world,
        found,
        ee,
        ep,
        who,
        fps=15.0,
        frames=("shoulders",),
        normalise=(False,),
        slopes=("pooled",),
    )
    assert fit.frame == "shoulders" and fit.people == ["p0", "p1", "p2", "p3"]
    for a in ("right", "left"):
        assert np.allclose(fit.raw_gain[a], GAIN[a], atol=1e-6)
        assert np.allclose(fit.offset[a], OFFSET[a], atol=1e-6)
    assert fit.shrink == [1.0, 1.0, 1.0]  # exact data: nothing to shrink
    # in the camera's axes the people's turns leak between axes: the cross-validation prefers their frame
    both = fit_retarget(
        nicol, world, found, ee, ep, who, fps=15.0, frames=("camera", "shoulders"), normalise=(False,)
    )
    assert both.frame == "shoulders"
    assert sum(both.cv["shoulders, pooled"]["error_m"]) < sum(both.cv["camera, pooled"]["error_m"])


def test_a_noise_axis_is_shrunk_to_the_training_mean(nicol):
    world, found, ee, ep, who = people(n_people=5, noise_x=True)
    fit = fit_retarget(
        nicol,
        world,
        found,
        ee,
        ep,
        who,
        fps=15.0,
        frames=("shoulders",),
        normalise=(False,),
        slopes=("pooled",),
    )
    assert fit.shrink[0] <= 0.2 and fit.shrink[1] == 1.0 and fit.shrink[2] == 1.0
    for a in ("right", "left"):
        assert abs(fit.gain[a][0]) <= 0.2 * abs(fit.raw_gain[a][0]) + 1e-12
        i = ("right", "left").index(a)
        per_episode = [person_vectors(world[ep == e], found[ep == e], "shoulders")[a] for e in range(5)]
        mean_v = np.concatenate(per_episode).mean(axis=0)
        # the offset is anchored at the training means: the mean vector maps to the mean end effector
        assert np.allclose(np.asarray(fit.offset[a]) + np.asarray(fit.gain[a]) * mean_v, ee[:, i].mean(0))
    cv = fit.cv["shoulders, pooled"]
    assert cv["error_m"][0] < cv["error_m_unshrunk"][0]


def test_fit_json_roundtrip(nicol, tmp_path):
    world, found, ee, ep, who = people(n_people=3)
    fit = fit_retarget(nicol, world, found, ee, ep, who, fps=15.0)
    back = RetargetFit.load(fit.save(tmp_path / "fit.json"))
    assert back == fit and back.to_dict() == json.loads((tmp_path / "fit.json").read_text())
    bad = fit.to_dict() | {"version": 99}
    with pytest.raises(ValueError, match="version 99"):
        RetargetFit.from_dict(bad)


def test_new_person_scored_without_known_poses_and_live_equals_offline(nicol):
    from dirigent.inference.retarget import LiveRetargeter

    world, found, ee, ep, who = people(n_people=4)
    fit = fit_retarget(nicol, world, found, ee, ep, who, fps=15.0)
    new_world, new_found, new_ee, _, _ = people(n_people=1, frames=150, seed=3)
    low, high = (x.numpy() for x in nicol.limits)
    q = retarget_fair_episode(nicol, fit, new_world, new_found, 15.0)
    assert (
        q.shape == (len(new_world), nicol.n_actions) and (q >= low - 1e-6).all() and (q <= high + 1e-6).all()
    )
    actions = np.zeros((len(q), nicol.n_actions), np.float32) + q  # the truth = the offline answer
    m = score_fair(
        nicol, fit, new_world, new_found, actions, np.zeros(len(q)), np.array(["n"] * len(q)), 15.0
    )
    assert m["n_frames"] == len(q) and max(m["axis_error_m"].values()) < 1e-6 and "n" in m["per_participant"]
    hist, scored = score_historic(
        nicol, new_world, new_found, actions, np.zeros(len(q)), np.array(["n"] * len(q)), 15.0
    )
    assert scored.sum() == len(q) - 45 and hist["n_frames"] == len(q) - 45  # its first 3 s calibrate

    class Det:  # frames carry their index in pixel (0, 0)
        def __call__(self, rgb):
            k = int(rgb[0, 0, 0]) + 256 * int(rgb[0, 0, 1])
            return np.full((17, 3), 0.9, np.float32), new_world[k].astype(np.float32)

    rt = LiveRetargeter(nicol, Det(), fps=15.0, calibration_frames=45, fit=fit)
    from dirigent.robots.ik import robot_setup

    box = {a: np.array(b) for a, b in robot_setup(nicol).boxes.items()}
    live = []
    for k in range(len(new_world)):
        f = np.zeros((4, 4, 3), np.uint8)
        f[0, 0, 0], f[0, 0, 1] = k % 256, k // 256
        live.append(rt(f))
    assert rt.calibrated and rt.calibration == "fit" and rt.scale["right"] == fit.gain["right"]
    import torch

    with torch.no_grad():  # after the calibration frames, live follows the offline targets (IK warm-started)
        got = nicol.forward_kinematics(torch.from_numpy(np.stack(live[100:]))).position.numpy()
        want = nicol.forward_kinematics(torch.from_numpy(q[100:])).position.numpy()
    assert np.abs(got - want).max() < 0.02
    assert all(
        ((got[:, i] >= box[a][0] - 0.02) & (got[:, i] <= box[a][1] + 0.02)).all()
        for i, a in enumerate(("right", "left"))
    )
    other = RetargetFit(**{**fit.to_dict(), "robot": "nico"})
    with pytest.raises(ValueError, match="for robot 'nico'"):
        LiveRetargeter(nicol, Det(), fps=15.0, fit=other)


def test_the_within_recording_slope_and_the_calibrated_offsets(nicol):
    import torch

    world, found, ee, ep, who = people(n_people=4, bias=0.1)
    kw = dict(fps=15.0, frames=("shoulders",), normalise=(False,), shrinks=(1.0,))
    pooled = fit_retarget(nicol, world, found, ee, ep, who, slopes=("pooled",), **kw)
    within = fit_retarget(nicol, world, found, ee, ep, who, slopes=("within",), **kw)
    assert within.slope == "within" and np.allclose(within.raw_gain["right"], GAIN["right"], atol=1e-6)
    assert not np.allclose(pooled.raw_gain["right"], GAIN["right"], atol=0.05)  # the biases pull it
    assert fit_retarget(nicol, world, found, ee, ep, who, **{**kw, "shrinks": SHRINKS}).slope == "within"
    # each recording's first frames (known poses) set its offsets: the person's bias is calibrated away
    calib = fit_retarget(nicol, world, found, ee, ep, who, slopes=("within",), calibration_frames=10, **kw)
    key = "shoulders, within"  # the filter's lag stays; the biases go
    assert calib.calibration_frames == 10
    assert all(c < w for c, w in zip(calib.cv[key]["error_m"], within.cv[key]["error_m"], strict=True))
    actions = np.zeros((len(world), nicol.n_actions), np.float32)
    m = score_fair(nicol, calib, world, found, actions, ep, who, 15.0)
    assert m["scored_mask"].sum() == len(world) - 4 * 10 and m["n_frames"] == len(world) - 40
    assert not m["scored_mask"][:10].any() and m["scored_mask"][10:60].all()
    q = retarget_fair_episode(nicol, calib, world[ep == 3], found[ep == 3], 15.0, calib_ee=ee[ep == 3][:10])
    q0 = retarget_fair_episode(nicol, within, world[ep == 3], found[ep == 3], 15.0)
    with torch.no_grad():
        got, got0 = (nicol.forward_kinematics(torch.from_numpy(x)).position.numpy()[20:] for x in (q, q0))
    truth = ee[ep == 3][20:]
    assert np.abs(got - truth).mean() < np.abs(got0 - truth).mean()
