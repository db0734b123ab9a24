"""Imitation from a video end to end: a dataset episode written to MP4, then `dirigent imitate` on it.

    .venv/bin/python benchmarks/imitate_speed.py --run outputs/demo/run --data outputs/demo/data --episode 4
    .venv/bin/python benchmarks/imitate_speed.py --data outputs/demo/data --episode 18 -- --method retarget

Writes the episode's stored frames (in order, at the dataset's fps) to OUT/episode.mp4 with OpenCV, runs
`dirigent imitate --video OUT/episode.mp4 --out OUT/imitation [EXTRA...]` (decoding, resizing, one denoising
step, the hold monitor, SafeCommand with the self-collision check, JSONL, side_by_side.mp4 rendering and
encoding, all included) and prints its summary: frames/s over the whole loop and the model latency per frame
(median, p95), with the CPU model and ISA (`--json` writes it). It also scores the stream against the
episode's recorded robot joints: the mean absolute end-effector error per axis (m) of the raw predictions and
of the safe commands, over the frames after the first `--skip-s` seconds (the retargeting calibration; the
commands' rate limit from the rest posture).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from dirigent.cli import main as dirigent_main
from dirigent.data import load_meta


def write_episode_video(data: Path, episode: int, path: Path, max_frames: int | None = None) -> int:
    meta = load_meta(data)
    rows = np.flatnonzero(meta.frame_episode == episode)
    if not len(rows):
        raise SystemExit(f"{data}: no frames of episode {episode}")
    rows = rows[np.argsort(meta.frame_index[rows], kind="stable")][:max_frames]
    writer = None
    for i in rows:
        bgr = np.ascontiguousarray(meta.image(int(i))[:, :, ::-1])
        if writer is None:
            h, w = bgr.shape[:2]
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(meta.fps), (w, h))
        writer.write(bgr)
    assert writer is not None
    writer.release()
    return len(rows)


def accuracy(data: Path, episode: int, jsonl: Path, skip_s: float) -> dict:
    """Mean absolute end-effector error per axis (m) of the stream's raw predictions and safe commands
    against the episode's recorded joints, frames after `skip_s` seconds."""
    import torch

    from dirigent.data.meta import dataset_robot

    meta = load_meta(data)
    robot = dataset_robot(meta)
    rows = np.flatnonzero(meta.frame_episode == episode)
    rows = rows[np.argsort(meta.frame_index[rows], kind="stable")]
    records = [json.loads(line) for line in jsonl.read_text().splitlines() if line.strip()]
    names = list(robot.action_names)
    keep = [r for r in records if r["time_s"] >= skip_s and r["command"] is not None]
    truth = meta.read_column("action").astype(np.float32)[rows[[r["frame"] for r in keep]]]
    out = {"frames": len(keep), "skip_s": skip_s}
    if not keep:
        return out  # nothing after skip_s
    with torch.no_grad():
        true_ee = robot.forward_kinematics(torch.from_numpy(truth)).position.numpy()
        for kind in ("raw", "command"):
            q = np.array([[r[kind][n] for n in names] for r in keep], np.float32)
            ee = robot.forward_kinematics(torch.from_numpy(q)).position.numpy()
            err = np.abs(ee - true_ee).reshape(-1, 3).mean(axis=0)
            out[f"{kind}_axis_error_m"] = {a: round(float(e), 4) for a, e in zip("xyz", err, strict=True)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=None, help="a trained run (none with --method retarget)")
    parser.add_argument("--skip-s", type=float, default=3.0, help="seconds left out of the accuracy")
    parser.add_argument("--data", required=True, type=Path, help="the dataset holding the episode")
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--max-frames", type=int, default=450, help="frames of the episode to use")
    parser.add_argument("--out", type=Path, default=Path("outputs/imitate_speed"))
    parser.add_argument("--json", type=Path, default=None, help="also write the summary + CPU here")
    parser.add_argument("extra", nargs="*", help="more `dirigent imitate` flags, after --")
    parser.add_argument("--record", action="store_true", help="write a record: docs/results/imitate_speed/")
    parser.add_argument("--record-name", default=None, help="tells apart records of one day and CPU")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    video = args.out / "episode.mp4"
    n = write_episode_video(args.data, args.episode, video, args.max_frames)
    print(f"wrote {n} frames to {video}", file=sys.stderr)
    out = args.out / "imitation"
    run = [] if args.run is None else ["--run", str(args.run)]
    code = dirigent_main(["imitate", *run, "--video", str(video), "--out", str(out), *args.extra])
    if code == 0:
        import time

        from dirigent.utils.device import cpu_info

        summary = json.loads((out / "summary.json").read_text())
        summary.update(
            cpu=cpu_info(),
            date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            episode=args.episode,
            extra=args.extra,
            accuracy=accuracy(args.data, args.episode, out / "commands.jsonl", args.skip_s),
        )
        print(json.dumps(summary, indent=2))
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(summary, indent=2))
        if args.record:  # the docs' results tables are generated from these records
            from dirigent.utils.records import command_line, write_record

            print(write_record("imitate_speed", summary, command_line(argv), name=args.record_name))
    return code


if __name__ == "__main__":
    sys.exit(main())
