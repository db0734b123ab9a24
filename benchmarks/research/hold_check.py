# Research diagnostic: docs/imitation.md (Know when not to move: the hold measurement).
"""Does a calibrated run follow people and hold still when nobody (or no arm) is in view? `dirigent imitate`
on a frame sequence: frames of the run's unseen person, empty simulated rooms, a real photo without arms,
then the person again.

    .venv/bin/dirigent calibrate --run outputs/demo/run
    .venv/bin/python benchmarks/research/hold_check.py --run outputs/demo/run

Writes OUT/frames/ (the sequence), OUT/imitation/ (commands.jsonl, summary.json, side_by_side.mp4), OUT/
hold_check.json (per segment: frames, fraction followed / held) and OUT/hold_check.png (one side-by-side
picture per segment).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, default=Path("outputs/demo/run"))
    ap.add_argument("--out", type=Path, default=Path("outputs/hold_check"))
    ap.add_argument("--person-frames", type=int, default=60)
    ap.add_argument("--empty", type=int, default=30)
    ap.add_argument("--photo-frames", type=int, default=15)
    args = ap.parse_args(argv)

    import cv2
    from PIL import Image

    from dirigent.cli import main as cli
    from dirigent.data import load_meta
    from dirigent.inference.calibrate import empty_rooms, sample_photo
    from dirigent.utils.device import cpu_info

    split = json.loads((args.run / "split.json").read_text())
    meta = load_meta(split["dataset"]["root"])
    test = np.asarray(split["test_indices"])
    train_people = set(meta.frame_participant[np.setdiff1d(np.arange(meta.n_frames), test)])
    unseen = [i for i in test if meta.frame_participant[i] not in train_people]
    if len(unseen) < 2 * args.person_frames:
        raise SystemExit(
            f"{args.run}: {len(unseen)} frames of an unseen person, need {2 * args.person_frames}"
        )
    size = meta.image(0).shape[0]
    photo = np.asarray(Image.fromarray(sample_photo()).resize((size, size)))
    segments = [
        ("unseen person", [meta.image(int(i)) for i in unseen[: args.person_frames]], "follow"),
        ("empty rooms", empty_rooms(args.empty, size, seed=500), "hold"),
        ("unseen person, again", [meta.image(int(i)) for i in unseen[-args.person_frames :]], "follow"),
        ("real photo, no arms", [photo] * args.photo_frames, "hold"),
    ]
    frames_dir = args.out / "frames"
    shutil.rmtree(frames_dir, ignore_errors=True)
    frames_dir.mkdir(parents=True)
    bounds, k = [], 0
    for _, images, _ in segments:
        for img in images:
            Image.fromarray(img).save(frames_dir / f"{k:05d}.png")
            k += 1
        bounds.append(k)
    out = args.out / "imitation"
    rc = cli(
        ["imitate", "--run", str(args.run), "--frames", str(frames_dir), "--out", str(out), "--fps", "15"]
    )
    if rc:
        return rc
    rows = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    report: dict = {
        "run": str(args.run),
        "cpu": cpu_info(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "resume_frames": 3,
        "segments": [],
    }
    cap = cv2.VideoCapture(str(out / "side_by_side.mp4"))
    pictures = []
    start = 0
    for (name, _images, want), end in zip(segments, bounds, strict=True):
        states = [r["state"] for r in rows[start:end]]
        report["segments"].append(
            {
                "segment": name,
                "frames": end - start,
                "want": want,
                "followed": states.count("following") / len(states),
                "held": 1 - states.count("following") / len(states),
            }
        )
        cap.set(cv2.CAP_PROP_POS_FRAMES, start + (end - start) // 2)
        ok, bgr = cap.read()
        if ok:
            pictures.append(bgr)
        start = end
    (args.out / "hold_check.json").write_text(json.dumps(report, indent=2))
    if pictures:
        grid = np.concatenate(
            [np.concatenate(pictures[:2], axis=1), np.concatenate(pictures[2:4], axis=1)], axis=0
        )
        cv2.imwrite(str(args.out / "hold_check.png"), grid)
    for s in report["segments"]:
        print(
            f"{s['segment']:<24} {s['frames']:>4} frames  followed {100 * s['followed']:5.1f}%  "
            f"held {100 * s['held']:5.1f}%  (want: {s['want']})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
