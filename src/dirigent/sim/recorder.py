"""One simulated DIRI session: per participant and recording, demonstrate, imitate, render, import.

Each recording goes through `dirigent.data.importer.import_recording`, the code path of real recordings:
a 50 Hz joint log and a ~15 Hz camera stream with jitter and dropped frames, on two clocks that differ by a
small offset, synchronised by the importer. Finished recordings are kept; a rerun resumes after them. With
a `Shard`, `record` writes only that shard's recordings (dirigent.data.merge joins the shards). One
recording's simulation is `dirigent.sim.recording`; `dirigent.sim.parallel` runs it here or in workers.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.data.merge import SHARD_KEY, Shard

from .demonstration import make_plan
from .participants import check_traits, load_participants
from .recording import RecordSettings, StageTimer, recording_name, recording_seed, robot_reference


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
