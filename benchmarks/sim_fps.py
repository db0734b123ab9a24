"""End-to-end speed of `dirigent sim record` on this machine: frames/s and milliseconds per stage.

    .venv/bin/python benchmarks/sim_fps.py                        # 2 people x 40 s, at 128 and at 256 px
    .venv/bin/python benchmarks/sim_fps.py --workers 1 --resolution 256 --seconds 60
    .venv/bin/python benchmarks/sim_fps.py --participants 1 --recordings 3 --targets 600 --record

Stages: ik (robot demonstration, pk.PseudoInverseIK), imitation (joint log, FK, the person's arm IK),
render (scene build + MuJoCo offscreen frames), encode/write (JPEG, parquet, stats); with workers (parallel
recordings, `sim record --workers`) ik, imitation and render are the workers' seconds summed, and wait is
the time the writer waited for their frames. The machine may be shared, so the load average and the share
of CPU time other processes used during each run are printed too.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from typing import Any


def _cpu_ticks() -> tuple[int, int]:
    with open("/proc/stat") as fh:
        vals = [int(v) for v in fh.readline().split()[1:]]
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    return sum(vals) - idle, sum(vals)


def _children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


def measure(args: argparse.Namespace, resolution: int) -> dict[str, Any]:
    """One `record` run at `resolution` into a scratch folder: frames/s, stages and the machine's load."""
    from dirigent.sim.recorder import RecordSettings, record

    out = tempfile.mkdtemp(prefix="sim_fps_")
    settings = RecordSettings(
        participants=args.participants,
        recordings=args.recordings,
        seconds=None if args.targets else args.seconds,
        targets=args.targets,
        resolution=resolution,
        seed=args.seed,
        shadows=args.shadows,
    )
    load0 = os.getloadavg()
    busy0, total0 = _cpu_ticks()
    own0 = time.process_time() + _children_cpu()
    try:
        summary = record(out, settings, progress_bar=False, workers=args.workers)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    busy1, total1 = _cpu_ticks()
    hz = os.sysconf("SC_CLK_TCK")
    own = (time.process_time() + _children_cpu() - own0) * hz  # workers are reaped children
    others = max(0.0, (busy1 - busy0) - own) / max(1, total1 - total0)
    frames = summary["frames"]
    return {
        "resolution": resolution,
        "frames": frames,
        "seconds": summary["seconds"],
        "frames_per_s": summary["fps"],
        "ms_per_frame": {k: 1000 * v / max(frames, 1) for k, v in summary["stages"].items()},
        "stages_seconds": summary["stages"],
        "load_average_before": load0,
        "load_average_after": os.getloadavg(),
        "cpu_share_other_processes": others,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=2)
    ap.add_argument("--recordings", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--targets", type=int, default=None, help="targets per recording (instead of --seconds)")
    ap.add_argument("--resolution", type=int, nargs="+", default=[128, 256], help="one run per resolution")
    ap.add_argument("--workers", type=int, default=None, help="sim record --workers (default: its own)")
    ap.add_argument("--shadows", action="store_true", help="render shadows (512 px map)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None, help="also write the numbers to this file")
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/sim_fps/")
    ap.add_argument("--record-name", default=None, help="tells apart records of one day and CPU")
    args = ap.parse_args(argv)

    runs = []
    for res in args.resolution:
        r = measure(args, res)
        runs.append(r)
        print(
            f"{r['frames']} frames in {r['seconds']:.1f} s: {r['frames_per_s']:.1f} frames/s "
            f"({res}x{res}, shadows {'on' if args.shadows else 'off'}, workers {args.workers or 'auto'})"
        )
        for k, v in r["ms_per_frame"].items():
            print(f"  {k:13s} {r['stages_seconds'][k]:7.2f} s  {v:6.2f} ms/frame")
        print(
            f"  load average {r['load_average_before'][0]:.2f} -> {r['load_average_after'][0]:.2f}; "
            f"other processes used {100 * r['cpu_share_other_processes']:.0f} % of the CPU"
        )
    # The headline (frames, frames_per_s, ms_per_frame: the docs' table) is the largest resolution.
    result = {
        **max(runs, key=lambda r: r["resolution"]),
        "by_resolution": {str(r["resolution"]): r for r in runs},
        "participants": args.participants,
        "recordings": args.recordings,
        "seconds_per_recording": None if args.targets else args.seconds,
        "targets": args.targets,
        "workers": args.workers,
        "shadows": args.shadows,
        "cpus": os.cpu_count(),
    }
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("sim_fps", result, command_line(argv), name=args.record_name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
