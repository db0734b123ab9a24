"""One simulated DIRI session: per participant and recording, demonstrate, imitate, render, import.

Each recording goes through `dirigent.data.importer.import_recording`, the code path of real recordings:
a 50 Hz joint log and a ~15 Hz camera stream with jitter and dropped frames, on two clocks that differ by a
small offset, synchronised by the importer. Finished recordings are kept; a rerun resumes after them. With
a `Shard`, `record` writes only that shard's recordings (dirigent.data.merge joins the shards).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.data.merge import SHARD_KEY, Shard
from dirigent.data.merge import recording_name as _recording_name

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
from .participants import Participant, check_traits, load_participants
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


def robot_reference(robot) -> RobotReference:
    setup = robot_setup(robot)
    links = [setup.shoulder_link[a] for a in robot.arms]
    origins = link_origins(robot, links)
    shoulder = {a: origins[setup.shoulder_link[a]] for a in robot.arms}
    # Reach: the distance from the shoulder to the farthest box corner, taken as 90 % of a stretched arm.
    reach = {}
    for a in robot.arms:
        lo, hi = (np.array(c) for c in setup.boxes[a])
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        reach[a] = float(np.linalg.norm(corners - shoulder[a], axis=1).max() / 0.9)
    centre = {a: (np.array(setup.boxes[a][0]) + np.array(setup.boxes[a][1])) / 2 for a in robot.arms}
    return RobotReference(shoulder=shoulder, reach=reach, mirror=dict(setup.mirror), centre=centre)


def recording_stance(person: Participant, rng: np.random.Generator) -> Participant:
    """The person stands a little differently in every recording (distance, side step, turn)."""
    st = dict(person.stance)
    st["distance"] = float(st["distance"] + rng.uniform(-0.08, 0.08))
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
        person = recording_stance(person, rng)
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


def record(
    out: str | Path,
    settings: RecordSettings,
    robot=None,
    progress_bar: bool = True,
    stop_after_frames: int | None = None,
    shard: Shard | None = None,
    workers: int | None = None,
) -> dict[str, Any]:
    """Write (or resume) a simulated dataset at `out`; returns a summary with per-stage timings.

    stop_after_frames raises KeyboardInterrupt after that many rendered frames (tests of resuming).
    shard: record only its recordings (episode n of the unsharded order goes to shard n % N); each is
    what the unsharded run writes, since its random streams depend on (seed, person, recording) alone.
    workers: processes that simulate and render recordings (None: `parallel.auto_workers`); the dataset
    is the same for any count.
    """
    from dirigent.data.importer import import_recording
    from dirigent.data.writer import DatasetWriter
    from dirigent.utils.progress import progress

    from .parallel import auto_workers, recordings

    if robot is None:
        from dirigent.robots import load_robot

        robot = load_robot("nicol")
    if settings.seconds is not None and settings.targets is not None:
        raise ValueError("give either seconds or targets, not both")
    if settings.recordings < 1:
        raise ValueError(f"recordings must be >= 1, got {settings.recordings}")
    people = load_participants(settings.participants_dir, settings.participants)
    check_traits(people)
    names = [p.name for p in people]
    if len(set(names)) != len(names):
        raise ValueError(f"participant names are not unique: {names}")
    episodes = len(people) * settings.recordings
    if shard is not None and shard.index >= episodes:
        raise ValueError(
            f"--shard {shard}: this recording has {episodes} episodes, so shard {shard.index} would get "
            f"none; use at most {episodes} shards"
        )
    timer = StageTimer()
    t_start = time.perf_counter()
    ref = robot_reference(robot)
    camera_pose = robot.camera_pose().double().numpy()
    writer = DatasetWriter(out, robot, fps=settings.streams.camera_fps)
    try:
        _check_settings(Path(out), settings, [p.name for p in people], shard)
    except ValueError:
        writer.close()
        raise
    plans = {
        (i, r): make_plan(robot, recording_seed(settings.seed, i, r), settings.targets, settings.seconds)
        for i in range(len(people))
        for r in range(settings.recordings)
    }
    chosen = [k for n, k in enumerate(plans) if shard is None or shard.takes(n)]
    todo = [(i, r) for (i, r) in chosen if not writer.has_episode(recording_name(people[i], r))]
    rate = settings.streams.camera_fps * (1 - settings.streams.drop_probability)
    guess = {k: int(plans[k].target_interval * (plans[k].n_targets - 1) * rate) for k in todo}
    bar = progress(
        total=sum(guess.values()),
        unit="frame",
        desc="sim record" if shard is None else f"sim record {shard}",
        **({} if progress_bar else {"disable": True}),
    )
    reports, rendered = [], 0
    if workers is None:
        workers = auto_workers(len(todo), sum(guess.values()))
    source = recordings(robot, settings, people, todo, plans, ref, camera_pose, timer, bar, workers)
    try:
        for (i, r), rec, frames in source:
            person = people[i]
            bar.total += len(rec.frame_times) - guess[(i, r)]  # the exact count is known now
            bar.refresh()
            if stop_after_frames is not None:
                frames = _interrupt_after(frames, stop_after_frames - rendered)
            t0 = time.perf_counter()
            render_before = _waited(timer)
            rep = import_recording(
                writer,
                frames,
                rec.frame_times,
                rec.joint_times,
                rec.joint_values,
                robot.action_names,
                participant=person.name,
                recording=rec.name,
                task=settings.task,
                tolerance=settings.streams.tolerance,
                extra={
                    KEYPOINTS_KEY: rec.keypoints.reshape(len(rec.keypoints), -1),
                    KEYPOINTS_DEPTH_KEY: rec.keypoints_depth,
                },
            )
            spent = time.perf_counter() - t0 - (_waited(timer) - render_before)
            timer.add("encode/write", spent)
            rendered += len(rec.frame_times)
            reports.append(
                {
                    "recording": rec.name,
                    "frames": rep.frames_kept,
                    "frames_lost": rec.frames_lost,
                    "dropped_by_sync": rep.frames_no_joint_sample,
                    "clock_offset": rec.clock_offset,
                    "ik_error_max": float(max(e.max() for e in rec.demo.ik_error.values())),
                }
            )
        with timer("encode/write"):
            info = writer.finalize()
    finally:
        source.close()  # stops the workers
        writer.close()
        bar.close()
    wall = time.perf_counter() - t_start
    summary = record_summary(out, reports, len(chosen) - len(todo), wall, timer, info)
    summary["shard"] = None if shard is None else str(shard)
    return summary


def _waited(timer: StageTimer) -> float:
    """Seconds spent rendering here or waiting for workers' frames (not the writer's)."""
    return timer.seconds.get("render", 0.0) + timer.seconds.get("wait", 0.0)


def record_summary(
    out: str | Path, reports: list[dict], skipped: int, wall: float, timer: StageTimer, info: dict
) -> dict[str, Any]:
    """What `record` (and the EMIL recorder) return: counts, frames/s, per-stage seconds, per recording."""
    frames = sum(r["frames"] for r in reports)
    return {
        "out": str(out),
        "recordings_written": len(reports),
        "recordings_skipped": skipped,
        "frames": frames,
        "seconds": wall,
        "fps": frames / wall if wall > 0 else 0.0,
        "stages": dict(timer.seconds),
        "total_frames": info["total_frames"],
        "total_episodes": info["total_episodes"],
        "recordings": reports,
    }


SETTINGS_FILE = "meta/sim_record.json"


def _check_settings(
    root: Path, settings: RecordSettings, people: list[str], shard: Shard | None = None
) -> None:
    """Resume only with the settings the folder was started with (else recordings would mix)."""
    from dirigent.utils.config import to_dict
    from dirigent.utils.io import read_json, write_json_atomic

    want = to_dict(settings)
    want["participants_dir"] = None if settings.participants_dir is None else str(settings.participants_dir)
    want["people"] = people
    if shard is not None:  # only a shard's file has the key: an unsharded one stays as it always was
        want[SHARD_KEY] = shard.as_dict()
    path = root / SETTINGS_FILE
    if path.exists():
        have = read_json(path)
        _check_shard(path, have, want)
        # More participants or recordings extend a dataset; anything else would change finished ones.
        keys = [k for k in want if k not in ("participants", "recordings", "people", SHARD_KEY)]
        if have.get("simulator", 1) != want["simulator"]:
            raise ValueError(
                f"{path}: this dataset was recorded by simulator v{have.get('simulator', 1)}; this is "
                f"v{want['simulator']}, whose recordings differ: record into a new --out"
            )
        diff = [k for k in keys if have.get(k) != want[k]]
        shared = min(len(have.get("people", [])), len(people))
        if diff or have.get("people", [])[:shared] != people[:shared]:
            what = ", ".join(f"{k}={have.get(k)!r}" for k in diff) or f"participants {have.get('people')}"
            raise ValueError(
                f"{path}: this dataset was recorded with other settings ({what}); "
                "use a new --out, or the same settings to resume"
            )
        if len(people) <= len(have.get("people", [])) and settings.recordings <= have.get("recordings", 0):
            return
    write_json_atomic(path, want)


def _check_shard(path: Path, have: dict, want: dict) -> None:
    """A shard folder resumes only as the same shard of the same split, by the same dirigent."""
    a, b = have.get(SHARD_KEY), want.get(SHARD_KEY)
    if a == b:
        if b is not None and have.get("recordings") != want["recordings"]:
            # Episode n = person * recordings + recording: another count would move finished episodes.
            raise ValueError(
                f"{path}: field 'recordings' is {have.get('recordings')}, this run has {want['recordings']}: "
                "a shard can take more participants but not another number of recordings; use a new --out"
            )
        return
    if a is None or b is None:
        what = "a whole recording, not a shard" if a is None else f"shard {a.get('index')}/{a.get('count')}"
        raise ValueError(f"{path}: field {SHARD_KEY!r}: this folder holds {what}; record into a new --out")
    field = next(k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k))
    raise ValueError(
        f"{path}: field {SHARD_KEY}.{field} is {a.get(field)!r}, this run has {b.get(field)!r}: "
        "resume a shard with the same --shard K/N (and dirigent version), or record into a new --out"
    )


def _interrupt_after(frames: Iterator[np.ndarray], n: int) -> Iterator[np.ndarray]:
    for k, f in enumerate(frames):
        if k >= n:
            raise KeyboardInterrupt(f"simulated interruption after {n} frames")
        yield f
