"""`dirigent data upgrade`: a dataset written before frames were embedded (tests/fixtures/legacy_dataset,
written by the previous writer) is refused with a hint, then upgraded in place, byte for byte, resumably."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from dirigent.cli import main
from dirigent.data import DatasetError, DatasetWriter, DiriDataset, check_dataset, load_meta
from dirigent.data.upgrade import _embed_episode, upgrade_dataset

FIXTURE = Path(__file__).parents[1] / "fixtures" / "legacy_dataset"
KEY = "observation.images.left_eye"


@pytest.fixture
def legacy(tmp_path):
    root = tmp_path / "legacy"
    shutil.copytree(FIXTURE, root)
    return root


def _frame_files(root: Path) -> dict[int, list[bytes]]:
    out = {}
    for e in (0, 1):
        files = sorted((root / "images" / KEY / f"episode-{e:06d}").glob("frame-*.jpg"))
        out[e] = [f.read_bytes() for f in files]
    return out


def test_legacy_refused_with_hint(legacy, robot):
    with pytest.raises(DatasetError, match=r"run `dirigent data upgrade .*legacy`"):
        load_meta(legacy)
    with pytest.raises(DatasetError, match="dirigent data upgrade"):
        DatasetWriter(legacy, robot, fps=10)
    report = check_dataset(legacy)
    assert not report.ok and "dirigent data upgrade" in report.problems[0]


def test_upgrade_keeps_every_frame_and_label(legacy, capsys):
    before = _frame_files(legacy)
    old_info = json.loads((legacy / "meta/info.json").read_text())
    assert main(["data", "upgrade", str(legacy)]) == 0
    out = capsys.readouterr().out
    assert "embedded 5 frames" in out and "removed images/" in out
    assert not (legacy / "images").exists()
    meta = load_meta(legacy)
    assert meta.n_frames == 5 and meta.tasks == ["imitate the robot", "wave"]
    assert [meta.episode_images(e) for e in (0, 1)] == [before[0], before[1]]  # byte for byte
    assert (
        meta.info["features"]["observation.human_keypoints"]
        == old_info["features"]["observation.human_keypoints"]
    )
    stats = json.loads((legacy / "meta/stats.json").read_text())
    assert KEY in stats and stats["action"]["count"] == [5]
    assert check_dataset(legacy).ok, check_dataset(legacy).summary()
    ds = DiriDataset(legacy, image_size=8, cache=True, extra_keys=["observation.human_keypoints"])
    assert ds[4]["image"].shape == (3, 8, 8) and ds[4]["observation.human_keypoints"].shape == (51,)
    # idempotent
    assert main(["data", "upgrade", str(legacy)]) == 0
    assert "already in the current layout" in capsys.readouterr().out


def test_interrupted_upgrade_finishes(legacy):
    before = _frame_files(legacy)
    info = json.loads((legacy / "meta/info.json").read_text())
    eps = [{"episode_index": 0}]
    # a run killed after the first data file was rewritten
    assert _embed_episode(legacy, eps[0], KEY, "jpg", {"observation.human_keypoints": 51}) == (
        3,
        sum(map(len, before[0])),
    )
    report = upgrade_dataset(legacy)
    assert report.episodes_embedded == 1 and report.frames_embedded == 2
    meta = load_meta(legacy)
    assert meta.episode_images(0) == before[0] and meta.episode_images(1) == before[1]
    assert info["total_frames"] == meta.n_frames
    np.testing.assert_array_equal(meta.read_column("frame_index"), [0, 1, 2, 0, 1])


def test_missing_frame_file_is_named(legacy):
    victim = legacy / "images" / KEY / "episode-000001/frame-000001.jpg"
    victim.unlink()
    with pytest.raises(DatasetError, match=f"row 1: image file {victim} not found"):
        upgrade_dataset(legacy)
    assert (legacy / "images").exists()  # nothing lost
