"""EMIL, simulated: NICO seated at a table moves an object (lift, push, pull, scoot); an external camera.

The paper's EMIL dataset (section 3.1): NICO's right arm (6 joints) performs four object manipulation tasks,
30 recordings per task, recorded by an external camera; there is no human and no correspondence problem, the
image shows the robot itself. Here each recording repeats its task with a new object position each time:
reach (above or beside the object), contact, move the object (lift it up, push it away, pull it closer, scoot
it sideways), release, return. Waypoints are solved with the DIRI simulator's posture IK and joined by
minimum-jerk segments with random durations; an execution whose IK misses a waypoint by more than 1 cm is
drawn again. Frames and joint values travel on two clocks through the same importer as DIRI recordings.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.robots.ik import arm_ik
from dirigent.robots.render import RobotRenderer

from .recorder import SETTINGS_FILE, record_summary
from .recording import StageTimer, StreamConfig, camera_times, recording_seed

TASKS = ("lift", "push", "pull", "scoot")
EMIL_VERSION = 1
TABLE_Z = 0.45
"""Table top height in NICO's base (torso) frame, m."""
OBJECT_KEY = "observation.object_position"
CONTACT_TOLERANCE = 0.01  # IK error allowed at a waypoint, m


@dataclasses.dataclass
class EmilSettings:
    tasks: tuple[str, ...] = TASKS
    recordings: int = 30
    """Recordings per task."""
    seconds: float = 16.0
    """Length of each recording (the paper's 59,500 samples / 120 recordings: ~500 frames at 30 Hz)."""
    seed: int = 0
    resolution: int = 256
    streams: StreamConfig = dataclasses.field(default_factory=lambda: StreamConfig(camera_fps=30.0))
    simulator: int = EMIL_VERSION


@dataclasses.dataclass
class Execution:
    """One task execution: tool-centre-point waypoints and what the object does."""

    task: str
    object_start: np.ndarray
    """[3] centre of the object's base on the table."""
    object_size: np.ndarray
    """[3] box size (m)."""
    waypoints: np.ndarray
    """[W, 3] TCP positions: home, approach, contact, moved, released, home."""
    durations: np.ndarray
    """[W - 1] seconds per segment."""
    contact: int = 2
    """Waypoint index where the hand touches the object (it carries it until waypoint `release`)."""
    release: int = 3


def draw_execution(task: str, rng: np.random.Generator, home: np.ndarray) -> Execution:
    """Random object position and size, contact side and move distance for one execution of `task`."""
    size = np.array([rng.uniform(0.035, 0.05), rng.uniform(0.035, 0.05), rng.uniform(0.05, 0.08)])
    obj = np.array([rng.uniform(0.23, 0.30), rng.uniform(-0.33, -0.16), TABLE_Z])
    mid = obj + [0.0, 0.0, size[2] * 0.55]
    if task == "lift":
        contact = mid + [0.0, 0.0, size[2] * 0.45]
        approach = contact + [0.0, 0.0, rng.uniform(0.06, 0.09)]
        move = np.array([0.0, 0.0, rng.uniform(0.10, 0.16)])
    elif task == "push":
        contact = mid - [size[0] / 2 + 0.01, 0.0, 0.0]
        approach = contact + [-rng.uniform(0.04, 0.07), 0.0, rng.uniform(0.04, 0.07)]
        move = np.array([rng.uniform(0.06, 0.10), 0.0, 0.0])
    elif task == "pull":
        contact = mid + [size[0] / 2 + 0.01, 0.0, 0.0]
        approach = contact + [rng.uniform(0.02, 0.04), 0.0, rng.uniform(0.06, 0.09)]
        move = np.array([-rng.uniform(0.06, 0.10), 0.0, 0.0])
    elif task == "scoot":
        contact = mid - [0.0, size[1] / 2 + 0.01, 0.0]
        approach = contact + [0.0, -rng.uniform(0.04, 0.07), rng.uniform(0.04, 0.07)]
        move = np.array([0.0, rng.uniform(0.08, 0.12), 0.0])
    else:
        raise ValueError(f"unknown EMIL task {task!r}; known: {', '.join(TASKS)}")
    moved = contact + move
    released = moved + [0.0, 0.0, rng.uniform(0.04, 0.07)] - 0.4 * (move if task != "lift" else 0 * move)
    waypoints = np.stack([home, approach, contact, moved, released, home])
    durations = np.array(
        [
            rng.uniform(1.2, 1.8),
            rng.uniform(0.6, 1.0),
            rng.uniform(1.0, 1.6),
            rng.uniform(0.5, 0.8),
            rng.uniform(1.2, 1.8),
        ]
    )
    return Execution(task, obj, size, waypoints, durations)


def min_jerk(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Positions [N, 3] from a to b at normalised times s [N] in [0, 1] (at rest at both ends)."""
    s = np.clip(s, 0.0, 1.0)[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


@dataclasses.dataclass
class EmilRecording:
    name: str
    task: str
    joint_times: np.ndarray
    joint_values: np.ndarray
    frame_times: np.ndarray
    frame_true_times: np.ndarray
    tcp: np.ndarray
    """[J] target TCP path (m) at the joint times."""
    object_pos: np.ndarray
    """[J, 3] object centre at the joint times."""
    object_size: np.ndarray
    """[J, 3] object size (changes between executions)."""
    executions: list[Execution]
    contact_times: np.ndarray
    """[E] when the hand reaches each execution's contact waypoint (s)."""
    camera: tuple[np.ndarray, np.ndarray]
    """(eye, target) of this recording's external camera."""
    ik_error_max: float
    frames_lost: int
    clock_offset: float


def simulate_emil(robot, task: str, seed: int, seconds: float, streams: StreamConfig) -> EmilRecording:
    rng = np.random.default_rng(seed)
    ik = arm_ik(robot, "right")
    posture = rng.normal(0.0, np.radians(3.0), ik.dof)
    rest, rot = ik.recording_posture(posture, rng.normal(0.0, np.radians(4.0), 3))
    home = np.array([rng.uniform(0.16, 0.20), rng.uniform(-0.30, -0.24), rng.uniform(0.52, 0.56)])
    dt = 1.0 / streams.joint_rate
    times, tcp, obj, size, executions, contacts = [], [], [], [], [], []
    t0 = 0.0
    while t0 < seconds:
        for _ in range(20):  # draw until IK reaches every waypoint
            ex = draw_execution(task, rng, home)
            _, err = ik.solve(ex.waypoints, rest, rot)
            if err.max() < CONTACT_TOLERANCE:
                break
        else:
            raise ValueError(f"{task}: no reachable execution in 20 draws (seed {seed})")
        executions.append(ex)
        starts = t0 + np.concatenate([[0.0], np.cumsum(ex.durations)])
        contacts.append(starts[ex.contact])
        t = np.arange(np.ceil(t0 / dt) * dt, starts[-1], dt)
        seg = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(ex.durations) - 1)
        s = (t - starts[seg]) / ex.durations[seg]
        p = np.stack(
            [min_jerk(ex.waypoints[k], ex.waypoints[k + 1], s[i : i + 1])[0] for i, k in enumerate(seg)]
        )
        centre = ex.object_start + [0.0, 0.0, ex.object_size[2] / 2]
        carried = (seg >= ex.contact) & (seg < ex.release)
        after = seg >= ex.release
        o = np.repeat(centre[None], len(t), axis=0)
        o[carried] = centre + (p[carried] - ex.waypoints[ex.contact])
        o[after] = centre + (ex.waypoints[ex.release] - ex.waypoints[ex.contact])
        times.append(t)
        tcp.append(p)
        obj.append(o)
        size.append(np.repeat(ex.object_size[None], len(t), axis=0))
        t0 = starts[-1]
    t_true = np.concatenate(times)
    path = np.concatenate(tcp)
    q_arm, err = ik.solve(path, rest, rot)
    # The joint log's own clock ticks with a little jitter (as DIRI's); frames on the camera clock.
    jitter = np.clip(rng.normal(0.0, 0.0005, len(t_true)), -0.002, 0.002)
    t_joint = np.maximum.accumulate(t_true + jitter + np.arange(len(t_true)) * 1e-9)
    q = np.zeros((len(t_true), robot.n_actions))
    q[:, ik.idx] = q_arm
    frames_true, lost = camera_times(rng, float(t_true[-1]), streams)
    offset = float(rng.uniform(-streams.clock_offset, streams.clock_offset))
    eye = np.array([0.95, -0.75, 0.95]) + rng.uniform(-0.03, 0.03, 3)
    target = np.array([0.18, -0.18, 0.58]) + rng.uniform(-0.02, 0.02, 3)
    return EmilRecording(
        name=f"{task}/rec-{seed}",
        task=task,
        joint_times=t_joint,
        joint_values=q,
        frame_times=frames_true + offset,
        frame_true_times=frames_true,
        tcp=path,
        object_pos=np.concatenate(obj),
        object_size=np.concatenate(size),
        executions=executions,
        contact_times=np.array(contacts),
        camera=(eye, target),
        ik_error_max=float(err.max()),
        frames_lost=lost,
        clock_offset=offset,
    )


SCENE = """
<geom type="box" size="0.35 0.45 0.02" pos="0.35 -0.15 {top}" rgba="0.62 0.5 0.36 1"/>
<geom type="box" size="0.03 0.03 {leg}" pos="0.05 -0.55 {legz}" rgba="0.4 0.32 0.24 1"/>
<geom type="box" size="0.03 0.03 {leg}" pos="0.65 -0.55 {legz}" rgba="0.4 0.32 0.24 1"/>
<geom type="box" size="0.2 0.2 0.02" pos="-0.05 0 -0.02" rgba="0.25 0.25 0.3 1"/>
<body name="object" mocap="true"><geom type="box" size="0.02 0.02 0.03" rgba="{obj}"/></body>
"""


class EmilRenderer:
    """NICO, the table and the object from the recording's external camera."""

    def __init__(self, robot, rec: EmilRecording, resolution: int, rng: np.random.Generator) -> None:
        top = TABLE_Z - 0.02
        colour = " ".join(f"{c:.3f}" for c in (*rng.uniform(0.1, 0.9, 3), 1.0))
        xml = SCENE.format(top=top, leg=(top + 0.75) / 2, legz=(top - 0.75) / 2, obj=colour)
        self.rec = rec
        self.r = RobotRenderer(
            robot,
            resolution,
            ghost=False,
            eye=tuple(rec.camera[0]),
            target=tuple(rec.camera[1]),
            extra_xml=xml,
            fovy=50.0,
        )
        self.model = self.r.model
        self._geom = int(self.model.body("object").geomadr[0])

    def render(self, t: float) -> np.ndarray:
        rec = self.rec
        k = int(np.clip(np.searchsorted(rec.joint_times, t), 0, len(rec.joint_times) - 1))
        self.model.geom_size[self._geom] = rec.object_size[k] / 2
        self.r.set_body("object", rec.object_pos[k])
        return self.r.render(rec.joint_values[k])

    def close(self) -> None:
        self.r.close()


def record_emil(
    out: str | Path, settings: EmilSettings, robot=None, progress_bar: bool = True
) -> dict[str, Any]:
    """Write (or resume) a simulated EMIL dataset at `out` (see the module docstring)."""
    from dirigent.data.importer import import_recording
    from dirigent.data.writer import DatasetWriter
    from dirigent.utils.progress import progress

    if robot is None:
        from dirigent.robots import load_robot

        robot = load_robot("nico")
    bad = [t for t in settings.tasks if t not in TASKS]
    if bad or not settings.tasks:
        raise ValueError(f"unknown EMIL task(s) {bad}; known: {', '.join(TASKS)} (or all)")
    if settings.recordings < 1 or settings.seconds < 2:
        raise ValueError("EMIL recordings need recordings >= 1 and seconds >= 2")
    timer = StageTimer()
    t_start = time.perf_counter()
    writer = DatasetWriter(out, robot, fps=settings.streams.camera_fps, camera="external")
    try:
        _check_emil_settings(Path(out), settings)
    except ValueError:
        writer.close()
        raise
    jobs = [(t, r) for t in settings.tasks for r in range(settings.recordings)]
    todo = [(t, r) for t, r in jobs if not writer.has_episode(f"{t}/rec-{r}")]
    per = int(settings.seconds * settings.streams.camera_fps)
    bar = progress(
        total=per * len(todo),
        unit="frame",
        desc="sim record (EMIL)",
        **({} if progress_bar else {"disable": True}),
    )
    reports = []
    try:
        for task, r in todo:
            seed = recording_seed(settings.seed, TASKS.index(task), r)
            with timer("ik"):
                rec = simulate_emil(robot, task, seed, settings.seconds, settings.streams)
            rec.name = f"{task}/rec-{r}"
            renderer = EmilRenderer(robot, rec, settings.resolution, np.random.default_rng(seed + 1))
            ko = np.clip(np.searchsorted(rec.joint_times, rec.frame_true_times), 0, len(rec.joint_times) - 1)

            def frames(rec=rec, renderer=renderer):
                try:
                    for t in rec.frame_true_times:
                        t0 = time.perf_counter()
                        img = renderer.render(float(t))
                        timer.add("render", time.perf_counter() - t0)
                        bar.update(1)
                        yield img
                finally:
                    renderer.close()

            t0 = time.perf_counter()
            before = timer.seconds.get("render", 0.0)
            rep = import_recording(
                writer,
                frames(),
                rec.frame_times,
                rec.joint_times,
                rec.joint_values,
                robot.action_names,
                participant="nico",
                recording=rec.name,
                task=task,
                tolerance=settings.streams.tolerance,
                extra={OBJECT_KEY: rec.object_pos[ko]},
            )
            timer.add("encode/write", time.perf_counter() - t0 - (timer.seconds.get("render", 0.0) - before))
            reports.append(
                {
                    "recording": rec.name,
                    "frames": rep.frames_kept,
                    "ik_error_max": rec.ik_error_max,
                    "executions": len(rec.executions),
                }
            )
        with timer("encode/write"):
            info = writer.finalize()
    finally:
        writer.close()
        bar.close()
    return record_summary(out, reports, len(jobs) - len(todo), time.perf_counter() - t_start, timer, info)


def _check_emil_settings(root: Path, settings: EmilSettings) -> None:
    """Resume only with the settings the folder was started with; more tasks or recordings extend it."""
    from dirigent.utils.config import to_dict
    from dirigent.utils.io import read_json, write_json_atomic

    want = {"kind": "emil", **to_dict(settings)}
    want["tasks"] = list(settings.tasks)
    path = root / SETTINGS_FILE
    if path.exists():
        have = read_json(path)
        diff = [k for k in want if k not in ("tasks", "recordings") and have.get(k) != want[k]]
        if diff:
            what = ", ".join(f"{k}={have.get(k)!r}" for k in diff)
            raise ValueError(f"{path}: recorded with other settings ({what}); use a new --out")
        known = set(have.get("tasks", []))
        if set(settings.tasks) <= known and settings.recordings <= have.get("recordings", 0):
            return
        want["tasks"] = list(dict.fromkeys(have.get("tasks", []) + list(settings.tasks)))
        want["recordings"] = max(settings.recordings, have.get("recordings", 0))
    write_json_atomic(path, want)


def motion_range(root: str | Path) -> dict[str, float]:
    """Range (max - min, cm) of NICO's tool-centre point over a dataset, per axis (the paper's 21.89 / 31.29 /
    25.64 cm for EMIL)."""
    import torch

    from dirigent.data.meta import dataset_robot, load_meta

    meta = load_meta(root)
    robot = dataset_robot(meta)
    with torch.no_grad():
        p = (
            robot.forward_kinematics(torch.from_numpy(meta.read_column("action").copy()))
            .position[:, 0]
            .numpy()
        )
    return {axis: float(100 * np.ptp(p[:, k])) for k, axis in enumerate("xyz")}


PAPER_RANGE_CM = {"x": 21.89, "y": 31.29, "z": 25.64}


def preview_sheet(out: str | Path, resolution: int = 256, seed: int = 0, robot=None) -> Path:
    """A contact sheet: one row per task, the first execution at approach, contact, moved and released."""
    import cv2
    from PIL import Image

    if robot is None:
        from dirigent.robots import load_robot

        robot = load_robot("nico")
    rows = []
    for k, task in enumerate(TASKS):
        rec = simulate_emil(robot, task, seed + 100 * k, 8.0, StreamConfig(camera_fps=30.0))
        ex = rec.executions[0]
        starts = np.concatenate([[0.0], np.cumsum(ex.durations)])
        renderer = EmilRenderer(robot, rec, resolution, np.random.default_rng(seed + k))
        cells = []
        for phase, w in (
            ("approach", 1),
            ("contact", ex.contact),
            ("moved", ex.contact + 1),
            ("released", ex.release + 1),
        ):
            img = np.ascontiguousarray(renderer.render(float(starts[w])))
            cv2.putText(
                img, f"{task}: {phase}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA
            )
            cells.append(img)
        renderer.close()
        rows.append(np.concatenate(cells, axis=1))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    return out
