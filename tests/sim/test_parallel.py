"""`sim record --workers`: recordings simulated in worker processes give the same files as in-process."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from dirigent.sim import parallel
from dirigent.sim.parallel import AUTO_MIN_FRAMES, auto_workers
from dirigent.sim.recorder import RecordSettings, record

# 2 people x 2 recordings: with 2 workers each person's recordings go to both processes.
SIZE = dict(participants=2, recordings=2, seconds=2.0, seed=7, resolution=32)


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".writer.lock"
    }


@pytest.mark.slow
def test_workers_write_the_same_files(tmp_path, robot, monkeypatch):
    one = record(tmp_path / "w1", RecordSettings(**SIZE), robot=robot, progress_bar=False, workers=1)
    # This process takes what a starting worker has not begun: with recordings this small, most of them.
    two = record(tmp_path / "w2", RecordSettings(**SIZE), robot=robot, progress_bar=False, workers=2)
    assert one["frames"] == two["frames"] > 0
    assert digest(tmp_path / "w1") == digest(tmp_path / "w2")
    # The worker renders its share (recordings 1 and 3) when nothing is taken from it.
    monkeypatch.setattr(parallel, "STEAL", False)
    three = record(tmp_path / "w3", RecordSettings(**SIZE), robot=robot, progress_bar=False, workers=2)
    assert digest(tmp_path / "w1") == digest(tmp_path / "w3")
    assert "wait" in three["stages"] and "wait" not in one["stages"]
    assert {"ik", "imitation", "render", "encode/write"} <= set(three["stages"])


@pytest.mark.slow
def test_interrupted_parallel_run_resumes_to_the_same_files(tmp_path, robot):
    whole = tmp_path / "whole"
    record(whole, RecordSettings(**SIZE), robot=robot, progress_bar=False, workers=1)
    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        record(out, RecordSettings(**SIZE), robot=robot, progress_bar=False, stop_after_frames=40, workers=2)
    again = record(out, RecordSettings(**SIZE), robot=robot, progress_bar=False, workers=2)
    assert again["recordings_skipped"] >= 1
    assert digest(out) == digest(whole)


def test_auto_workers_stays_in_process_for_small_runs():
    assert auto_workers(jobs=1, frames=10**6) == 1
    assert auto_workers(jobs=8, frames=AUTO_MIN_FRAMES - 1) == 1
    assert 1 <= auto_workers(jobs=8, frames=AUTO_MIN_FRAMES) <= 8  # 1 on a busy machine
