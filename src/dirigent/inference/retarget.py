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
    """The One-Euro filter (Casiez et al. 2012) over a sequence [T, D] sampled every `dt` seconds."""

    def __init__(self, dt: float, min_cutoff: float = 1.0, beta: float = 0.5, d_cutoff: float = 1.0) -> None:
        self.dt, self.min_cutoff, self.beta, self.d_cutoff = dt, min_cutoff, beta, d_cutoff

    def _alpha(self, cutoff: np.ndarray | float) -> np.ndarray | float:
        tau = 1.0 / (2 * np.pi * np.asarray(cutoff))
        return 1.0 / (1.0 + tau / self.dt)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=np.float64, copy=True)
        dx = np.zeros(x.shape[1])
        for t in range(1, len(x)):
            d = (x[t] - out[t - 1]) / self.dt
            dx = self._alpha(self.d_cutoff) * d + (1 - self._alpha(self.d_cutoff)) * dx
            a = self._alpha(self.min_cutoff + self.beta * np.abs(dx))
            out[t] = a * x[t] + (1 - a) * out[t - 1]
        return out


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
    from dirigent.sim.demonstration import arm_ik, link_origins, robot_setup

    n = len(world)
    c = len(calib_q)
    with torch.no_grad():
        ee = robot.forward_kinematics(torch.from_numpy(calib_q.astype(np.float32))).position.numpy()
    vectors = arm_vectors(world)
    found = scores > 0
    setup = robot_setup(robot)
    shoulders = link_origins(robot, [setup.shoulder_link[a] for a in robot.arms])
    q = np.zeros((n, robot.n_actions))
    for i, arm in enumerate(robot.arms):
        ik = arm_ik(robot, arm)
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
        lo, hi = (np.array(b) for b in setup.boxes[arm])
        targets = np.clip(OneEuro(1.0 / fps)(targets), lo - 0.1, hi + 0.1)
        rest, rot = ik.recording_posture(np.zeros(ik.dof), np.zeros(3))
        q[:, ik.idx], _ = ik.solve(targets, rest, rot)
        hands = robot.hand_motor_indices(arm)
        if hands:
            q[:, hands] = setup.hand_rest
    low, high = (x.numpy().astype(np.float64) for x in robot.limits)
    return np.clip(q, low, high).astype(np.float32)


CALIBRATION_SECONDS = 3.0


def evaluate_retarget(
    meta: Any, test: np.ndarray, calibration_s: float = CALIBRATION_SECONDS
) -> dict[str, Any]:
    """The paper's metrics of retargeting on the frames `test` (global indices), per episode: its first
    `calibration_s` seconds calibrate, the rest are scored."""
    from dirigent.data.keypoints import DETECTED_3D_KEY, DETECTED_KEY
    from dirigent.evaluation.metrics import compute_metrics
    from dirigent.robots import load_robot

    robot = load_robot(meta.robot)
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
    p, t = torch.from_numpy(np.concatenate(preds)), torch.from_numpy(np.concatenate(trues))
    with torch.no_grad():
        metrics = compute_metrics(
            robot.normalize(p),
            robot.normalize(t),
            robot.forward_kinematics(p).position,
            robot.forward_kinematics(t).position,
            list(robot.arms),
            people,
            [i for a in robot.arms for i in robot.arm_joint_indices(a)],
        )
    metrics["calibration_s"] = calibration_s
    return metrics
