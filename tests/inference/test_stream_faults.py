"""Streams survive faults: unreadable frames are skipped and counted, the outputs are written on SIGTERM, a
camera that stops delivering holds the last command and ends, and the soak benchmark runs at a tiny size."""

from __future__ import annotations

import json
import os
import runpy
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from dirigent.cli import main

REPO = Path(__file__).resolve().parents[2]


def _folder_with_a_bad_frame(tmp_path: Path) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(4):
        Image.fromarray(rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)).save(folder / f"f{i:03d}.png")
    good = (folder / "f001.png").read_bytes()
    (folder / "f002.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")  # corrupt: a JPEG header only
    (folder / "f002.png").write_bytes(good[: len(good) // 3])  # cut short
    return folder


def test_a_bad_frame_is_skipped_counted_and_named(run_dir, tmp_path, capsys):
    folder = _folder_with_a_bad_frame(tmp_path)
    out = tmp_path / "o"
    args = ["imitate", "--run", str(run_dir), "--frames", str(folder), "--out", str(out), "--no-video"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 3 and summary["bad_frames"] == 2 and summary["exit"] == "end"
    names = sorted(Path(b["name"]).name for b in summary["bad_frame_list"])
    assert names == ["f002.jpg", "f002.png"] and all(b["error"] for b in summary["bad_frame_list"])
    assert "2 unreadable" in capsys.readouterr().err
    rows = [json.loads(x) for x in (out / "commands.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in rows] == [0, 1, 4]  # the bad ones leave gaps in the frame numbers
    # offline, the flag makes it fatal; the summary is still written
    out2 = tmp_path / "o2"
    strict = ["imitate", "--run", str(run_dir), "--frames", str(folder), "--out", str(out2), "--no-video"]
    assert main([*strict, "--fail-on-bad-frame"]) == 2
    assert "f002.jpg: not a readable image" in capsys.readouterr().err
    summary = json.loads((out2 / "summary.json").read_text())
    assert summary["exit"] == "error" and "f002.jpg" in summary["error"] and summary["frames"] == 2


def test_a_folder_of_only_bad_frames_is_an_error(run_dir, tmp_path, capsys):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "a.jpg").write_bytes(b"nothing")
    assert main(["imitate", "--run", str(run_dir), "--frames", str(folder), "--no-video"]) == 2
    assert "none of its 1 images could be read" in capsys.readouterr().err


def test_sigterm_during_imitate_still_writes_the_summary(run_dir, tmp_path):
    video = tmp_path / "long.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (16, 16))
    for k in range(3000):
        writer.write(np.full((16, 16, 3), k % 256, np.uint8))
    writer.release()
    out = tmp_path / "o"
    env = {**os.environ, "DIRIGENT_PROGRESS": "0", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "dirigent.cli", "imitate", "--run", str(run_dir), "--video", str(video)]
    cmd += ["--out", str(out), "--stdout", "--no-hold"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    try:
        first = proc.stdout.readline()  # the first command: it is streaming
        assert json.loads(first)["type"] == "command", proc.stderr.read()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit"] == "terminated" and summary["interrupted"] is True
    assert 1 <= summary["frames"] < 3000 and summary["hold"] == {"on": False, "reason": "--no-hold"}
    assert (out / "trajectory.png").is_file() and (out / "side_by_side.mp4").is_file()
    cap = cv2.VideoCapture(str(out / "side_by_side.mp4"))  # a playable video of every frame processed
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == summary["frames"]
    assert len((out / "commands.jsonl").read_text().splitlines()) == summary["frames"]


class _DyingCamera:
    """A cv2.VideoCapture stand-in: five frames, then nothing (also after reopening)."""

    reads = 0

    def __init__(self, target) -> None:
        self.target = target

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def get(self, prop) -> float:
        return 20.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def read(self):
        _DyingCamera.reads += 1
        if _DyingCamera.reads <= 5:
            return True, np.full((16, 16, 3), 10 * _DyingCamera.reads, np.uint8)
        return False, None

    def release(self) -> None:
        return None


def test_a_camera_that_stops_holds_the_last_command_then_ends(run_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(cv2, "VideoCapture", _DyingCamera)
    out = tmp_path / "o"
    args = ["imitate", "--run", str(run_dir), "--camera", "0", "--out", str(out), "--no-video", "--no-hold"]
    assert main([*args, "--camera-retry-s", "0.3"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit"] == "source_lost" and summary["source_lost"] is True
    rows = [json.loads(x) for x in (out / "commands.jsonl").read_text().splitlines()]
    gaps = [r for r in rows if r.get("gap")]
    assert summary["source_gaps"] >= len(gaps) >= 2 and summary["frames"] == len(rows) - len(gaps)
    assert all(r["state"] == "holding" and "delivered no frame" in r["event"] for r in gaps)
    last = rows[len(rows) - len(gaps) - 1]["command"]
    assert all(r["command"] == last for r in gaps)  # the robot stays where it was


def test_imitate_soak_benchmark_smoke(run_dir, tmp_path, monkeypatch, capsys):
    bench = runpy.run_path(str(REPO / "benchmarks" / "imitate_soak.py"))["main"]
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    argv = ["--run", str(run_dir), "--frames", "50", "--resolution", "32", "--out", str(tmp_path / "soak")]
    argv += ["--no-check", "--json", str(tmp_path / "soak.json"), "--record", "--", "--no-hold"]
    assert bench(argv) == 0
    figures = json.loads((tmp_path / "soak.json").read_text())
    assert figures["frames"] == 50 and figures["window_frames"] == 5 and figures["exit"] == "end"
    for key in ("rss_growth_mb", "latency_drift", "latency_ms_median_first", "loop_fps_last", "rss_mb_peak"):
        assert np.isfinite(figures[key]), key
    records = list((tmp_path / "results" / "imitate_soak").glob("*.json"))
    assert len(records) == 1
    rec = json.loads(records[0].read_text())
    assert rec["figures"]["frames"] == 50 and rec["cpu"]["model"] and "imitate_soak.py" in rec["command"]


@pytest.mark.parametrize("bad", [["--camera-retry-s", "-1"], ["--no-hold", "--hold", "on"]])
def test_bad_fault_flags_are_named(run_dir, tmp_path, bad, capsys):
    folder = tmp_path / "f"
    folder.mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(folder / "a.png")
    assert main(["imitate", "--run", str(run_dir), "--frames", str(folder), *bad]) == 2
    assert bad[0] in capsys.readouterr().err
