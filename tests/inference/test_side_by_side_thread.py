"""The side-by-side video rendered in its own thread: the same pictures as inline offline; live, a writer
that falls behind drops pictures from the video, never blocks the caller; errors reach the caller."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from dirigent.inference import side_by_side as sbs
from dirigent.inference.stream import Record
from dirigent.robots import load_robot


def _records(robot, n):
    rng = np.random.default_rng(0)
    low, high = (t.numpy() for t in robot.limits)
    out = []
    for k in range(n):
        q = (low + (high - low) * rng.uniform(0.3, 0.7, len(low))).astype(np.float32)
        rgb = np.full((64, 64, 3), 20 * k, np.uint8)
        out.append(Record(k, k / 10, 5.0, q, q, rgb=rgb))
    return out


def _frames(path):
    cap = cv2.VideoCapture(str(path))
    frames = []
    while (ok_frame := cap.read())[0]:
        frames.append(ok_frame[1])
    cap.release()
    return frames


def test_background_writer_matches_the_inline_one(tmp_path):
    robot = load_robot("nicol")
    recs = _records(robot, 6)
    inline = sbs.SideBySideWriter(tmp_path / "a.mp4", robot, fps=10, size=96)
    for r in recs:
        inline.add(r)
    inline.close()
    main_thread = threading.get_ident()
    background = sbs.BackgroundSideBySideWriter(tmp_path / "b.mp4", robot, fps=10, size=96)
    for r in recs:
        background.add(r)
    background.close()
    assert background.frames == 6 and background.dropped == 0 and background._thread.ident != main_thread
    a, b = _frames(tmp_path / "a.mp4"), _frames(tmp_path / "b.mp4")
    assert len(a) == len(b) == 6
    for x, y in zip(a, b, strict=True):
        assert np.abs(x.astype(int) - y.astype(int)).max() <= 2  # same pictures (codec rounding aside)


def test_live_never_waits_for_a_slow_writer(tmp_path, monkeypatch):
    robot = load_robot("nicol")
    real_add = sbs.SideBySideWriter.add
    release = threading.Event()

    def slow_add(self, rec):
        release.wait(10)  # the writer is stuck until the caller has sent everything
        real_add(self, rec)

    monkeypatch.setattr(sbs.SideBySideWriter, "add", slow_add)
    video = sbs.BackgroundSideBySideWriter(
        tmp_path / "v.mp4", robot, fps=10, size=64, live=True, queue_size=2
    )
    for r in _records(robot, 12):
        video.add(r)  # would block forever if add() waited for the stuck writer
    release.set()
    video.close()
    # the writer holds at most one picture and the queue two more: the rest are left out of the video
    assert video.frames + video.dropped == 12 and 2 <= video.frames <= 3
    assert (tmp_path / "v.mp4").stat().st_size > 0


def test_an_error_in_the_writer_reaches_the_caller(tmp_path, monkeypatch):
    robot = load_robot("nicol")

    def broken(self, rec):
        raise RuntimeError("disk full")

    monkeypatch.setattr(sbs.SideBySideWriter, "add", broken)
    video = sbs.BackgroundSideBySideWriter(tmp_path / "v.mp4", robot, fps=10, size=64)
    recs = _records(robot, 3)
    video.add(recs[0])
    with pytest.raises(RuntimeError, match="disk full"):
        try:
            for r in recs[1:]:
                video.add(r)
                time.sleep(0.05)
        finally:
            video.close()  # ends the worker thread whatever happened
    assert not video._thread.is_alive()
