"""`dirigent imitate --run RUN (--video FILE | --camera N | --frames DIR) [--out DIR] [--stdout]`.

Runs a trained model on every frame of a video (or live on a camera, or on a folder of images) and turns each
prediction into a safe robot command (`SafeCommand`: finite, inside the joint limits, rate limited to
`--max-velocity` rad/s at the command period 1 / fps, free of self-collision). The robot holds still (sends
its last command again) when the frame is unfamiliar to the model (the hold: on whenever the run has its
familiarity calibration, RUN/confidence, which `dirigent train` leaves; `--no-hold` to go without) or its K
samples disagree (`--samples K --max-spread M`). A live camera or a robot sink (`--zmq`) refuses a run without
the calibration unless `--no-hold` is given. With `--out DIR` it writes

- `commands.jsonl`: one line per processed frame, flushed as it goes (an interruption keeps every line); the
  schema is in `dirigent.inference.sinks` (frame, time, latency, state, event, command, raw, signals);
- `summary.json`: source, frames, dropped and held frames, latency median / p95 / max, frames/s, settings,
  whether the hold was on and why (`hold`), unreadable frames skipped (`bad_frames`), how the stream ended
  (`exit`: end, interrupted, terminated, error, source_lost);
- `trajectory.png`: the raw prediction and the safe command of every action over time, per arm and hand;
- `side_by_side.mp4`: the input frame beside NICOL in the commanded pose (the raw prediction as a ghost),
  with frame number, latency and state (`--no-video` to skip).

`--stdout` prints each line to stdout as well; `--zmq tcp://127.0.0.1:5555` publishes it on a ZeroMQ PUB
socket. Ctrl-C or SIGTERM stops after the current frame, and an error ends the stream: the summary, the plot
and the video are written on every exit. An unreadable image of a `--frames` folder is skipped and named in
the summary (`--fail-on-bad-frame`: an error); a camera that stops delivering holds the last command and is
retried for `--camera-retry-s` seconds, then the stream ends.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.inference.trajectory_plot import plot_trajectory
from dirigent.utils.io import write_json_atomic

__all__ = ["configure", "plot_trajectory", "run"]
BAD_FRAMES_LISTED = 100
"""summary.json names at most this many unreadable frames (and counts them all)."""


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
        "--retarget-fit",
        type=Path,
        default=None,
        help="retarget: a fit.json of `dirigent.inference.retarget_fit` (per-axis gains fitted on people "
        "with known robot poses: the study's retarget_fair row); the calibration frames then only fix the "
        "person's frame",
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
        help="hold still on unfamiliar frames: auto = when RUN/confidence exists (`dirigent train` fits it, "
        "or `dirigent calibrate`); a camera or --zmq refuses a run without it unless --no-hold",
    )
    parser.add_argument(
        "--no-hold",
        action="store_true",
        help="run without the hold (same as --hold off), also on a camera or with --zmq",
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
        help="self-collision check of every command (on: a robot without a collision model is refused)",
    )
    parser.add_argument(
        "--no-collision-check",
        action="store_true",
        help="run without the self-collision check (the same as --collision off; summary.json says so)",
    )
    parser.add_argument("--zmq", default=None, metavar="ADDRESS", help="also publish on a ZeroMQ PUB socket")
    parser.add_argument("--zmq-warmup", type=float, default=0.5, help="seconds to wait for subscribers")
    parser.add_argument("--no-video", action="store_true", help="do not write side_by_side.mp4")
    parser.add_argument(
        "--video-inline",
        action="store_true",
        help="live sources too: render side_by_side.mp4 in the command loop, not in its own thread",
    )
    parser.add_argument(
        "--fail-on-bad-frame",
        action="store_true",
        help="an unreadable image of --frames ends the stream with an error (default: skipped and counted)",
    )
    parser.add_argument(
        "--camera-retry-s",
        type=float,
        default=5.0,
        help="a camera that stops delivering: hold the last command, retry for this many seconds, then end",
    )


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


def _monitor(args: argparse.Namespace, robot: Any) -> tuple[Any, dict[str, Any]]:
    """The HoldMonitor the flags ask for (or None) and summary.json's "hold": on or off, and why.

    Raises ValueError for a live camera or a robot sink (--zmq) with no calibration and no --no-hold."""
    from dirigent.inference.calibrate import CONFIDENCE_DIR, REPORT_NAME, weights_step
    from dirigent.inference.confidence import META_NAME, Familiarity, HoldMonitor
    from dirigent.inference.imitator import resolve_checkpoint

    if args.max_spread is not None and args.samples < 2:
        raise ValueError("--max-spread needs --samples >= 2")
    familiarity, info = None, {"on": False}
    if args.method == "retarget":
        info["reason"] = "--method retarget (no model features)"
    elif args.hold == "off":
        info["reason"] = "--no-hold" if args.no_hold else "--hold off"
    else:
        run_folder = _run_folder(args.run, resolve_checkpoint)
        folder = run_folder / CONFIDENCE_DIR
        if args.hold == "on" or (folder / META_NAME).is_file():
            familiarity = Familiarity.load(folder)  # names the missing file and `dirigent calibrate`
            report = folder / REPORT_NAME
            info = {"on": True, "source": str(report if report.is_file() else folder / META_NAME)}
            fitted, now = familiarity.info.get("weights_step"), weights_step(args.run)
            if fitted is not None and now is not None and int(fitted) != now:
                info["stale"] = f"fitted on the weights of step {fitted}, the run is at step {now}"
                print(
                    f"dirigent imitate: warning: {folder}: {info['stale']}; refit with "
                    f"`dirigent calibrate --run {run_folder}`",
                    file=sys.stderr,
                )
        else:
            fix = f"`dirigent calibrate --run {run_folder}`"
            if args.camera is not None or args.zmq:
                where = "a live camera" if args.camera is not None else "a robot sink (--zmq)"
                raise ValueError(
                    f"{run_folder}: no hold calibration ({folder / META_NAME} not found); {where} needs "
                    f"it so that the robot holds still on unfamiliar scenes: run {fix} (or retrain), or "
                    "pass --no-hold to go without"
                )
            info["reason"] = f"no calibration in {folder} (run {fix})"
            print(f"dirigent imitate: warning: the hold is off: {info['reason']}", file=sys.stderr)
    if familiarity is None and args.max_spread is None:
        return None, info
    if familiarity is None:
        info = {"on": True, "source": "--max-spread", "familiarity": info.get("reason")}
    monitor = HoldMonitor(familiarity, max_spread=args.max_spread, resume_frames=args.resume_frames)
    info.update(
        familiarity_threshold=None if familiarity is None else familiarity.threshold,
        max_spread_m=args.max_spread,
        samples=args.samples,
        resume_frames=args.resume_frames,
    )
    return monitor, info


def _run_folder(path: Path, resolve: Any) -> Path:
    """RUN for RUN, RUN/pretrained_model or RUN/checkpoints/last/pretrained_model."""
    ckpt = resolve(path)
    for parent in (ckpt, *ckpt.parents):
        if (parent / "split.json").is_file() or (parent / "confidence").is_dir():
            return parent
    return Path(path)


def _collision_checker(args: argparse.Namespace, robot: Any) -> Any:
    """The self-collision checker, None when switched off; a robot without a model is refused."""
    if args.collision == "off" or args.no_collision_check:
        return None
    from dirigent.inference.collision import SelfCollision, collision_model

    if collision_model(robot) is None:
        raise ValueError(
            f"robot {robot.name!r} has no self-collision model (a spec's `collision:` file, which "
            "`dirigent robots import` writes); give --no-collision-check to run without the check"
        )
    return SelfCollision(robot)


def fail(msg: Any) -> int:
    print(f"dirigent imitate: error: {msg}", file=sys.stderr)
    return 2


class _Stop:
    """SIGINT (Ctrl-C) or SIGTERM: stop after the current frame, and still write every output; a second
    Ctrl-C stops at once (a KeyboardInterrupt, which the outputs survive as well)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _Stop:
        if threading.current_thread() is threading.main_thread():  # handlers only exist there
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if self.signum is None:
            print(f"\nimitate: {signal.Signals(signum).name}: stopping after this frame", file=sys.stderr)
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)


def run(args: argparse.Namespace) -> int:
    with _Stop() as stop:
        return _run(args, stop)


def _run(args: argparse.Namespace, stop: _Stop) -> int:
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
    if not args.camera_retry_s >= 0:
        return fail(f"--camera-retry-s must be >= 0 seconds, got {args.camera_retry_s}")
    if args.no_hold:
        if args.hold == "on":
            return fail("--no-hold and --hold on contradict each other: give one")
        args.hold = "off"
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
            fit = None
            if args.retarget_fit is not None:
                from dirigent.inference.retarget_fit import RetargetFit

                try:
                    fit = RetargetFit.load(args.retarget_fit)
                except (OSError, ValueError, TypeError) as e:
                    return fail(f"--retarget-fit {args.retarget_fit}: {e}")
                if fit.robot != robot.name:
                    return fail(f"{args.retarget_fit}: a fit for robot {fit.robot!r}, not {robot.name!r}")
            collision = _collision_checker(args, robot)  # refused here, before the detector
            try:
                detector = StreamDetector(args.pose_env)
            except DatasetError as e:
                return fail(e)
            imitator = None  # made once the source's frame rate is known (the One-Euro filter's period)
        elif args.backend == "onnxruntime":  # the exported graphs; the robot for limits, FK and rendering
            from dirigent.models.checkpoint import checkpoint_robot

            imitator = Imitator.from_pretrained(args.run, backend="onnxruntime")
            robot = checkpoint_robot(imitator.directory)  # export only takes RGB models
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
        monitor, hold = _monitor(args, robot)
        if args.method != "retarget":
            collision = _collision_checker(args, robot)
        source = open_source(
            video=args.video,
            camera=args.camera,
            frames=args.frames,
            fps=args.fps,
            strict=args.fail_on_bad_frame,
            reconnect_s=args.camera_retry_s,
        )
        if imitator is None:
            imitator = LiveRetargeter(
                robot,
                detector,
                source.fps,
                calibration_frames=args.calibration_frames,
                calibration=args.calibration,
                fit=fit,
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
        if "source" in locals():
            source.close()
        if isinstance(e, (FileNotFoundError, ValueError, KeyError, SourceError)):
            return fail(e)
        raise
    try:
        return _stream(args, stop, imitator, source, safe, monitor, hold, robot, names, collision, sink)
    finally:
        if hasattr(imitator, "close"):
            imitator.close()


def _row(rec: Any, names: list[str]) -> dict[str, Any]:
    """One line of commands.jsonl (the schema in `dirigent.inference.sinks`)."""
    return {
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
        **({"gap": True} if rec.gap else {}),
    }


def _stream(
    args: argparse.Namespace,
    stop: _Stop,
    imitator: Any,
    source: Any,
    safe: Any,
    monitor: Any,
    hold: dict[str, Any],
    robot: Any,
    names: list[str],
    collision: Any,
    sink: Any,
) -> int:
    """The stream loop and its outputs (commands.jsonl, summary.json, trajectory.png, side_by_side.mp4),
    which are written however the loop ends: the end of the input, a signal, an error."""
    from dirigent.data.errors import DatasetError
    from dirigent.inference.stream import SourceError, StreamStats, imitate
    from dirigent.utils.progress import progress

    stats = StreamStats()
    video = jsonl = None
    outcome: dict[str, Any] = {"exit": "end", "error": None}
    try:
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            jsonl = open(args.out / "commands.jsonl", "w")  # noqa: SIM115 (closed in _finish)
            if not args.no_video:
                from dirigent.inference import side_by_side as sbs

                path = args.out / "side_by_side.mp4"
                # Live, the video is rendered in a thread of its own, so a slow picture is dropped from the
                # video rather than delaying a command; from a file inline, which is as fast on 2 cores
                # (docs/research/speed.md: the thread competes with the model's threads).
                video = (
                    sbs.BackgroundSideBySideWriter(path, robot, fps=source.fps, live=True)
                    if source.live and not args.video_inline
                    else sbs.SideBySideWriter(path, robot, fps=source.fps)
                )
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
            for rec in frames if stop.signum is None else ():
                row = _row(rec, names)
                line = json.dumps(row)
                if jsonl is not None:
                    jsonl.write(line + "\n")
                    jsonl.flush()
                if args.stdout:
                    print(line, flush=True)
                if sink is not None:
                    sink.send(row)
                if video is not None and not rec.gap:
                    try:
                        video.add(rec)
                    except Exception as e:  # live: the robot goes on without the video
                        if not source.live:
                            raise
                        outcome["video_error"] = f"{type(e).__name__}: {e}"
                        print(f"dirigent imitate: warning: video stopped ({e})", file=sys.stderr)
                        with contextlib.suppress(Exception):
                            video.close()  # ends its thread; the file keeps what was written
                        video = None
                if not rec.gap:
                    bar.update(1)
                    bar.set_postfix(ms=f"{rec.latency_ms:.1f}", refresh=False)
                if stop.signum is not None:
                    break
        finally:
            bar.close()
    except (SourceError, DatasetError) as e:  # DatasetError: the pose detector's worker stopped
        outcome.update(exit="error", error=str(e))
        fail(e)
    except KeyboardInterrupt:  # a second Ctrl-C
        stop.signum = stop.signum or signal.SIGINT
    except BaseException as e:
        outcome.update(exit="error", error=f"{type(e).__name__}: {e}")
        raise
    finally:
        summary = _finish(
            args,
            stop,
            outcome,
            imitator,
            source,
            safe,
            hold,
            robot,
            names,
            collision,
            sink,
            stats,
            video,
            jsonl,
        )
    if outcome["exit"] == "error":
        return 2
    s = summary
    print(
        f"imitate: {s['frames']} frames from {s['source']} ({s['dropped']} dropped, {s['held']} held, "
        f"{s['bad_frames']} unreadable), model latency median "
        f"{s['latency_ms_median']:.1f} ms (p95 {s['latency_ms_p95']:.1f}), {s['frames_per_s']:.1f} frames/s"
        + (f"; {s['exit']}" if s["exit"] != "end" else "")
        + (f"; wrote {args.out}" if args.out is not None else ""),
        file=sys.stderr,
    )
    return 128 + int(stop.signum) if stop.signum else 0


def _finish(
    args: argparse.Namespace,
    stop: _Stop,
    outcome: dict[str, Any],
    imitator: Any,
    source: Any,
    safe: Any,
    hold: dict[str, Any],
    robot: Any,
    names: list[str],
    collision: Any,
    sink: Any,
    stats: Any,
    video: Any,
    jsonl: Any,
) -> dict[str, Any]:
    """Close the source and the outputs, then write summary.json and trajectory.png; each step on its own,
    so that one failing (a full disk, say) does not take the others with it."""

    def attempt(what: str, step: Any) -> None:
        try:
            step()
        except Exception as e:  # noqa: BLE001 (reported; the other outputs still get written)
            print(f"dirigent imitate: warning: could not {what} ({type(e).__name__}: {e})", file=sys.stderr)

    attempt("close the source", source.close)
    if jsonl is not None:
        attempt("close commands.jsonl", jsonl.close)
    if video is not None:
        attempt("finish side_by_side.mp4", video.close)
    if stop.signum is not None and outcome["exit"] == "end":
        outcome["exit"] = "terminated" if stop.signum == signal.SIGTERM else "interrupted"
    elif getattr(source, "lost", False) and outcome["exit"] == "end":
        outcome["exit"] = "source_lost"
    bad = list(getattr(source, "bad_frames", []))
    summary = {
        "source": source.name,
        "fps": source.fps,
        "live": source.live,
        **stats.summary(),
        "bad_frames": len(bad),
        "bad_frame_list": bad[:BAD_FRAMES_LISTED],
        "source_lost": bool(getattr(source, "lost", False)),
        "exit": outcome["exit"],
        "error": outcome["error"],
        "rejected_commands": safe.rejected,
        "self_collisions_stopped": safe.collisions,
        "hold": hold,
        "collision_check": collision is not None,
        "collision_check_off_because": None if collision is not None else "--no-collision-check",
        "backend": None if args.method == "retarget" else args.backend,
        "video": None if video is None else str(video.path),
        "video_frames_dropped": None if video is None else getattr(video, "dropped", 0),
        "video_error": outcome.get("video_error"),
        "interrupted": stop.signum is not None,
        "max_velocity_rad_s": args.max_velocity,
        "smoothing": args.smoothing,
        "steps": getattr(imitator, "steps", None),
        "method": args.method,
        **(
            {
                "robot": robot.name,
                "calibration": imitator.calibration,
                "retarget_fit": None if args.retarget_fit is None else str(args.retarget_fit),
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
        attempt("send the end message", lambda: sink.send({"type": "end", "summary": summary}))
        attempt("close the ZeroMQ socket", sink.close)
    if args.out is not None:
        attempt("write summary.json", lambda: write_json_atomic(args.out / "summary.json", summary))
        if (args.out / "commands.jsonl").is_file():
            jsonl_path, png = args.out / "commands.jsonl", args.out / "trajectory.png"
            attempt("plot trajectory.png", lambda: plot_trajectory(jsonl_path, names, png, robot))
    return summary
