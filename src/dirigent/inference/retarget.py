"""Pose detection + retargeting + IK, what practitioners use instead of a learned model (the study's
`retarget` row; no training).

Per frame, BlazePose's 3D world landmarks (`dirigent data detect-poses`) give each of the person's arms as a
shoulder-to-wrist vector. The person mirrors the robot (the robot's right arm is copied by the person's
left), so each vector is turned into the robot's base frame as a mirror image: towards the camera = the
robot's forward (+x), image right = the robot's right (-y), up = up. A per-person calibration on the first
seconds of a recording (frames where the robot's pose is known, as a user would calibrate with a few poses)
sets, per robot arm, the scale (the robot's shoulder-to-hand distance over the person's shoulder-to-wrist
length, medians) and an offset (the mean residual): target = robot shoulder + scale x vector + offset.
The rest of the recording is then retargeted: targets -> the DIRI simulator's posture IK
(the posture preference of the robot's own demonstrations) -> a One-Euro filter over time -> joint values
inside the limits. The hands keep their relaxed posture.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

# COCO-17 indices
L_SHOULDER, R_SHOULDER, L_WRIST, R_WRIST = 5, 6, 9, 10
ROBOT_ARM_FROM = {"right": (L_SHOULDER, L_WRIST), "left": (R_SHOULDER, R_WRIST)}
"""Robot arm -> the person's (shoulder, wrist) that imitates it (mirror)."""


def arm_vectors(world: np.ndarray) -> dict[str, np.ndarray]:
    """BlazePose world landmarks [N, 17, 3] (x image-right, y down, z away from the camera) -> per robot arm
    the mirrored shoulder-to-wrist vector [N, 3] in the robot's axes (forward, left, up)."""
    out = {}
    for arm, (s, w) in ROBOT_ARM_FROM.items():
        v = world[:, w] - world[:, s]
        out[arm] = np.stack([-v[:, 2], -v[:, 0], -v[:, 1]], axis=1)
    return out


class OneEuro:
    """The One-Euro filter (Casiez et al. 2012) for samples every `dt` seconds: `step(x)` filters one sample
    (state kept between calls, as live), `filter(xs)` a whole sequence [T, D] from a fresh state."""

    def __init__(self, dt: float, min_cutoff: float = 1.0, beta: float = 0.5, d_cutoff: float = 1.0) -> None:
        self.dt, self.min_cutoff, self.beta, self.d_cutoff = dt, min_cutoff, beta, d_cutoff
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._dx: np.ndarray | float = 0.0

    def _alpha(self, cutoff: np.ndarray | float) -> np.ndarray | float:
        tau = 1.0 / (2 * np.pi * np.asarray(cutoff))
        return 1.0 / (1.0 + tau / self.dt)

    def step(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self._prev is None:
            self._prev = x.copy()
            return self._prev.copy()
        a_d = self._alpha(self.d_cutoff)
        self._dx = a_d * (x - self._prev) / self.dt + (1 - a_d) * self._dx
        a = self._alpha(self.min_cutoff + self.beta * np.abs(self._dx))
        self._prev = a * x + (1 - a) * self._prev
        return self._prev.copy()

    def filter(self, xs: np.ndarray) -> np.ndarray:
        self.reset()
        return np.stack([self.step(x) for x in xs]) if len(xs) else np.asarray(xs, dtype=np.float64)

    __call__ = filter


def calibrate_arm(vectors: np.ndarray, rel: np.ndarray) -> tuple[float, np.ndarray]:
    """(scale, offset) with rel ~ scale * vectors + offset: the scale from median lengths, the offset the mean
    residual."""
    length = np.median(np.linalg.norm(vectors, axis=1))
    scale = float(np.median(np.linalg.norm(rel, axis=1)) / max(length, 1e-6))
    return scale, (rel - scale * vectors).mean(axis=0)


def retarget_episode(
    robot: Any, world: np.ndarray, scores: np.ndarray, calib_q: np.ndarray, fps: float
) -> np.ndarray:
    """Joint values [N, n] for one recording: world landmarks [N, 17, 3] and detection scores [N] of its
    frames; calib_q [C, n]: the robot's joint values on its first C frames (the calibration)."""
    from dirigent.robots.ik import link_origins, robot_setup

    n = len(world)
    c = len(calib_q)
    with torch.no_grad():
        ee = robot.forward_kinematics(torch.from_numpy(calib_q.astype(np.float32))).position.numpy()
    vectors = arm_vectors(world)
    found = scores > 0
    setup = robot_setup(robot)
    shoulders = link_origins(robot, [setup.shoulder_link[a] for a in robot.arms])
    per_arm: dict[str, np.ndarray] = {}
    for i, arm in enumerate(robot.arms):
        ok = found[:c]
        shoulder = shoulders[setup.shoulder_link[arm]]
        if ok.sum() >= 2:
            scale, offset = calibrate_arm(vectors[arm][:c][ok], ee[ok, i] - shoulder)
            targets = shoulder + scale * vectors[arm] + offset
        else:  # nobody found while calibrating: the calibration frames' mean position
            targets = np.repeat(ee[:, i].mean(0, keepdims=True), n, axis=0)
        # Frames without a person: hold the last found target (the robot would).
        last = targets[0]
        for t in range(n):
            if found[t]:
                last = targets[t]
            else:
                targets[t] = last
        per_arm[arm] = targets
    return targets_to_joints(robot, per_arm, fps, margin=0.1)


def targets_to_joints(
    robot: Any, targets: dict[str, np.ndarray], fps: float, margin: float = 0.0
) -> np.ndarray:
    """Joint values [N, n] from each arm's hand targets [N, 3] (time order): a One-Euro filter, the work box
    grown by `margin` (m) as the clip, the posture IK, the hands at rest, the joint limits."""
    from dirigent.robots.ik import arm_ik, robot_setup

    setup = robot_setup(robot)
    q = np.zeros((len(next(iter(targets.values()))), robot.n_actions))
    for arm, t in targets.items():
        ik = arm_ik(robot, arm)
        lo, hi = (np.array(b, dtype=np.float64) for b in setup.boxes[arm])
        t = np.clip(OneEuro(1.0 / fps).filter(t), lo - margin, hi + margin)
        rest, rot = ik.recording_posture(np.zeros(ik.dof), np.zeros(3))
        q[:, ik.idx], _ = ik.solve(t, rest, rot)
        hands = robot.hand_motor_indices(arm)
        if hands:
            q[:, hands] = setup.hand_rest
    low, high = (x.numpy().astype(np.float64) for x in robot.limits)
    return np.clip(q, low, high).astype(np.float32)


def score_joints(robot: Any, preds: np.ndarray, trues: np.ndarray, people: list[str]) -> dict[str, Any]:
    """The paper's metrics (`compute_metrics`, per participant too) of predicted joint values [N, n]."""
    from dirigent.evaluation.metrics import compute_metrics

    p, t = (torch.from_numpy(np.asarray(x, dtype=np.float32)) for x in (preds, trues))
    with torch.no_grad():
        return compute_metrics(
            robot.normalize(p),
            robot.normalize(t),
            robot.forward_kinematics(p).position,
            robot.forward_kinematics(t).position,
            list(robot.arms),
            list(people),
            [i for a in robot.arms for i in robot.arm_joint_indices(a)],
        )


CALIBRATION_SECONDS = 3.0


def evaluate_retarget(
    meta: Any, test: np.ndarray, calibration_s: float = CALIBRATION_SECONDS
) -> dict[str, Any]:
    """The paper's metrics of retargeting on the frames `test` (global indices), per episode: its first
    `calibration_s` seconds calibrate, the rest are scored."""
    from dirigent.data.keypoints import DETECTED_3D_KEY, DETECTED_KEY
    from dirigent.data.meta import dataset_robot

    robot = dataset_robot(meta)
    actions = meta.read_column("action").astype(np.float32)
    world = meta.read_column(DETECTED_3D_KEY).reshape(-1, 17, 3)
    scores = meta.read_column(DETECTED_KEY).reshape(-1, 17, 3)[:, :, 2].max(axis=1)
    test = np.sort(np.asarray(test))
    want = max(2, int(round(calibration_s * meta.fps)))
    preds, trues, people = [], [], []
    for e in np.unique(meta.frame_episode[test]):
        frames = test[meta.frame_episode[test] == e]
        c = min(want, len(frames) // 2)  # short recordings: calibrate on their first half
        if c < 2:
            continue
        q = retarget_episode(robot, world[frames], scores[frames], actions[frames[:c]], meta.fps)
        preds.append(q[c:])
        trues.append(actions[frames[c:]])
        people += [str(meta.frame_participant[frames[0]])] * (len(frames) - c)
    if not preds:
        raise ValueError("retarget: no test episode of at least 4 frames")
    metrics = score_joints(robot, np.concatenate(preds), np.concatenate(trues), people)
    metrics["calibration_s"] = calibration_s
    return metrics


CALIBRATIONS = ("workspace", "arm_length")


def arm_lengths(world: np.ndarray) -> dict[str, np.ndarray]:
    """Per robot arm, the imitating person's arm length (shoulder-elbow + elbow-wrist, m) [N] from BlazePose
    world landmarks [N, 17, 3]: independent of the pose, so a live stream calibrates without known poses."""
    elbow = {L_SHOULDER: 7, R_SHOULDER: 8}
    out = {}
    for arm, (s, w) in ROBOT_ARM_FROM.items():
        e = elbow[s]
        out[arm] = np.linalg.norm(world[:, e] - world[:, s], axis=1) + np.linalg.norm(
            world[:, w] - world[:, e], axis=1
        )
    return out


class LiveRetargeter:
    """Pose detection + retargeting + IK on a live stream (`dirigent imitate --method retarget`), frame by
    frame: `retargeter(rgb)` -> joint values [n] (float32, inside the limits).

    No robot poses are known live, so the calibration uses the first `calibration_frames` frames with a
    person and the robot's geometry only; targets = robot shoulder + scale x the mirrored shoulder-to-wrist
    vector + offset, per arm:
    - workspace (default): the person's median reach maps to the distance from the robot's shoulder to the
      centre of its work box, and their mean arm vector over those frames to that centre (the person starts
      in a neutral pose);
    - arm_length: scale = the robot's arm length (shoulder -> elbow -> wrist -> end effector at joint zero)
      over the person's (shoulder-elbow + elbow-wrist), no offset.
    - fit: a `dirigent.inference.retarget_fit.RetargetFit` (`fit=`, fitted on training people with known
      poses): those frames only fix the person's frame (stance angle, arm length); targets = the fit's
      per-axis gains and offsets, clipped to the work box (the study's `retarget_fair` row, live).
    Until then, and while nobody is found before that, the robot keeps its rest posture; later frames without
    a person keep the last target. Each frame's IK starts from the last frame's solution (a few iterations:
    what makes it live; the first one is a full solve from the rest posture)."""

    steps = None  # no denoising steps (the imitate summary reports the model's)

    def __init__(
        self,
        robot: Any,
        detector: Any,
        fps: float,
        calibration_frames: int = 15,
        min_cutoff: float = 1.0,
        beta: float = 0.5,
        calibration: str = "workspace",
        fit: Any = None,
    ) -> None:
        from dirigent.robots.ik import arm_ik, link_origins, robot_setup

        if calibration_frames < 1:
            raise ValueError("calibration_frames must be >= 1")
        if calibration not in CALIBRATIONS:
            raise ValueError(f"calibration must be one of {CALIBRATIONS}, got {calibration!r}")
        if fit is not None and fit.robot != robot.name:
            raise ValueError(f"the retarget fit is for robot {fit.robot!r}, not {robot.name!r}")
        self.robot, self.detector, self.calibration_frames = robot, detector, calibration_frames
        self.fit = fit
        self.calibration = "fit" if fit is not None else calibration
        self.action_names = list(robot.action_names)
        self.setup = robot_setup(robot)
        self.arms = list(robot.arms)
        self.iks = {arm: arm_ik(robot, arm) for arm in self.arms}
        points = [p for arm in self.arms for p in self.setup.arm_points[arm][:3]]
        origins = link_origins(robot, points)
        with torch.no_grad():
            ee0 = robot.forward_kinematics(torch.zeros(1, robot.n_actions)).position[0].numpy()
        self.shoulder, self.robot_length = {}, {}
        for i, arm in enumerate(self.arms):
            s, e, w = (origins[p] for p in self.setup.arm_points[arm][:3])
            self.shoulder[arm] = s
            self.robot_length[arm] = float(
                np.linalg.norm(e - s) + np.linalg.norm(w - e) + np.linalg.norm(ee0[i] - w)
            )
        self.rest = {
            arm: self.iks[arm].recording_posture(np.zeros(self.iks[arm].dof), np.zeros(3))
            for arm in self.arms
        }
        self.filters = {arm: OneEuro(1.0 / fps, min_cutoff=min_cutoff, beta=beta) for arm in self.arms}
        low, high = (x.numpy().astype(np.float64) for x in robot.limits)
        self.low, self.high = low, high
        q0 = np.zeros(robot.n_actions)
        for arm in self.arms:
            q0[self.iks[arm].idx] = self.rest[arm][0].numpy()
            hands = robot.hand_motor_indices(arm)
            if hands:
                q0[hands] = self.setup.hand_rest
        self.rest_q = np.clip(q0, low, high)
        self.reset()

    def reset(self) -> None:
        """Forget the person: calibrate again on the next frames."""
        self._lengths: dict[str, list[float]] = {arm: [] for arm in self.arms}
        self._vectors: dict[str, list[np.ndarray]] = {arm: [] for arm in self.arms}
        self._worlds: list[np.ndarray] = []
        self.scale: dict[str, float] | None = None
        self.offset: dict[str, np.ndarray] = {arm: np.zeros(3) for arm in self.arms}
        self._q = self.rest_q.copy()
        self._tracking = False
        for f in self.filters.values():
            f.reset()
        self.last_found = False

    def _calibrate(self) -> None:
        if self.fit is not None:  # the fit's gains; the frames seen so far fix the person's frame only
            self.scale = {arm: list(self.fit.gain[arm]) for arm in self.arms}
            self.offset = {arm: np.asarray(self.fit.offset[arm]) for arm in self.arms}
            return
        scale = {}
        for arm in self.arms:
            if self.calibration == "arm_length":
                scale[arm] = self.robot_length[arm] / max(float(np.median(self._lengths[arm])), 1e-3)
                continue
            # workspace: the person's mean reach during calibration -> the centre of the robot's work box
            lo, hi = (np.array(b) for b in self.setup.boxes[arm])
            centre = (lo + hi) / 2 - self.shoulder[arm]
            v = np.stack(self._vectors[arm])
            scale[arm] = float(np.linalg.norm(centre) / max(np.median(np.linalg.norm(v, axis=1)), 1e-3))
            self.offset[arm] = centre - scale[arm] * v.mean(axis=0)
        self.scale = scale

    @property
    def calibrated(self) -> bool:
        return self.scale is not None

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        kp, world = self.detector(np.asarray(rgb))
        # a person without world landmarks cannot be retargeted: treated as nobody
        self.last_found = found = bool(kp[:, 2].max() > 0 and np.any(world))
        vectors = arm_vectors(world[None])
        if (
            found and self.fit is not None
        ):  # the person's frame (stance, arm length) of the calibration frames
            if self.scale is None:
                self._worlds.append(world)
            stack = np.stack(self._worlds if self.scale is None else [*self._worlds, world])
            v = self.fit.vectors(stack, np.ones(len(stack), bool), person_frames=len(self._worlds))
            vectors = {a: x[-1:] for a, x in v.items()}
        if found and self.scale is None:
            lengths = arm_lengths(world[None])
            for arm in self.arms:
                self._lengths[arm].append(float(lengths[arm][0]))
                self._vectors[arm].append(vectors[arm][0])
            if len(self._lengths[self.arms[0]]) >= self.calibration_frames:
                self._calibrate()
        if found and self.scale is not None:
            q = self._q.copy()
            for arm in self.arms:
                lo, hi = (np.array(b) for b in self.setup.boxes[arm])
                if self.fit is not None:  # the fit's targets are in the base frame, clipped to the box
                    target = np.clip(self.filters[arm].step(self.fit.targets(vectors)[arm][0]), lo, hi)
                else:
                    target = self.shoulder[arm] + self.scale[arm] * vectors[arm][0] + self.offset[arm]
                    target = np.clip(self.filters[arm].step(target), lo - 0.1, hi + 0.1)
                rest, rot = self.rest[arm]
                ik = self.iks[arm]
                if self._tracking:  # warm start from the last frame: a few iterations, not a full solve
                    q[ik.idx] = ik.track(target, q[ik.idx], rest, rot)
                else:
                    q[ik.idx] = ik.solve(target[None], rest, rot)[0][0]
            self._tracking = True
            self._q = np.clip(q, self.low, self.high)
        return self._q.astype(np.float32)

    def close(self) -> None:
        close = getattr(self.detector, "close", None)
        if close is not None:
            close()
