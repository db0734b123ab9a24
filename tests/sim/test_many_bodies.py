"""benchmarks/research/many_bodies.py's participant folder: the shipped people first, so their recordings
are the
demo's frame for frame, then the added bodies."""

from __future__ import annotations

import runpy
import shutil
from pathlib import Path

import numpy as np
import pytest

from dirigent.data import load_meta
from dirigent.sim.participants import default_participant_paths, load_participants
from dirigent.sim.recorder import RecordSettings, record

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "research" / "many_bodies.py"


def test_shipped_people_come_first_and_record_as_without_the_bodies(tmp_path, tiny, robot):
    link_people = runpy.run_path(str(BENCH))["link_people"]
    bodies = tmp_path / "bodies"
    bodies.mkdir()
    shutil.copy(default_participant_paths()[3], bodies / "body-00.npz")  # any participant file
    folder = tmp_path / "people"
    assert link_people(folder, bodies) == 11
    assert link_people(folder, bodies) == 11  # again: the links are there already
    names = [p.name for p in load_participants(folder)]
    assert names[:10] == [f"participant-{i:02d}" for i in range(10)] and len(names) == 11
    settings = dict(tiny, participants=2)
    plain, mixed = tmp_path / "plain", tmp_path / "mixed"
    record(plain, RecordSettings(**settings), robot=robot, progress_bar=False)
    record(mixed, RecordSettings(**settings, participants_dir=folder), robot=robot, progress_bar=False)
    a, b = load_meta(plain), load_meta(mixed)
    assert list(a.frame_participant) == list(b.frame_participant)
    assert np.array_equal(np.stack(a.read_column("action")), np.stack(b.read_column("action")))
    (folder / "b-body-00.npz").unlink()
    (folder / "b-body-00.npz").write_bytes(b"not a link")
    with pytest.raises(FileExistsError, match="b-body-00.npz"):
        link_people(folder, bodies)
