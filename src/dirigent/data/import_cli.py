"""`dirigent data import`: a real recording (a folder of frames + a joint log CSV) -> one episode."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--frames",
        type=Path,
        required=True,
        help="folder of image files; capture times from frames.csv (file,timestamp) in it, "
        "else from file names <timestamp>.jpg",
    )
    parser.add_argument(
        "--joints",
        type=Path,
        required=True,
        help="CSV with a `timestamp` column (s) and one column per joint name (radians; hand motors in "
        "the robot's motor units); errors name the file's line number",
    )
    parser.add_argument("--out", type=Path, required=True, help="dataset folder (created, or appended to)")
    parser.add_argument("--robot", default="nicol", help="robot name or spec file (default: nicol)")
    parser.add_argument("--participant", required=True, help="participant id, e.g. p01")
    parser.add_argument("--recording", default=None, help="recording id (default: the frames folder's name)")
    parser.add_argument("--task", default="diri", help="task name (default: diri)")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.05,
        help="drop frames farther than this from every joint sample, seconds (default: 0.05)",
    )
    parser.add_argument(
        "--skip-bad", action="store_true", help="skip and count bad rows/frames instead of failing"
    )
    parser.add_argument(
        "--fps",
        type=float,
        default=None,
        help="dataset fps for a new dataset (default: from the median frame interval)",
    )
    parser.add_argument(
        "--image-format",
        choices=fmt.IMAGE_FORMATS,
        default=None,
        help="image storage of a new dataset (default: jpg; an existing dataset keeps its own)",
    )
    parser.add_argument("--camera", default="left_eye", help="camera name (default: left_eye)")


def _float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def read_frames(folder: Path, skip_bad: bool, problems: list[str]) -> tuple[list[Path], np.ndarray]:
    """Frame files and capture times, from frames.csv (file order kept) or from `<timestamp>.<ext>` names."""
    if not folder.is_dir():
        raise DatasetError(f"{folder}: frames folder not found")
    index = folder / "frames.csv"
    files: list[Path] = []
    times: list[float] = []

    def bad(msg: str) -> None:
        if not skip_bad:
            raise DatasetError(msg)
        problems.append(msg)

    if index.exists():
        with open(index, newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames is None or not {"file", "timestamp"} <= set(reader.fieldnames):
                raise DatasetError(f"{index}: needs columns file,timestamp; has {reader.fieldnames}")
            for line, row in enumerate(reader, start=2):
                t = _float(row.get("timestamp"))
                if not row.get("file"):
                    bad(f"{index}: line {line}: empty file name")
                elif not math.isfinite(t):
                    bad(f"{index}: line {line}: timestamp {row.get('timestamp')!r} is not a number")
                else:
                    files.append(folder / row["file"])
                    times.append(t)
    else:
        entries = []
        for f in sorted(folder.iterdir()):
            if f.suffix.lower() not in IMAGE_SUFFIXES:
                continue
            t = _float(f.stem)
            if not math.isfinite(t):
                bad(f"{f}: file name is not a timestamp (and there is no frames.csv)")
                continue
            entries.append((t, f))
        entries.sort()
        times = [t for t, _ in entries]
        files = [f for _, f in entries]
    if not files:
        raise DatasetError(f"{folder}: no frames found")
    return files, np.array(times, dtype=np.float64)


def read_joints(path: Path, skip_bad: bool, problems: list[str]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(times [M], values [M, J], joint names); a malformed row raises or (skip_bad) is skipped."""
    if not path.exists():
        raise DatasetError(f"{path}: joint log not found")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if not header or "timestamp" not in [h.strip() for h in header]:
            raise DatasetError(f"{path}: line 1: needs a `timestamp` column, header is {header}")
        header = [h.strip() for h in header]
        ti = header.index("timestamp")
        names = [h for i, h in enumerate(header) if i != ti]
        times, rows = [], []
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                msg = f"{path}: line {line}: {len(row)} fields, header has {len(header)}"
                if not skip_bad:
                    raise DatasetError(msg)
                problems.append(msg)
                continue
            # Non-numbers become NaN: the importer names the row and joint (or skips it with --skip-bad).
            times.append(_float(row[ti]))
            rows.append([_float(v) for i, v in enumerate(row) if i != ti])
    if not times:
        raise DatasetError(f"{path}: no joint rows")
    return np.array(times), np.array(rows, dtype=np.float64).reshape(len(times), len(names)), names


def run(args: argparse.Namespace) -> int:
    from dirigent.data.importer import import_recording
    from dirigent.data.writer import DatasetWriter, resolve_robot

    problems: list[str] = []
    try:
        robot = resolve_robot(args.robot)
        files, frame_times = read_frames(args.frames, args.skip_bad, problems)
        jt, jv, names = read_joints(args.joints, args.skip_bad, problems)
        recording = args.recording or args.frames.resolve().name
        fps, image_format = args.fps, args.image_format or "jpg"
        if (args.out / fmt.INFO_PATH).exists():
            info = fmt.read_info(args.out)
            fps = fps or float(info["fps"])
            image_format = args.image_format or info["features"][info["image_key"]]["info"]["format"]
        elif fps is None:
            steps = np.diff(np.sort(frame_times))
            steps = steps[steps > 0]
            if not len(steps):
                raise DatasetError(f"{args.frames}: cannot estimate fps from one frame; pass --fps")
            fps = round(1.0 / float(np.median(steps)), 3)
        writer = DatasetWriter(args.out, robot, fps, camera=args.camera, image_format=image_format)
        try:
            report = import_recording(
                writer,
                files,
                frame_times,
                jt,
                jv,
                names,
                participant=args.participant,
                recording=recording,
                task=args.task,
                tolerance=args.tolerance,
                skip_bad=args.skip_bad,
                frames_source=str(args.frames),
                joints_source=str(args.joints),
                joint_row_base=2,
            )
            if report.skipped_existing:
                writer.close()
            else:
                writer.finalize()
        finally:
            writer.close()
    except DatasetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    report.problems = problems + report.problems
    print(report.summary())
    if report.frames_bad == 0 and problems:
        print(f"  {len(problems)} bad input row(s)/file(s) skipped while reading")
    print(f"dataset {args.out}: {writer.num_episodes} episodes, {writer.num_frames} frames")
    return 0
