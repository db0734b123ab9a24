"""Soak: N generated frames through `dirigent imitate`'s loop; memory stays flat and latency does not drift.

    .venv/bin/python benchmarks/imitate_soak.py --run outputs/demo/run --record       # 10,000 frames
    .venv/bin/python benchmarks/imitate_soak.py --run RUN --frames 50 --no-check      # a smoke run

Writes a video of N generated frames (a figure whose arms swing in front of a slowly changing background,
`--resolution` px) to OUT/soak.mp4, then runs `dirigent imitate --video OUT/soak.mp4 --out OUT/imitation` in
this process: the whole loop (decoding, the model, the hold, SafeCommand with the self-collision check,
commands.jsonl, side_by_side.mp4 unless --no-video, summary.json, trajectory.png). A thread samples the
process's resident memory (RSS) and the frames done every `--sample-s`. The figures compare the first window
after the warm-up (frames W..2W, W = N / 10) with the last (N-W..N): RSS growth in MB (and per 1,000 frames),
the median model latency of each window and their ratio, the loop's frames/s in each window.

Checks (exit 1 when one fails; `--no-check` reports only, as at smoke sizes): RSS growth at most
`--max-rss-growth-mb` (64 MB) and last / first median latency at most `--max-drift` (1.25). `--record` writes
a results record to docs/results/imitate_soak/ (`dirigent.utils.records`); `--json PATH` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dirigent.cli import main as dirigent_main

BENCHMARK = "imitate_soak"


def rss_mb() -> float:
    """This process's resident set size in MB (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KB on Linux, the peak


def write_soak_video(path: Path, frames: int, size: int, fps: float, seed: int = 0) -> None:
    """`frames` generated BGR frames: a figure (torso, head, two arms swinging) on a drifting background."""
    rng = np.random.default_rng(seed)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size, size))
    if not writer.isOpened():
        raise SystemExit(f"{path}: OpenCV cannot write an mp4v video here")
    noise = rng.integers(0, 24, (size, size, 3), dtype=np.uint8)
    c = size // 2
    for k in range(frames):
        t = k / fps
        background = (60 + 40 * np.sin(0.05 * t + np.array([0.0, 2.0, 4.0]))).astype(np.uint8)
        img = np.empty((size, size, 3), np.uint8)
        img[:] = background
        img += noise
        cv2.rectangle(
            img, (c - size // 10, c - size // 8), (c + size // 10, c + size // 3), (40, 90, 160), -1
        )
        cv2.circle(img, (c, c - size // 5), size // 14, (150, 180, 220), -1)
        for side, phase in ((-1, 0.0), (1, 1.7)):
            a = 1.2 * np.sin(2 * np.pi * 0.4 * t + phase)
            shoulder = (c + side * size // 10, c - size // 10)
            hand = (int(shoulder[0] + side * size / 4 * np.cos(a)), int(shoulder[1] - size / 4 * np.sin(a)))
            cv2.line(img, shoulder, hand, (150, 180, 220), max(size // 40, 1))
        writer.write(img)
    writer.release()


class Sampler(threading.Thread):
    """Every `period_s`: (seconds, RSS MB, frames written to commands.jsonl so far)."""

    def __init__(self, jsonl: Path, period_s: float) -> None:
        super().__init__(daemon=True)
        self.jsonl, self.period_s = jsonl, period_s
        self.samples: list[tuple[float, float, int]] = []
        self._done = threading.Event()

    def run(self) -> None:
        t0, lines, fh = time.monotonic(), 0, None
        while True:
            if fh is None and self.jsonl.is_file():
                fh = open(self.jsonl, "rb")  # noqa: SIM115 (closed below)
            if fh is not None:
                lines += fh.read().count(b"\n")
            self.samples.append((time.monotonic() - t0, rss_mb(), lines))
            if self._done.wait(self.period_s):
                break
        if fh is not None:
            fh.close()

    def stop(self) -> None:
        self._done.set()
        self.join()


def _at(samples: list[tuple[float, float, int]], frames: int) -> tuple[float, float]:
    """(seconds, RSS MB) of the first sample with at least `frames` frames done (the last one otherwise)."""
    for s in samples:
        if s[2] >= frames:
            return s[0], s[1]
    return samples[-1][0], samples[-1][1]


def figures_of(
    rows: list[dict[str, Any]], samples: list[tuple[float, float, int]], summary: dict[str, Any]
) -> dict[str, Any]:
    n = len(rows)
    w = max(n // 10, 1)
    lat = np.array([r["latency_ms"] for r in rows])
    first, last = lat[w : 2 * w] if n >= 3 * w else lat[:w], lat[n - w :]
    t1, rss1 = _at(samples, 2 * w)
    t0, rss0 = _at(samples, w)
    tn1, rss_end = _at(samples, n)
    tn0, _ = _at(samples, n - w)
    growth = rss_end - rss1
    return {
        "frames": n,
        "window_frames": w,
        "rss_mb_start": round(rss0, 1),
        "rss_mb_after_warmup": round(rss1, 1),
        "rss_mb_end": round(rss_end, 1),
        "rss_mb_peak": round(max(s[1] for s in samples), 1),
        "rss_growth_mb": round(growth, 1),
        "rss_growth_mb_per_1000_frames": round(1000 * growth / max(n - 2 * w, 1), 2),
        "latency_ms_median_first": round(float(np.median(first)), 3),
        "latency_ms_median_last": round(float(np.median(last)), 3),
        "latency_drift": round(float(np.median(last) / max(np.median(first), 1e-9)), 3),
        "loop_fps_first": round(w / max(t1 - t0, 1e-9), 2),
        "loop_fps_last": round(w / max(tn1 - tn0, 1e-9), 2),
        "frames_per_s": round(summary["frames_per_s"], 2),
        "held": summary["held"],
        "exit": summary.get("exit"),
    }


def record(figures: dict[str, Any], command: str) -> Path:
    """The results record: `dirigent.utils.records` where it exists, else the same fields by hand."""
    try:
        from dirigent.utils.records import write_record
    except ImportError:
        write_record = None
    if write_record is not None:
        return write_record(BENCHMARK, figures, command)
    import datetime as dt
    import subprocess

    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    cpu = cpu_info()
    date = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d")
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = None
    path = Path(os.environ.get("DIRIGENT_RESULTS_DIR", "docs/results")) / BENCHMARK / f"{date}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = {"benchmark": BENCHMARK, "date": date, "cpu": cpu, "git_commit": commit, "command": command}
    write_json_atomic(path, {**rec, "figures": figures})
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a run folder (`dirigent train`)")
    parser.add_argument("--frames", type=int, default=10_000, help="generated frames to stream")
    parser.add_argument("--resolution", type=int, default=128, help="frame size in pixels")
    parser.add_argument("--fps", type=float, default=30.0, help="the video's frame rate (= command rate)")
    parser.add_argument("--out", type=Path, default=Path("/tmp/dirigent_imitate_soak"))
    parser.add_argument("--no-video", action="store_true", help="imitate without side_by_side.mp4")
    parser.add_argument("--sample-s", type=float, default=0.2, help="RSS sampling period, seconds")
    parser.add_argument("--max-rss-growth-mb", type=float, default=64.0)
    parser.add_argument("--max-drift", type=float, default=1.25, help="last / first window median latency")
    parser.add_argument("--no-check", action="store_true", help="report only (smoke sizes are too noisy)")
    parser.add_argument("--record", action="store_true", help="write docs/results/imitate_soak/ record")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    parser.add_argument("extra", nargs="*", help="more `dirigent imitate` flags, after --")
    args = parser.parse_args(argv)
    if args.frames < 10:
        parser.error("--frames must be >= 10 (windows of a tenth)")
    args.out.mkdir(parents=True, exist_ok=True)
    video, out = args.out / "soak.mp4", args.out / "imitation"
    t = time.monotonic()
    write_soak_video(video, args.frames, args.resolution, args.fps)
    print(f"soak: {args.frames} frames written in {time.monotonic() - t:.1f} s -> {video}", file=sys.stderr)
    imitate = ["imitate", "--run", str(args.run), "--video", str(video), "--out", str(out)]
    imitate += ["--no-video"] if args.no_video else []
    sampler = Sampler(out / "commands.jsonl", args.sample_s)
    if (out / "commands.jsonl").exists():
        (out / "commands.jsonl").unlink()
    sampler.start()
    try:
        code = dirigent_main([*imitate, *args.extra])
    finally:
        sampler.stop()
    if code != 0:
        print(f"soak: `dirigent {' '.join(imitate)}` exited with {code}", file=sys.stderr)
        return code
    rows = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines() if line.strip()]
    rows = [r for r in rows if not r.get("gap")]
    summary = json.loads((out / "summary.json").read_text())
    figures = figures_of(rows, sampler.samples, summary)
    figures.update(
        resolution=args.resolution,
        side_by_side_video=not args.no_video,
        run=str(args.run),
        imitate_flags=args.extra,
        checks={"max_rss_growth_mb": args.max_rss_growth_mb, "max_drift": args.max_drift},
    )
    ok = figures["rss_growth_mb"] <= args.max_rss_growth_mb and figures["latency_drift"] <= args.max_drift
    figures["passed"] = bool(ok)
    print(json.dumps(figures, indent=2))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2))
    if args.record:
        command = "python benchmarks/imitate_soak.py " + " ".join(argv if argv is not None else sys.argv[1:])
        print(f"soak: record -> {record(figures, command)}", file=sys.stderr)
    if not ok and not args.no_check:
        print(
            f"soak: FAILED: RSS grew {figures['rss_growth_mb']} MB (max {args.max_rss_growth_mb}), latency "
            f"drift {figures['latency_drift']} (max {args.max_drift})",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
