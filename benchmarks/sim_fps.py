"""End-to-end speed of `dirigent sim record` on this machine: frames/s and seconds per stage.

    .venv/bin/python benchmarks/sim_fps.py                        # 2 people x 1 recording x 40 s at 256 px
    .venv/bin/python benchmarks/sim_fps.py --participants 1 --recordings 3 --targets 600   # one paper person
    .venv/bin/python benchmarks/sim_fps.py --seconds 120 --participants 3 --shadows --json sim.json

Stages: ik (robot demonstration, pk.PseudoInverseIK), imitation (joint log, FK, the person's arm IK),
render (scene build + MuJoCo offscreen frames), encode/write (JPEG, parquet, stats). The machine may be
shared, so the load average and the share of CPU time other processes used during the run are printed too.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time


def _cpu_ticks() -> tuple[int, int]:
    with open("/proc/stat") as fh:
        vals = [int(v) for v in fh.readline().split()[1:]]
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    return sum(vals) - idle, sum(vals)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=2)
    ap.add_argument("--recordings", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--targets", type=int, default=None, help="targets per recording (instead of --seconds)")
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--shadows", action="store_true", help="render shadows (512 px map)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=str, default=None, help="also write the numbers to this file")
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/sim_fps/")
    args = ap.parse_args(argv)

    from dirigent.sim.recorder import RecordSettings, record

    out = tempfile.mkdtemp(prefix="sim_fps_")
    settings = RecordSettings(
        participants=args.participants,
        recordings=args.recordings,
        seconds=None if args.targets else args.seconds,
        targets=args.targets,
        resolution=args.resolution,
        seed=args.seed,
        shadows=args.shadows,
    )
    load0 = os.getloadavg()
    busy0, total0 = _cpu_ticks()
    own0 = time.process_time()
    try:
        summary = record(out, settings, progress_bar=False)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    busy1, total1 = _cpu_ticks()
    hz = os.sysconf("SC_CLK_TCK")
    own = (time.process_time() - own0) * hz
    others = max(0.0, (busy1 - busy0) - own) / max(1, total1 - total0)
    load1 = os.getloadavg()
    frames = summary["frames"]
    result = {
        "frames": frames,
        "seconds": summary["seconds"],
        "frames_per_second": summary["fps"],
        "stages_seconds": summary["stages"],
        "stages_ms_per_frame": {k: 1000 * v / max(frames, 1) for k, v in summary["stages"].items()},
        "resolution": args.resolution,
        "shadows": args.shadows,
        "cpus": os.cpu_count(),
        "load_average_before": load0,
        "load_average_after": load1,
        "cpu_share_other_processes": others,
    }
    print(
        f"{frames} frames in {summary['seconds']:.1f} s: {summary['fps']:.1f} frames/s "
        f"({args.resolution}x{args.resolution}, shadows {'on' if args.shadows else 'off'})"
    )
    for k, v in summary["stages"].items():
        print(f"  {k:13s} {v:7.2f} s  {1000 * v / max(frames, 1):6.2f} ms/frame")
    print(
        f"  load average {load0[0]:.2f} -> {load1[0]:.2f}; "
        f"other processes used {100 * others:.0f} % of the CPU"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("sim_fps", result, command_line(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
