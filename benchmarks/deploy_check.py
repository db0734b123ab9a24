"""A trained run, taken to deployment as a user would: a video of one person of a dataset imitated with
`dirigent imitate --video` (side-by-side video, self-collision check, hold), then `dirigent export --format
onnx` with its ONNX Runtime vs PyTorch check. Records what each wrote; a frame of the side-by-side video is
saved as OUT/side_by_side.png.

    python benchmarks/deploy_check.py --run outputs/demo-g1-pre/run --data outputs/demo-g1-pre/data \
        --person participant-09 --out outputs/deploy-g1 --record --record-name robot-g1

docs/robot.md shows the records (table `deploy-check`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ONNX_BAR = 1e-4
"""ONNX Runtime must answer like PyTorch to this many radians (issue 30's bar)."""


def person_video(data: Path, person: str, frames: int, out: Path) -> tuple[int, float]:
    """The first `frames` frames of `person` in `data` as an mp4 at the dataset's rate: (frames, fps)."""
    import cv2

    from dirigent.data import load_meta

    meta = load_meta(data)
    idx = np.flatnonzero(np.asarray(meta.frame_participant) == person)[:frames]
    if not len(idx):
        raise ValueError(f"{data}: no frames of {person!r} (people: {', '.join(meta.participants)})")
    h, w = meta.image(int(idx[0])).shape[:2]
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), float(meta.fps), (w, h))
    for i in idx:
        writer.write(np.ascontiguousarray(meta.image(int(i))[:, :, ::-1]))
    writer.release()
    return len(idx), float(meta.fps)


def side_by_side(video: Path, png: Path) -> dict[str, Any]:
    """Frames and size of the side-by-side video; its middle frame written to `png`."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.set(cv2.CAP_PROP_POS_FRAMES, n // 2)
    ok, frame = cap.read()
    cap.release()
    if not ok:
        raise RuntimeError(f"{video}: no frame {n // 2} to read")
    cv2.imwrite(str(png), frame)
    return {"frames": n, "width": int(frame.shape[1]), "height": int(frame.shape[0]), "png": str(png)}


def check(run: Path, data: Path, person: str, frames: int, out: Path, hold: bool = True) -> dict[str, Any]:
    from dirigent.cli import main as cli
    from dirigent.data import load_meta

    out.mkdir(parents=True, exist_ok=True)
    n, fps = person_video(data, person, frames, out / "person.mp4")
    video = out / "person.mp4"
    imitate = ["imitate", "--run", str(run), "--video", str(video), "--out", str(out / "imitate")]
    if cli(imitate + ([] if hold else ["--no-hold"])):
        raise RuntimeError("dirigent imitate failed")
    summary = json.loads((out / "imitate" / "summary.json").read_text())
    if cli(["export", "--run", str(run), "--format", "onnx", "--out", str(out / "onnx")]):
        raise RuntimeError("dirigent export failed")
    deploy = json.loads((out / "onnx" / "deploy.json").read_text())
    keep = ("frames", "frames_per_s", "latency_ms_median", "latency_ms_p95", "held", "collision_check",
            "self_collisions_stopped", "rejected_commands", "video_frames_dropped", "exit")  # fmt: skip
    diff = float(deploy["max_abs_diff_vs_torch"])
    return {
        "robot": load_meta(data).robot,
        "run": str(run),
        "person": person,
        "video": {"frames": n, "fps": fps},
        "imitate": {k: summary[k] for k in keep},
        "side_by_side": side_by_side(out / "imitate" / "side_by_side.mp4", out / "side_by_side.png"),
        "onnx": {"max_abs_diff_vs_torch": diff, "bar": ONNX_BAR, "within_bar": diff <= ONNX_BAR},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--run", type=Path, required=True, help="a `dirigent train` run (or demo's OUT/run)")
    p.add_argument("--data", type=Path, required=True, help="a dataset whose person's frames make the video")
    p.add_argument("--person", default="participant-09", help="whose frames (default: the demo's unseen)")
    p.add_argument("--frames", type=int, default=150, help="frames of the video (default 150: 10 s at 15 Hz)")
    p.add_argument("--out", type=Path, default=Path("outputs/deploy-check"), help="folder for what it writes")
    p.add_argument("--no-hold", action="store_true", help="imitate without the hold (a run not calibrated)")
    p.add_argument("--record", action="store_true", help="store the figures in docs/results/deploy_check/")
    p.add_argument("--record-name", default=None, help="suffix of the record's file name (e.g. robot-g1)")
    args = p.parse_args(argv)
    from dirigent.utils.device import cpu_info
    from dirigent.utils.records import command_line, write_record

    figures = check(args.run, args.data, args.person, args.frames, args.out, hold=not args.no_hold)
    figures["cpu"] = cpu_info()
    (args.out / "deploy_check.json").write_text(json.dumps(figures, indent=2) + "\n")
    im, onnx = figures["imitate"], figures["onnx"]
    check_on = "on" if im["collision_check"] else "OFF"
    print(f"deploy check: {im['frames']} frames imitated at {im['frames_per_s']:.1f} frames/s (collision "
          f"check {check_on}); ONNX vs PyTorch {onnx['max_abs_diff_vs_torch']:.2e} rad (bar {ONNX_BAR:g}); "
          f"{figures['side_by_side']['png']}")  # fmt: skip
    if args.record:
        cmd = command_line(argv)
        print(write_record("deploy_check", figures, cmd, cpu=figures["cpu"], name=args.record_name))
    return 0 if onnx["within_bar"] and im["collision_check"] else 1


if __name__ == "__main__":
    sys.exit(main())
