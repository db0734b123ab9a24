"""`dirigent imitate --run RUN (--video FILE | --camera N | --frames DIR) [--out DIR] [--stdout]`.

Runs a trained model on every frame of a video (or live on a camera, or on a folder of images) and turns each
prediction into a safe robot command (`SafeCommand`: finite, inside the joint limits, rate limited to
`--max-velocity` rad/s at the command period 1 / fps, free of self-collision). The robot holds still (sends
its last command again) when the frame is unfamiliar to the model (`--hold`, after `dirigent calibrate`) or
its K samples disagree (`--samples K --max-spread M`). With `--out DIR` it writes

- `commands.jsonl`: one line per processed frame, flushed as it goes (an interruption keeps every line); the
  schema is in `dirigent.inference.sinks` (frame, time, latency, state, event, command, raw, signals);
- `summary.json`: source, frames, dropped and held frames, latency median / p95 / max, frames/s, settings;
- `trajectory.png`: the raw prediction and the safe command of every action over time, per arm and hand;
- `side_by_side.mp4`: the input frame beside NICOL in the commanded pose (the raw prediction as a ghost),
  with frame number, latency and state (`--no-video` to skip).

`--stdout` prints each line to stdout as well; `--zmq tcp://127.0.0.1:5555` publishes it on a ZeroMQ PUB
socket. Ctrl-C stops after the current frame and still writes the summary, the plot and the video.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.utils.io import write_json_atomic


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", type=Path, help="a run folder or a pretrained_model folder")
    parser.add_argument(
        "--method",
        choices=("model", "retarget"),
        default="model",
        help="model: the trained model of --run; retarget: no model, BlazePose's 3D landmarks retargeted to "
        "the robot by arm length and solved by IK (what practitioners use instead; needs "
        "`dirigent data detect-poses --setup`)",
    )
    parser.add_argument("--robot", default="nicol", help="the robot of --method retarget")
    parser.add_argument(
        "--pose-env", type=Path, default=Path(".venv-pose"), help="the pose detector's environment (retarget)"
    )
    parser.add_argument(
        "--calibration",
        choices=("workspace", "arm_length"),
        default="workspace",
        help="retarget: how the person's arms are scaled to the robot's (dirigent.inference.retarget)",
    )
    parser.add_argument(
        "--calibration-frames",
        type=int,
        default=15,
        help="retarget: frames with a person that set the arm-length scale before the robot follows",
    )
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--video", type=Path, help="a video file (mp4, avi, ...)")
    src.add_argument("--camera", help="a camera: index (0, 1, ..) or device path (/dev/video0)")
    src.add_argument("--frames", type=Path, help="a folder of images, taken in name order")
    parser.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate = command rate (default: the video's or camera's own; 15 for a folder)",
    )
    parser.add_argument(
        "--max-velocity", type=float, default=1.0, help="largest joint speed a command may ask for, rad/s"
    )
    parser.add_argument(
        "--smoothing", choices=("none", "ema", "one_euro"), default="none", help="filter before rate limiting"
    )
    parser.add_argument(
        "--initial",
        type=Path,
        default=None,
        help="JSON file of the robot's measured joint positions ({name: value}), so the first command is "
        "rate limited from there",
    )
    parser.add_argument("--out", type=Path, default=None, help="write commands.jsonl, summary.json, PNG here")
    parser.add_argument("--stdout", action="store_true", help="also print each command as a JSON line")
    parser.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    parser.add_argument("--steps", type=int, default=None, help="denoising steps (default: the model's, 1)")
    parser.add_argument("--device", default=None, help="cpu, cuda, ... (default: cuda if available)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the starting noise")
    parser.add_argument(
        "--backend",
        choices=("torch", "onnxruntime"),
        default="torch",
        help="onnxruntime: the run's `dirigent export` (one step, no PyTorch in the model loop)",
    )
    parser.add_argument(
        "--hold",
        choices=("auto", "on", "off"),
        default="auto",
        help="hold still on unfamiliar frames: auto = when RUN/confidence exists (`dirigent calibrate`)",
    )
    parser.add_argument("--samples", type=int, default=1, help="K starting noises per frame (spread, m)")
    parser.add_argument(
        "--max-spread", type=float, default=None, help="hold when an arm's spread exceeds this (m)"
    )
    parser.add_argument(
        "--resume-frames", type=int, default=3, help="familiar frames in a row before following"
    )
    parser.add_argument(
        "--collision",
        choices=("on", "off"),
        default="on",
        help="self-collision check of every command (NICOL)",
    )
    parser.add_argument("--zmq", default=None, metavar="ADDRESS", help="also publish on a ZeroMQ PUB socket")
    parser.add_argument("--zmq-warmup", type=float, default=0.5, help="seconds to wait for subscribers")
    parser.add_argument("--no-video", action="store_true", help="do not write side_by_side.mp4")


def _initial(path: Path | None, names: list[str]) -> np.ndarray | None:
    if path is None:
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable JSON file ({e})") from None
    if isinstance(data, dict):
        missing = [n for n in names if n not in data]
        if missing:
            raise ValueError(f"{path}: no value for {', '.join(missing[:5])}")
        data = [data[n] for n in names]
    values = np.asarray(data, dtype=np.float64).reshape(-1)
    if values.size != len(names) or not np.isfinite(values).all():
        raise ValueError(f"{path}: expected {len(names)} finite joint values")
    return values


def _panels(robot: Any, names: list[str]) -> list[tuple[str, list[str]]]:
    """(title, action names) per panel: each arm's joints and its hand motors; all actions otherwise."""
    panels = []
    for arm in getattr(getattr(robot, "spec", None), "arms", ()) or ():
        panels.append((f"{arm.name} arm joints (rad)", [n for n in arm.joints if n in names]))
        if arm.hand_motors:
            panels.append((f"{arm.name} hand motors", [n for n in arm.hand_motors if n in names]))
    covered = {n for _, group in panels for n in group}
    rest = [n for n in names if n not in covered]
    if rest:
        panels.append(("other actions", rest))
    return [(title, group) for title, group in panels if group]


def plot_trajectory(jsonl: Path, names: list[str], path: Path, robot: Any = None) -> None:
    """Raw prediction (thin) and safe command (thick) of each action in `commands.jsonl` over time, a panel
    per arm and hand."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(jsonl) as fh:
        records = [json.loads(line) for line in fh if line.strip()]
    t = np.array([r["time_s"] for r in records])
    panels = _panels(robot, names)
    cols = 2 if len(panels) % 2 == 0 and len(panels) > 1 else 1
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 3 * rows), sharex=True, squeeze=False)
    for ax, (title, group) in zip(axes.T.flat, panels, strict=False):
        for k, name in enumerate(group):
            color = plt.cm.tab10(k % 10)
            ax.plot(t, [r["raw"][name] for r in records], color=color, lw=0.8, alpha=0.45)
            cmd = [np.nan if r.get("command") is None else r["command"][name] for r in records]
            ax.plot(t, cmd, color=color, lw=1.6, label=name)
        held = np.array([r.get("state", "following") != "following" for r in records])
        if held.any() and len(t) > 1:
            ax.fill_between(t, 0, 1, where=held, transform=ax.get_xaxis_transform(), color="0.85", lw=0)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in list(axes.T.flat)[len(panels) :]:
        ax.axis("off")
    fig.suptitle("Imitation: raw prediction (thin) and safe command (thick); grey: holding")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


def _monitor(args: argparse.Namespace, robot: Any) -> Any:
    """The HoldMonitor the flags ask for, or None."""
    from dirigent.inference.confidence import Familiarity, HoldMonitor
    from dirigent.inference.imitator import resolve_checkpoint

    familiarity = None
    if args.hold != "off":
        folder = _run_folder(args.run, resolve_checkpoint) / "confidence"
        if args.hold == "on" or (folder / "familiarity.json").is_file():
            familiarity = Familiarity.load(folder)
    if args.max_spread is not None and args.samples < 2:
        raise ValueError("--max-spread needs --samples >= 2")
    if familiarity is None and args.max_spread is None:
        return None
    return HoldMonitor(familiarity, max_spread=args.max_spread, resume_frames=args.resume_frames)


def _run_folder(path: Path, resolve: Any) -> Path:
    """RUN for RUN, RUN/pretrained_model or RUN/checkpoints/last/pretrained_model."""
    ckpt = resolve(path)
    for parent in (ckpt, *ckpt.parents):
        if (parent / "split.json").is_file() or (parent / "confidence").is_dir():
            return parent
    return Path(path)


def fail(msg: Any) -> int:
    print(f"dirigent imitate: error: {msg}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from dirigent.inference.imitator import Imitator
    from dirigent.inference.safety import SafeCommand
    from dirigent.inference.stream import SourceError, open_source
    from dirigent.utils.device import default_device

    if args.fps is not None and not args.fps > 0:
        return fail(f"--fps must be > 0 frames/s, got {args.fps}")
    if args.max_frames is not None and args.max_frames < 1:
        return fail(f"--max-frames must be >= 1, got {args.max_frames}")
    if args.samples < 1 or args.resume_frames < 1:
        return fail("--samples and --resume-frames must be >= 1")
    if args.max_velocity <= 0:
        return fail("--max-velocity must be > 0 rad/s")
    if args.calibration_frames < 1:
        return fail("--calibration-frames must be >= 1")
    sink = None
    if args.method == "retarget":
        given = [
            flag
            for flag, bad in (
                ("--run", args.run is not None),
                ("--backend onnxruntime", args.backend != "torch"),
                ("--steps", args.steps is not None),
                ("--samples", args.samples != 1),
                ("--max-spread", args.max_spread is not None),
                ("--hold on", args.hold == "on"),
            )
            if bad
        ]
        if given:
            return fail(f"--method retarget uses no model: drop {', '.join(given)}")
        args.hold = "off"
    elif args.run is None:
        return fail("--run RUN is required (or --method retarget)")
    try:
        if args.method == "retarget":
            from dirigent.data.detect_poses import StreamDetector
            from dirigent.data.errors import DatasetError
            from dirigent.inference.retarget import LiveRetargeter
            from dirigent.robots import load_robot

            robot = load_robot(args.robot)
            try:
                detector = StreamDetector(args.pose_env)
            except DatasetError as e:
                return fail(e)
            imitator = None  # made once the source's frame rate is known (the One-Euro filter's period)
        elif args.backend == "onnxruntime":  # the exported graphs; the robot for limits, FK and rendering
            from dirigent.robots import load_robot

            imitator = Imitator.from_pretrained(args.run, backend="onnxruntime")
            robot = load_robot(imitator.meta["robot"])  # export only takes RGB models
        else:
            imitator = Imitator.from_pretrained(
                args.run, steps=args.steps, device=args.device or str(default_device()), seed=args.seed
            )
            if imitator.policy.cfg.condition != "rgb":
                return fail(
                    f"{args.run}: this model takes {imitator.policy.cfg.condition} keypoints, not frames"
                )
            robot = imitator.policy.robot
        names = list(robot.action_names) if imitator is None else imitator.action_names
        initial = _initial(args.initial, names)
        monitor = _monitor(args, robot)
        collision = None
        if args.collision == "on":
            from dirigent.inference.collision import CAPSULES, SelfCollision

            collision = SelfCollision(robot) if robot.name in CAPSULES else None
        source = open_source(video=args.video, camera=args.camera, frames=args.frames, fps=args.fps)
        if imitator is None:
            imitator = LiveRetargeter(
                robot,
                detector,
                source.fps,
                calibration_frames=args.calibration_frames,
                calibration=args.calibration,
            )
        safe = SafeCommand.for_robot(
            robot,
            max_velocity=args.max_velocity,
            dt=1.0 / source.fps,
            smoothing=args.smoothing,
            initial=initial,
            collision=collision,
        )
        if args.zmq:
            from dirigent.inference.sinks import ZmqSink

            sink = ZmqSink(args.zmq, warmup_s=args.zmq_warmup)
    except BaseException as e:
        if args.method == "retarget" and "detector" in locals():
            detector.close()  # the worker process goes with any early exit
        if isinstance(e, (FileNotFoundError, ValueError, KeyError, SourceError)):
            return fail(e)
        raise
    try:
        return _stream(args, imitator, source, safe, monitor, robot, names, collision, sink)
    finally:
        if hasattr(imitator, "close"):
            imitator.close()


def _stream(
    args: argparse.Namespace,
    imitator: Any,
    source: Any,
    safe: Any,
    monitor: Any,
    robot: Any,
    names: list[str],
    collision: Any,
    sink: Any,
) -> int:
    """The stream loop and its outputs (commands.jsonl, summary.json, trajectory.png, side_by_side.mp4)."""
    from dirigent.data.errors import DatasetError
    from dirigent.inference.stream import SourceError, StreamStats, imitate
    from dirigent.utils.progress import progress

    video = None
    if args.out is not None and not args.no_video:
        from dirigent.inference.side_by_side import SideBySideWriter

        video = SideBySideWriter(args.out / "side_by_side.mp4", robot, fps=source.fps)
    stats = StreamStats()
    stop = {"now": False}

    def on_sigint(signum: int, frame: Any) -> None:
        stop["now"] = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    jsonl = None
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        jsonl = open(args.out / "commands.jsonl", "w")  # noqa: SIM115 (closed in finally)
    total = args.max_frames or source.frame_count or None
    bar = progress(total=total, unit="frame", desc="imitate", file=sys.stderr)
    try:
        frames = imitate(
            imitator,
            source,
            safe,
            max_frames=args.max_frames,
            stats=stats,
            monitor=monitor,
            samples=args.samples,
            robot=robot,
            keep_frames=video is not None,
        )
        for rec in frames:
            row = {
                "type": "command",
                "frame": rec.frame,
                "time_s": round(rec.time_s, 6),
                "latency_ms": round(rec.latency_ms, 3),
                "dropped": rec.dropped,
                "state": rec.state,
                "event": rec.event,
                "command": None
                if rec.command is None
                else {n: float(v) for n, v in zip(names, rec.command, strict=True)},
                "raw": {n: float(v) for n, v in zip(names, rec.raw, strict=True)},
                "signals": {k: round(v, 4) for k, v in rec.signals.items()},
            }
            line = json.dumps(row)
            if jsonl is not None:
                jsonl.write(line + "\n")
                jsonl.flush()
            if args.stdout:
                print(line, flush=True)
            if sink is not None:
                sink.send(row)
            if video is not None:
                video.add(rec)
            bar.update(1)
            bar.set_postfix(ms=f"{rec.latency_ms:.1f}", refresh=False)
            if stop["now"]:
                break
    except (SourceError, DatasetError) as e:  # DatasetError: the pose detector's worker stopped
        return fail(e)
    finally:
        signal.signal(signal.SIGINT, previous)
        bar.close()
        source.close()
        if jsonl is not None:
            jsonl.close()
        if video is not None:
            video.close()
    summary = {
        "source": source.name,
        "fps": source.fps,
        "live": source.live,
        **stats.summary(),
        "rejected_commands": safe.rejected,
        "self_collisions_stopped": safe.collisions,
        "hold": None
        if monitor is None
        else {
            "familiarity_threshold": None if monitor.familiarity is None else monitor.familiarity.threshold,
            "max_spread_m": monitor.max_spread,
            "samples": args.samples,
            "resume_frames": args.resume_frames,
        },
        "collision_check": collision is not None,
        "backend": None if args.method == "retarget" else args.backend,
        "video": None if video is None else str(video.path),
        "interrupted": stop["now"],
        "max_velocity_rad_s": args.max_velocity,
        "smoothing": args.smoothing,
        "steps": imitator.steps,
        "method": args.method,
        **(
            {
                "robot": robot.name,
                "calibration": args.calibration,
                "calibration_frames": args.calibration_frames,
                "calibrated": imitator.calibrated,
                "scale": imitator.scale,
                "offset_m": {a: [round(float(x), 4) for x in o] for a, o in imitator.offset.items()},
            }
            if args.method == "retarget"
            else {}
        ),
        "run": None if args.run is None else str(args.run),
    }
    if sink is not None:
        sink.send({"type": "end", "summary": summary})
        sink.close()
    if args.out is not None:
        write_json_atomic(args.out / "summary.json", summary)
        if stats.frames:
            plot_trajectory(args.out / "commands.jsonl", names, args.out / "trajectory.png", robot)
    s = summary
    print(
        f"imitate: {s['frames']} frames from {s['source']} ({s['dropped']} dropped, {s['held']} held), model "
        "latency median "
        f"{s['latency_ms_median']:.1f} ms (p95 {s['latency_ms_p95']:.1f}), {s['frames_per_s']:.1f} frames/s"
        + (f"; wrote {args.out}" if args.out is not None else ""),
        file=sys.stderr,
    )
    return 130 if stop["now"] else 0
