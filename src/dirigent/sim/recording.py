"""One simulated DIRI recording: its seeds, streams and clocks, the person's imitation, the scene and frames.

Everything here depends on (seed, participant, recording) alone, so `dirigent.sim.recorder` (which writes
the dataset) and `dirigent.sim.parallel` (whose worker processes simulate and render recordings) both build
on this module, and it imports neither.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dirigent.data.merge import recording_name as _recording_name
from dirigent.robots.ik import RobotSetup, box_corners

from .demonstration import (
    Demonstration,
    arm_points,
    joint_values,
    link_origins,
    make_plan,
    robot_setup,
    solve_demonstrations,
)
from .imitation import Imitation, RobotReference, imitate
from .participants import Participant, place
from .scene import SceneRenderer, SceneStyle, scene_style

# 2: CycleIK-like robot posture, held hands, whole-arm imitation with anticipation, sensor noise.
# 3: the paper's range on the paper's axes: NICOL's boxes 30 cm deep and 40 cm high (were 40 deep, 30 high).
SIMULATOR_VERSION = 3


@dataclasses.dataclass
class StreamConfig:
    """The two recorded streams and their clocks."""

    camera_fps: float = 15.0
    """Nominal camera frame rate."""
    camera_jitter: float = 0.004
    """Std (s) of the camera frame interval jitter."""
    drop_probability: float = 0.01
    """Chance that a camera frame is lost."""
    joint_rate: float = 50.0
    """Joint state log rate (Hz)."""
    clock_offset: float = 0.012
    """Largest offset (s) between the camera and the joint clock (drawn per recording)."""
    tolerance: float = 0.05
    """Synchronisation tolerance (s) handed to import_recording."""


class StageTimer:
    """Seconds spent per named stage."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - t0)

    def add(self, stage: str, seconds: float) -> None:
        self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds


def recording_seed(seed: int, participant: int, recording: int) -> int:
    return int(np.random.SeedSequence([seed, participant, recording]).generate_state(1)[0])


def recording_name(person: Participant, recording: int) -> str:
    return _recording_name(person.name, recording)


def robot_reference(robot, setup: RobotSetup | None = None) -> RobotReference:
    """What the person's imitation needs of the robot (its setup, default `robot_setup(robot)`)."""
    setup = setup if setup is not None else robot_setup(robot)
    links = [setup.shoulder_link[a] for a in robot.arms]
    origins = link_origins(robot, links)
    shoulder = {a: origins[setup.shoulder_link[a]] for a in robot.arms}
    # Reach: the distance from the shoulder to the farthest box corner, taken as 90 % of a stretched arm.
    reach = {}
    for a in robot.arms:
        lo, hi = (np.array(c) for c in setup.boxes[a])
        corners = box_corners(lo, hi)
        reach[a] = float(np.linalg.norm(corners - shoulder[a], axis=1).max() / 0.9)
    centre = {a: (np.array(setup.boxes[a][0]) + np.array(setup.boxes[a][1])) / 2 for a in robot.arms}
    return RobotReference(shoulder=shoulder, reach=reach, mirror=dict(setup.mirror), centre=centre)


STANCE_JITTER = 0.08
"""How much nearer or farther (m) a person stands in one recording than their own distance."""


def recording_stance(person: Participant, rng: np.random.Generator) -> Participant:
    """The person stands a little differently in every recording (distance, side step, turn)."""
    st = dict(person.stance)
    st["distance"] = float(st["distance"] + rng.uniform(-STANCE_JITTER, STANCE_JITTER))
    st["lateral"] = float(st.get("lateral", 0.0) + rng.uniform(-0.06, 0.06))
    st["yaw"] = float(st.get("yaw", 0.0) + rng.uniform(-0.06, 0.06))
    return dataclasses.replace(person, stance=st)


@dataclasses.dataclass
class SimRecording:
    """Everything of one recording except the pixels."""

    name: str
    person: Participant
    demo: Demonstration
    style: SceneStyle
    joint_times: np.ndarray
    """[J] joint clock (s)."""
    joint_values: np.ndarray
    """[J, n_actions]."""
    frame_times: np.ndarray
    """[F] camera clock (s) of the delivered frames."""
    frame_true_times: np.ndarray
    """[F] simulation time of each delivered frame (the truth the clocks approximate)."""
    clock_offset: float
    frames_lost: int
    imitation: Imitation
    keypoints: np.ndarray
    """[F, 17, 3] COCO-17 (u, v, visibility)."""
    keypoints_depth: np.ndarray
    """[F, 17] each keypoint's depth along the camera's optical axis (metres)."""


def camera_times(rng: np.random.Generator, duration: float, cfg: StreamConfig) -> tuple[np.ndarray, int]:
    """Simulation times of the delivered camera frames and the number lost."""
    period = 1.0 / cfg.camera_fps
    n = int(duration / period * 1.1) + 10
    steps = np.clip(period + rng.normal(0.0, cfg.camera_jitter, n), 0.3 * period, None)
    t = rng.uniform(0.05, 0.15) + np.cumsum(steps)
    t = t[t < duration - 0.05]
    keep = rng.uniform(size=len(t)) >= cfg.drop_probability
    return t[keep], int((~keep).sum())


def simulate(
    robot,
    person: Participant,
    demo: Demonstration,
    name: str,
    seed: int,
    cfg: StreamConfig,
    ref: RobotReference,
    camera_pose: np.ndarray,
    resolution: int,
    timer: StageTimer,
    shadow_size: int = 0,
    scene: str = "random",
) -> tuple[SimRecording, SceneRenderer]:
    """Streams, imitation and the scene of one recording (no rendering yet)."""
    rng = np.random.default_rng(seed)
    with timer("imitation"):
        duration = demo.duration
        n_joint = int(np.floor(duration * cfg.joint_rate)) + 1
        t_true = np.arange(n_joint) / cfg.joint_rate
        # The joint log's own clock ticks with a little jitter; values belong to the actual sample time.
        jitter = np.clip(rng.normal(0.0, 0.0005, n_joint), -0.002, 0.002)
        t_sample = np.clip(t_true + jitter, 0.0, duration)
        t_sample = np.maximum.accumulate(t_sample + np.arange(n_joint) * 1e-9)
        q = joint_values(robot, demo, t_sample)
        seen = arm_points(robot, q)
        frames_true, lost = camera_times(rng, duration, cfg)
        offset = float(rng.uniform(-cfg.clock_offset, cfg.clock_offset))
        person = place(recording_stance(person, rng), robot_setup(robot).person_distance)
        im = imitate(person, ref, t_sample, seen, frames_true, rng)
    style = scene_style(scene, rng)
    with timer("render"):
        renderer = SceneRenderer(person, style, camera_pose, resolution, shadow_size=shadow_size)
    kp, kp_depth = renderer.keypoints_with_depth(im.poses())
    rec = SimRecording(
        name=name,
        person=person,
        demo=demo,
        style=style,
        joint_times=t_sample,
        joint_values=q,
        frame_times=frames_true + offset,
        frame_true_times=frames_true,
        clock_offset=offset,
        frames_lost=lost,
        imitation=im,
        keypoints=kp,
        keypoints_depth=kp_depth,
    )
    return rec, renderer


def render_frames(
    rec: SimRecording, renderer: SceneRenderer, timer: StageTimer, bar=None
) -> Iterator[np.ndarray]:
    """Render the recording's frames in order (consumed lazily by the importer)."""
    try:
        for i in range(len(rec.frame_times)):
            t0 = time.perf_counter()
            img = renderer.render(rec.imitation.pose(i))
            timer.add("render", time.perf_counter() - t0)
            if bar is not None:
                bar.update(1)
            yield img
    finally:
        renderer.close()


@dataclasses.dataclass
class RecordSettings:
    """What `record` needs beyond the output folder (see record_cli.RecordConfig for the CLI)."""

    participants: int = 10
    recordings: int = 3
    seconds: float | None = None
    targets: int | None = None
    seed: int = 0
    resolution: int = 256
    participants_dir: Path | None = None
    task: str = "imitate the robot"
    scene: str = "random"
    simulator: int = SIMULATOR_VERSION
    """Datasets of another simulator version are not resumed (their recordings would differ)."""
    shadows: bool = False
    shadow_size: int = 512
    streams: StreamConfig = dataclasses.field(default_factory=StreamConfig)


def person_demonstrations(robot, settings: RecordSettings, participant: int) -> list[Demonstration]:
    """The robot demonstrations of all recordings of one participant, solved together (as `record` does, so
    a resumed run reproduces the same IK results)."""
    plans = [
        make_plan(robot, recording_seed(settings.seed, participant, r), settings.targets, settings.seconds)
        for r in range(settings.recordings)
    ]
    return solve_demonstrations(robot, plans)


def simulate_recording(
    robot,
    person: Participant,
    demo: Demonstration,
    settings: RecordSettings,
    participant: int,
    recording: int,
    ref: RobotReference | None = None,
    camera_pose: np.ndarray | None = None,
    timer: StageTimer | None = None,
) -> tuple[SimRecording, SceneRenderer]:
    """`simulate` with the seeds and settings `record` uses for (participant, recording)."""
    ref = ref if ref is not None else robot_reference(robot)
    cam = camera_pose if camera_pose is not None else robot.camera_pose().double().numpy()
    return simulate(
        robot,
        person,
        demo,
        recording_name(person, recording),
        recording_seed(settings.seed, participant, recording) + 1,
        settings.streams,
        ref,
        cam,
        settings.resolution,
        timer or StageTimer(),
        settings.shadow_size if settings.shadows else 0,
        settings.scene,
    )
