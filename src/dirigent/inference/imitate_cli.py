"""`dirigent imitate --run RUN (--video FILE | --camera N | --frames DIR) [--out DIR] [--stdout]`.

Runs a trained model on every frame of a video (or live on a camera, or on a folder of images) and turns each
prediction into a safe robot command (`SafeCommand`: finite, inside the joint limits, rate limited to
`--max-velocity` rad/s at the command period 1 / fps). With `--out DIR` it writes

- `commands.jsonl`: one line per processed frame, flushed as it goes (an interruption keeps every line):
  ``{"frame", "time_s", "latency_ms", "dropped", "command": {name: value}, "raw": {name: value}}``;
- `summary.json`: source, frames, dropped frames, latency median / p95 / max, frames/s, settings;
- `trajectory.png`: the raw prediction and the safe command of every action over time, per arm and hand.

`--stdout` prints each line of `commands.jsonl` to stdout as well, for piping into a robot driver. Ctrl-C
stops after the current frame and still writes the summary and the plot.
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
    parser.add_argument("--run", required=True, type=Path, help="a run folder or a pretrained_model folder")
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
            ax.plot(t, [r["command"][name] for r in records], color=color, lw=1.6, label=name)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in list(axes.T.flat)[len(panels) :]:
        ax.axis("off")
    fig.suptitle("Imitation: raw prediction (thin) and safe command (thick)")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


def run(args: argparse.Namespace) -> int:
    from dirigent.inference.imitator import Imitator
    from dirigent.inference.safety import SafeCommand
    from dirigent.inference.stream import SourceError, StreamStats, imitate, open_source
    from dirigent.utils.device import default_device
    from dirigent.utils.progress import progress

    def fail(msg: Any) -> int:
        print(f"dirigent imitate: error: {msg}", file=sys.stderr)
        return 2

    if args.fps is not None and not args.fps > 0:
        return fail(f"--fps must be > 0 frames/s, got {args.fps}")
    if args.max_frames is not None and args.max_frames < 1:
        return fail(f"--max-frames must be >= 1, got {args.max_frames}")
    try:
        imitator = Imitator.from_pretrained(
            args.run, steps=args.steps, device=args.device or str(default_device()), seed=args.seed
        )
        if imitator.policy.cfg.condition != "rgb":
            return fail(f"{args.run}: this model takes {imitator.policy.cfg.condition} keypoints, not frames")
        names = imitator.action_names
        initial = _initial(args.initial, names)
        source = open_source(video=args.video, camera=args.camera, frames=args.frames, fps=args.fps)
    except (FileNotFoundError, ValueError, KeyError, SourceError) as e:
        return fail(e)
    if args.max_velocity <= 0:
        return fail("--max-velocity must be > 0 rad/s")
    safe = SafeCommand.for_robot(
        imitator.policy.robot,
        max_velocity=args.max_velocity,
        dt=1.0 / source.fps,
        smoothing=args.smoothing,
        initial=initial,
    )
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
        for rec in imitate(imitator, source, safe, max_frames=args.max_frames, stats=stats):
            row = {
                "frame": rec.frame,
                "time_s": round(rec.time_s, 6),
                "latency_ms": round(rec.latency_ms, 3),
                "dropped": rec.dropped,
                "command": {n: float(v) for n, v in zip(names, rec.command, strict=True)},
                "raw": {n: float(v) for n, v in zip(names, rec.raw, strict=True)},
            }
            line = json.dumps(row)
            if jsonl is not None:
                jsonl.write(line + "\n")
                jsonl.flush()
            if args.stdout:
                print(line, flush=True)
            bar.update(1)
            bar.set_postfix(ms=f"{rec.latency_ms:.1f}", refresh=False)
            if stop["now"]:
                break
    except SourceError as e:
        return fail(e)
    finally:
        signal.signal(signal.SIGINT, previous)
        bar.close()
        source.close()
        if jsonl is not None:
            jsonl.close()
    summary = {
        "source": source.name,
        "fps": source.fps,
        "live": source.live,
        **stats.summary(),
        "rejected_commands": safe.rejected,
        "interrupted": stop["now"],
        "max_velocity_rad_s": args.max_velocity,
        "smoothing": args.smoothing,
        "steps": imitator.steps,
        "run": str(args.run),
    }
    if args.out is not None:
        write_json_atomic(args.out / "summary.json", summary)
        if stats.frames:
            robot = imitator.policy.robot
            plot_trajectory(args.out / "commands.jsonl", names, args.out / "trajectory.png", robot)
    s = summary
    print(
        f"imitate: {s['frames']} frames from {s['source']} ({s['dropped']} dropped), model latency median "
        f"{s['latency_ms_median']:.1f} ms (p95 {s['latency_ms_p95']:.1f}), {s['frames_per_s']:.1f} frames/s"
        + (f"; wrote {args.out}" if args.out is not None else ""),
        file=sys.stderr,
    )
    return 130 if stop["now"] else 0
