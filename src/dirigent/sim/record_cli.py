"""`dirigent sim record`: record simulated DIRI-style demonstrations (NICOL, people imitating it) or, with
`--robot nico`, simulated EMIL recordings (NICO doing lift / push / pull / scoot) into a dataset folder."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Literal

from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args


@dataclasses.dataclass
class RecordConfig:
    out: Path = Path("data/sim")
    """Dataset folder (created, or resumed if it holds finished recordings)."""
    robot: str = "nicol"
    """nicol: DIRI (people imitating NICOL, its eye camera); nico: EMIL (NICO at a table, external camera);
    or a robot spec / folder (`dirigent robots import`): DIRI with that robot (its spec's `sim:` setup)."""
    participants: int = 10
    """Number of simulated people (the shipped ten, reused with new stances beyond that; DIRI only)."""
    recordings: int | None = None
    """Recordings per person (DIRI, default 3) or per task (EMIL, default 30, as the paper's)."""
    seconds: float | None = None
    """Length of each recording in seconds (instead of --targets)."""
    targets: int | None = None
    """Target positions per recording (default 600, i.e. 3 to 5 minutes as in the paper)."""
    seed: int = 0
    """Random seed; the same seed gives identical files."""
    resolution: int = 256
    """Image width and height in pixels."""
    participants_dir: Path | None = None
    """Folder of participant .npz files (default: the shipped ones)."""
    camera_fps: float | None = None
    """Nominal camera rate (Hz; default 15 for DIRI, 30 for EMIL)."""
    joint_rate: float = 50.0
    """Joint state log rate (Hz)."""
    shadows: bool = False
    """Render shadows (a 512 px shadow map; on a CPU this triples the render time)."""
    task: str | None = None
    """DIRI: the task text stored with every episode (default "imitate the robot"). EMIL: lift, push, pull,
    scoot, a comma list of them, or all (the default)."""
    scene: Literal["random", "lab"] = "random"
    """Rooms: a random room, light and camera offset per recording, or one fixed lab room."""
    shard: str | None = None
    """K/N: record only shard K of N (K from 0; DIRI only) into --out: of the unsharded run's recordings
    (person-major order), every N-th from the K-th, identical to its; `dirigent data merge` joins them."""
    workers: int | None = None
    """Processes simulating and rendering recordings in parallel, this one included (DIRI only; default: one
    per idle CPU from 1500 frames on, else 1: this process alone); the files are the same for any count."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, RecordConfig)


def settings_from(cfg: RecordConfig):
    from .recording import RecordSettings, StreamConfig

    if cfg.seconds is not None and cfg.targets is not None:
        raise ValueError("give either --seconds or --targets, not both")
    if cfg.resolution < 16:
        raise ValueError(f"--resolution must be at least 16, got {cfg.resolution}")
    return RecordSettings(
        participants=cfg.participants,
        recordings=3 if cfg.recordings is None else cfg.recordings,
        seconds=cfg.seconds,
        targets=cfg.targets,
        seed=cfg.seed,
        resolution=cfg.resolution,
        participants_dir=cfg.participants_dir,
        task="imitate the robot" if cfg.task is None else cfg.task,
        scene=cfg.scene,
        shadows=cfg.shadows,
        streams=StreamConfig(camera_fps=cfg.camera_fps or 15.0, joint_rate=cfg.joint_rate),
    )


def emil_settings_from(cfg: RecordConfig):
    from .emil import TASKS, EmilSettings
    from .recording import StreamConfig

    if cfg.targets is not None:
        raise ValueError("--targets is for DIRI recordings; EMIL recordings take --seconds")
    names = TASKS if cfg.task in (None, "all") else tuple(t.strip() for t in cfg.task.split(","))
    bad = [t for t in names if t not in TASKS]
    if bad:
        raise ValueError(f"--task {cfg.task!r}: unknown EMIL task(s) {bad}; use {', '.join(TASKS)} or all")
    if cfg.resolution < 16:
        raise ValueError(f"--resolution must be at least 16, got {cfg.resolution}")
    return EmilSettings(
        tasks=names,
        recordings=30 if cfg.recordings is None else cfg.recordings,
        seconds=16.0 if cfg.seconds is None else cfg.seconds,
        seed=cfg.seed,
        resolution=cfg.resolution,
        streams=StreamConfig(camera_fps=cfg.camera_fps or 30.0, joint_rate=cfg.joint_rate),
    )


def run(args: argparse.Namespace) -> int:
    cfg = dataclass_from_args(RecordConfig, args)
    from dirigent.data.merge import Shard

    from .recorder import record

    try:
        shard = None if cfg.shard is None else Shard.parse(cfg.shard)
        if cfg.robot == "nico":
            if shard is not None:
                raise ValueError("--shard is for DIRI recordings (--robot nicol)")
            from .emil import record_emil

            summary = record_emil(cfg.out, emil_settings_from(cfg))
        else:
            robot = None
            if cfg.robot != "nicol":
                from dirigent.robots import load_robot
                from dirigent.robots.ik import robot_setup

                robot = load_robot(cfg.robot)
                robot_setup(robot)  # a clear error now if the spec has no `sim:` section
            summary = record(cfg.out, settings_from(cfg), robot=robot, shard=shard, workers=cfg.workers)
    except (ValueError, FileNotFoundError) as e:
        print(f"dirigent sim record: {e}", file=sys.stderr)
        return 2
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in summary["stages"].items())
    print(
        f"{summary['out']}: wrote {summary['recordings_written']} recordings ({summary['frames']} frames, "
        f"{summary['fps']:.1f} frames/s; {stages}); skipped {summary['recordings_skipped']} already there; "
        f"{'dataset' if shard is None else f'shard {shard}'} now {summary['total_episodes']} episodes, "
        f"{summary['total_frames']} frames"
    )
    return 0
