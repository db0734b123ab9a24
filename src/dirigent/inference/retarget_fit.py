"""The fair retargeting baseline (`retarget_fair`): BlazePose 3D + per-axis gains fitted on the training
people + posture IK, what a practitioner would build from the same recordings DIRIGENt trains on.

`dirigent.inference.retarget` keeps the study's historic row (`retarget`: one gain for all axes from median
lengths, an offset from each recording's first 3 s with known robot poses, targets clipped to the box
+-0.1 m, landmarks in the camera's axes). This one differs where a practitioner's would:

- the person's frame: each frame's landmarks are turned about the vertical so that the person's shoulder
  (or hip) line is lateral, with the angle of the recording's first `person_frames` frames with a person
  (their median: the person's stance, not their arm motion); `frame="camera"` keeps the camera's axes;
- optionally (`normalise`) the vectors are divided by the person's arm length (median over the same
  frames; pose-independent, so no known pose is needed);
- per robot arm and per axis (forward, lateral, up) a gain, least squares of the robot's end-effector
  position on the person's mirrored shoulder-to-wrist vector over the training people's frames (their
  robot poses are known), and an offset anchored at the training people's means (an axis with gain 0
  answers the training mean, as the mean pose does);
- the gains are shrunk towards 0 per axis by a factor chosen by leave-one-person-out cross-validation on
  the training people (the error of each held-out training person, targets filtered and clipped as
  deployed); the person's frame and the normalisation are chosen the same way;
- targets are clipped to the robot's work box (`robot_setup(robot).boxes`), then the posture IK and the
  One-Euro filter of `retarget` (filtered before clipping, as there).

A new person then needs no calibration frames with known poses: only their first `person_frames` frames
with a person (their landmarks alone, any pose), which is what `LiveRetargeter` already waits for. The fit is
a small JSON object (`RetargetFit.save` / `load`) that `dirigent imitate --method retarget --retarget-fit
FIT.json` reuses. Cached detections and the demo report's row: `dirigent.inference.retarget_report`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.inference.retarget import (
    L_SHOULDER,
    R_SHOULDER,
    ROBOT_ARM_FROM,
    OneEuro,
    arm_lengths,
    score_joints,
    targets_to_joints,
)

L_HIP, R_HIP = 11, 12
FRAMES = ("camera", "shoulders", "hips")
"""Which line of the person's body is turned to be lateral (camera: none, the historic row's axes)."""
SHRINKS = tuple(np.round(np.linspace(0.0, 1.0, 11), 2).tolist())
"""Candidate shrink factors of the least-squares gains (per axis), chosen by cross-validation."""
PERSON_FRAMES = 45
"""Frames with a person whose median stance angle / arm length fixes the person's frame (3 s at 15 Hz)."""
FIT_VERSION = 1


def _expanding_median(x: np.ndarray, ok: np.ndarray, first: int) -> np.ndarray:
    """Per frame t, the median of x over the frames with a person up to t, at most the first `first` of
    them (causal: what a live stream knows then); frames before the first person get the first value."""
    idx = np.flatnonzero(ok)
    out = np.zeros(len(x))
    if len(idx) == 0:
        return out
    vals = x[idx[:first]]
    med = np.array([np.median(vals[: k + 1]) for k in range(len(vals))])
    # frame t uses the count of person frames seen up to t (capped at `first`)
    seen = np.clip(np.cumsum(ok) - 1, 0, len(vals) - 1)
    return med[seen]


def stance_angle(world: np.ndarray, frame: str) -> np.ndarray:
    """The angle [N] (rad) about BlazePose's vertical of the person's shoulder or hip line in each frame."""
    a, b = (L_SHOULDER, R_SHOULDER) if frame == "shoulders" else (L_HIP, R_HIP)
    d = world[:, a] - world[:, b]  # the person's left minus right: image right (+x) when facing the camera
    return np.arctan2(d[:, 2], d[:, 0])


def person_vectors(
    world: np.ndarray,
    found: np.ndarray,
    frame: str = "shoulders",
    normalise: bool = False,
    person_frames: int = PERSON_FRAMES,
) -> dict[str, np.ndarray]:
    """Per robot arm, the mirrored shoulder-to-wrist vector [N, 3] in the robot's axes (forward, left, up),
    in the person's frame (module docstring) for one recording's world landmarks [N, 17, 3]."""
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
    w = np.asarray(world, dtype=np.float64)
    if frame != "camera":
        phi = _expanding_median(stance_angle(w, frame), found, person_frames)
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        x, z = w[..., 0], w[..., 2]
        w = np.stack([c * x + s * z, w[..., 1], -s * x + c * z], axis=-1)  # rotate by -phi about y
    lengths = arm_lengths(w) if normalise else None
    out = {}
    for arm, (s_, wr) in ROBOT_ARM_FROM.items():
        v = w[:, wr] - w[:, s_]
        v = np.stack([-v[:, 2], -v[:, 0], -v[:, 1]], axis=1)
        if lengths is not None:
            v = v / np.maximum(_expanding_median(lengths[arm], found, person_frames), 0.1)[:, None]
        out[arm] = v
    return out


def hold_last(x: np.ndarray, found: np.ndarray) -> np.ndarray:
    """Frames without a person keep the last found value (the first found before any)."""
    x = np.array(x, dtype=np.float64)
    idx = np.flatnonzero(found)
    if len(idx) == 0:
        return x
    last = x[idx[0]].copy()
    for t in range(len(x)):
        if found[t]:
            last = x[t]
        else:
            x[t] = last
    return x


@dataclasses.dataclass
class RetargetFit:
    """The fitted mapping: target = offset + gain * vector (per arm, per axis, the robot's base frame)."""

    robot: str
    gain: dict[str, list[float]]
    """arm -> [3] gains after the shrink."""
    offset: dict[str, list[float]]
    """arm -> [3] (m): the training mean of the end effector minus gain x the training mean vector."""
    raw_gain: dict[str, list[float]]
    """arm -> [3] least-squares gains before the shrink."""
    shrink: list[float]
    """[3] the factor per axis (forward/depth, lateral, up) applied to the least-squares gains."""
    frame: str = "shoulders"
    normalise: bool = False
    slope: str = "pooled"
    calibration_frames: int = 0
    """0: a new person needs no known pose (the offsets above); else each recording's offsets come from its
    first this many frames with known robot poses (the historic row's calibration), which are not scored."""
    person_frames: int = PERSON_FRAMES
    people: list[str] = dataclasses.field(default_factory=list)
    """The training people it was fitted on."""
    n_frames: int = 0
    cv: dict[str, Any] = dataclasses.field(default_factory=dict)
    """The cross-validation: per (frame, normalise) the held-out error per axis at the chosen shrink."""
    version: int = FIT_VERSION

    def vectors(
        self, world: np.ndarray, found: np.ndarray, person_frames: int | None = None
    ) -> dict[str, np.ndarray]:
        """`person_vectors` with the fit's choices (`person_frames`: the fit's unless given)."""
        n = self.person_frames if person_frames is None else person_frames
        return person_vectors(world, found, self.frame, self.normalise, n)

    def targets(self, vectors: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Unclipped, unfiltered targets [N, 3] per arm of the fit's arms."""
        return {a: np.asarray(self.offset[a]) + np.asarray(self.gain[a]) * vectors[a] for a in self.gain}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RetargetFit:
        if d.get("version", FIT_VERSION) != FIT_VERSION:
            raise ValueError(f"retarget fit version {d.get('version')}; this dirigent reads {FIT_VERSION}")
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    def save(self, path: str | Path) -> Path:
        from dirigent.utils.io import write_json_atomic

        write_json_atomic(Path(path), self.to_dict())
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> RetargetFit:
        return cls.from_dict(json.loads(Path(path).read_text()))


def least_squares_gains(v: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per axis the slope of y [N, 3] on v [N, 3] (one regressor per axis) and the two means."""
    mv, my = v.mean(axis=0), y.mean(axis=0)
    dv = v - mv
    return (dv * (y - my)).sum(axis=0) / np.maximum((dv**2).sum(axis=0), 1e-12), mv, my


def _box(robot: Any, arm: str) -> tuple[np.ndarray, np.ndarray]:
    from dirigent.robots.ik import robot_setup

    lo, hi = (np.array(b, dtype=np.float64) for b in robot_setup(robot).boxes[arm])
    return lo, hi


def _filtered(targets: np.ndarray, episode: np.ndarray, fps: float) -> np.ndarray:
    """One-Euro filter of targets [N, ...] per episode (frames in time order within each)."""
    out = np.empty_like(targets)
    for e in np.unique(episode):
        m = episode == e
        out[m] = OneEuro(1.0 / fps).filter(targets[m])
    return out


SLOPES = ("pooled", "within")
"""How the gains are fitted: over all training frames (pooled), or within each recording (its means taken
out: the slope of the motion, free of between-person offsets)."""


def _gains(v: np.ndarray, y: np.ndarray, episode: np.ndarray, slope: str) -> tuple[np.ndarray, ...]:
    """(gains [3], mean vector [3], mean end effector [3]) of `least_squares_gains`, `slope` as in SLOPES."""
    if slope == "pooled":
        return least_squares_gains(v, y)
    dv, dy = v.copy(), y.copy()
    for e in np.unique(episode):
        m = episode == e
        dv[m] -= v[m].mean(axis=0)
        dy[m] -= y[m].mean(axis=0)
    g = (dv * dy).sum(axis=0) / np.maximum((dv**2).sum(axis=0), 1e-12)
    return g, v.mean(axis=0), y.mean(axis=0)


def _predict(
    sg: np.ndarray, mv: np.ndarray, my: np.ndarray, v: np.ndarray, ee: np.ndarray, episode: np.ndarray, c: int
) -> tuple[np.ndarray, np.ndarray]:
    """Targets [n, G, 3] for gains sg [G, 3] and which frames are scored: offsets anchored at the training
    means (c = 0), or per recording the mean residual of its first c frames (known poses), not scored."""
    t = sg * v[:, None, :]
    keep = np.ones(len(v), bool)
    if c == 0:
        return t + (my - sg * mv), keep
    for e in np.unique(episode):
        idx = np.flatnonzero(episode == e)
        k = max(1, min(c, len(idx) // 2))
        t[idx] += (ee[idx[:k]][:, None, :] - t[idx[:k]]).mean(axis=0)
        keep[idx[:k]] = False
    return t, keep


def fit_retarget(
    robot: Any,
    world: np.ndarray,
    found: np.ndarray,
    ee: np.ndarray,
    episode: np.ndarray,
    person: np.ndarray,
    fps: float,
    frames: tuple[str, ...] = FRAMES,
    normalise: tuple[bool, ...] = (False, True),
    slopes: tuple[str, ...] = SLOPES,
    shrinks: tuple[float, ...] = SHRINKS,
    person_frames: int = PERSON_FRAMES,
    calibration_frames: int = 0,
) -> RetargetFit:
    """Fit on the training people's frames: world landmarks [N, 17, 3], whether a person was found [N], the
    robot's end-effector positions [N, arms, 3] (its known poses), episode and person per frame (frames of
    an episode contiguous and in time order). The person's frame, the normalisation, the slope and the
    per-axis shrink are chosen by leave-one-person-out cross-validation (mean absolute error of the held-out
    person's filtered, clipped targets; both arms); the gains are then refitted on everyone. With
    `calibration_frames` > 0 a new recording's offsets come from its first frames with known robot poses (the
    historic row's calibration), chosen and scored the same way."""
    found = np.asarray(found, dtype=bool)
    people = sorted(set(np.asarray(person).tolist()))
    arms = list(robot.arms)
    grid = np.asarray(shrinks, dtype=np.float64)
    cv: dict[str, Any] = {}
    best: tuple[float, str, bool, str, np.ndarray] | None = None
    cache: dict[tuple[str, bool], dict[str, np.ndarray]] = {}
    for frame in frames:
        for norm in normalise:
            vec = {a: np.zeros((len(world), 3)) for a in arms}
            for e in np.unique(episode):
                m = episode == e
                v = person_vectors(world[m], found[m], frame, norm, person_frames)
                for a in arms:
                    vec[a][m] = hold_last(v[a], found[m])
            cache[(frame, norm)] = vec
            for slope in slopes if len(people) > 1 else ():
                err = np.zeros((len(grid), 3))  # summed over held-out people (each counts once) and arms
                for p in people:
                    tr, te = (person != p) & found, person == p
                    for i, a in enumerate(arms):
                        g, mv, my = _gains(vec[a][tr], ee[tr, i], episode[tr], slope)
                        t, keep = _predict(grid[:, None] * g, mv, my, vec[a][te], ee[te, i], episode[te],
                                           calibration_frames)  # fmt: skip
                        t = _filtered(t, episode[te], fps)
                        lo, hi = _box(robot, a)
                        err += np.abs(np.clip(t, lo, hi) - ee[te, i][:, None, :])[keep].mean(axis=0)
                err /= len(people) * len(arms)
                k = err.argmin(axis=0)
                chosen = err[k, np.arange(3)]
                cv[f"{frame}{'+normalised' if norm else ''}, {slope}"] = {
                    "shrink": grid[k].tolist(),
                    "error_m": chosen.tolist(),
                    "error_m_unshrunk": err[-1].tolist() if grid[-1] == 1.0 else None,
                }
                if best is None or chosen.sum() < best[0]:
                    best = (float(chosen.sum()), frame, norm, slope, grid[k])
    if best is None:  # one person: nothing to cross-validate; the first option, unshrunk
        best = (float("nan"), frames[0], normalise[0], slopes[0], np.ones(3))
    _, frame, norm, slope, shrink = best
    vec = cache[(frame, norm)]
    gain, offset, raw = {}, {}, {}
    for i, a in enumerate(arms):
        g, mv, my = _gains(vec[a][found], ee[found, i], episode[found], slope)
        raw[a] = g.tolist()
        gain[a] = (shrink * g).tolist()
        offset[a] = (my - shrink * g * mv).tolist()
    return RetargetFit(
        robot=robot.name,
        gain=gain,
        offset=offset,
        raw_gain=raw,
        shrink=np.asarray(shrink).tolist(),
        frame=frame,
        normalise=bool(norm),
        slope=slope,
        calibration_frames=calibration_frames,
        person_frames=person_frames,
        people=people,
        n_frames=int(found.sum()),
        cv=cv,
    )


def _detections(meta: Any, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from dirigent.data.keypoints import DETECTED_3D_KEY, DETECTED_KEY

    world = meta.read_column(DETECTED_3D_KEY).reshape(-1, 17, 3)[frames]
    kp = meta.read_column(DETECTED_KEY).reshape(-1, 17, 3)[frames]
    found = (kp[:, :, 2].max(axis=1) > 0) & np.any(world.reshape(len(frames), -1) != 0, axis=1)
    return world, found


def fit_on_dataset(meta: Any, frames: np.ndarray, **kw: Any) -> RetargetFit:
    """`fit_retarget` on these frames (global indices) of a dataset with `dirigent data detect-poses`."""
    import torch

    from dirigent.data.meta import dataset_robot

    robot = dataset_robot(meta)
    frames = np.sort(np.asarray(frames))
    world, found = _detections(meta, frames)
    actions = torch.from_numpy(meta.read_column("action").astype(np.float32)[frames])
    with torch.no_grad():
        ee = robot.forward_kinematics(actions).position.numpy().astype(np.float64)
    return fit_retarget(
        robot, world, found, ee, meta.frame_episode[frames], meta.frame_participant[frames], meta.fps, **kw
    )


def retarget_fair_episode(
    robot: Any,
    fit: RetargetFit,
    world: np.ndarray,
    found: np.ndarray,
    fps: float,
    calib_ee: np.ndarray | None = None,
) -> np.ndarray:
    """Joint values [N, n] of one recording (world landmarks [N, 17, 3] in time order). `calib_ee` [c, arms,
    3]: the robot's end effectors on its first c frames, which then set the offsets (a fit with
    `calibration_frames`); without it the fit's own offsets (no known pose)."""
    vec = {a: hold_last(v, found) for a, v in fit.vectors(world, found).items()}
    targets = fit.targets(vec)
    if calib_ee is not None and len(calib_ee):
        c = len(calib_ee)
        for i, a in enumerate(robot.arms):
            g = np.asarray(fit.gain[a])
            targets[a] = (calib_ee[:, i] - g * vec[a][:c]).mean(axis=0) + g * vec[a]
    return targets_to_joints(robot, {a: targets[a] for a in robot.arms}, fps)


def score_fair(
    robot: Any,
    fit: RetargetFit,
    world: np.ndarray,
    found: np.ndarray,
    actions: np.ndarray,
    episode: np.ndarray,
    person: np.ndarray,
    fps: float,
) -> dict[str, Any]:
    """The paper's metrics (`compute_metrics`, per participant too) of the fitted retargeting on frames with
    world landmarks [N, 17, 3], found [N], the robot's joint values [N, n], episode and person per frame
    (each episode contiguous, in time order). Every frame is scored but, with a calibrating fit, each
    recording's first frames (`scored_mask` says which)."""
    import torch

    if fit.robot != robot.name:
        raise ValueError(f"the retarget fit is for robot {fit.robot!r}, the data's is {robot.name!r}")
    if len(world) == 0:
        raise ValueError("retarget_fair: no test frames")
    actions = np.asarray(actions, dtype=np.float32)
    preds = np.zeros((len(world), robot.n_actions), np.float32)
    scored = np.ones(len(world), bool)
    ee = None
    if fit.calibration_frames:
        with torch.no_grad():
            ee = robot.forward_kinematics(torch.from_numpy(actions)).position.numpy().astype(np.float64)
    for e in np.unique(episode):
        idx = np.flatnonzero(episode == e)
        calib = None
        if ee is not None:  # the recording's first frames with known poses set its offsets, unscored
            k = max(1, min(fit.calibration_frames, len(idx) // 2))
            calib, scored[idx[:k]] = ee[idx[:k]], False
        preds[idx] = retarget_fair_episode(robot, fit, world[idx], found[idx], fps, calib)
    people = [str(x) for x in np.asarray(person)[scored]]
    metrics = score_joints(robot, preds[scored], actions[scored], people)
    metrics["fit"] = {k: v for k, v in fit.to_dict().items() if k != "cv"}
    metrics["scored_mask"] = scored  # which frames were scored (all without calibration frames)
    return metrics


def evaluate_fair(meta: Any, test: np.ndarray, fit: RetargetFit) -> dict[str, Any]:
    """`score_fair` on the frames `test` (global indices) of a dataset with `dirigent data detect-poses`."""
    from dirigent.data.meta import dataset_robot

    test = np.sort(np.asarray(test))
    world, found = _detections(meta, test)
    actions = meta.read_column("action").astype(np.float32)[test]
    return score_fair(
        dataset_robot(meta), fit, world, found, actions, meta.frame_episode[test],
        meta.frame_participant[test], meta.fps,
    )  # fmt: skip


def deterministic_sd() -> dict[str, Any]:
    """The seeds' sd of a row without seeds (deterministic): 0 (`dirigent.study_claims`)."""
    return {
        "joint_mse": 0.0,
        "cartesian_mse": 0.0,
        "ee_error_m": 0.0,
        "axis_error_m": dict.fromkeys("xyz", 0.0),
    }


def score_historic(
    robot: Any,
    world: np.ndarray,
    found: np.ndarray,
    actions: np.ndarray,
    episode: np.ndarray,
    person: np.ndarray,
    fps: float,
    calibration_s: float = 3.0,
) -> tuple[dict[str, Any], np.ndarray]:
    """The study's historic `retarget` row on the same arrays as `score_fair`: per episode its first
    `calibration_s` (known robot poses) calibrate, the rest is scored. Returns (metrics, scored mask)."""

    from dirigent.inference.retarget import retarget_episode

    want = max(2, int(round(calibration_s * fps)))
    preds = np.zeros((len(world), robot.n_actions), np.float32)
    scored = np.zeros(len(world), bool)
    for e in np.unique(episode):
        idx = np.flatnonzero(episode == e)
        c = min(want, len(idx) // 2)
        if c < 2:
            continue
        q = retarget_episode(robot, world[idx], found[idx].astype(float), actions[idx[:c]], fps)
        preds[idx[c:]], scored[idx[c:]] = q[c:], True
    people = [str(x) for x in np.asarray(person)[scored]]
    return score_joints(robot, preds[scored], np.asarray(actions)[scored], people), scored
