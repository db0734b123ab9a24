"""Writer: resumable/atomic episodes and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from data_helpers import EPISODES, random_actions, smooth_frames, write_dataset

from dirigent.data import DatasetError, DatasetWriter, DiriDataset, load_meta
from dirigent.data.writer import DatasetWriter as _W


def _episode(robot, rng, n=3):
    return smooth_frames(rng, n), random_actions(robot, rng, n), np.arange(n) / 10.0


def test_resume_after_interrupted_commit(tmp_path, robot, monkeypatch):
    """Data file written, the episode row not: the episode does not count and is redone."""
    root = tmp_path / "ds"
    write_dataset(root, robot, episodes=EPISODES[:2], keypoints=False, finalize=False)
    rng = np.random.default_rng(1)
    w = DatasetWriter(root, robot, fps=10)

    def crash(self, episodes):
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(_W, "_commit", crash)
    with pytest.raises(KeyboardInterrupt):
        w.add_episode(*_episode(robot, rng), "p2", "p2_run1", "diri")
    assert (root / "data/chunk-000/file-002.parquet").exists()  # the partial episode's files are there
    w.close()
    monkeypatch.undo()
    # what a hard kill in the middle of the next episode leaves behind
    (root / "data/chunk-000/.file-003.parquet.x1.tmp").write_bytes(b"half")

    w = DatasetWriter(root, robot, fps=10)
    assert w.num_episodes == 2 and w.num_frames == 7 and not w.has_episode("p2_run1")
    assert "data/chunk-000/file-002.parquet" in w.recovered
    assert not (root / "data/chunk-000/file-002.parquet").exists()
    assert not (root / "data/chunk-000/.file-003.parquet.x1.tmp").exists()
    assert w.has_episode("p1_run2")
    assert w.add_episode(*_episode(robot, rng, 4), "p2", "p2_run1", "diri") == 2
    w.finalize()
    meta = load_meta(root)
    assert [e["recording"] for e in meta.episodes] == ["p1_run1", "p1_run2", "p2_run1"]
    assert meta.n_frames == 11 and len(DiriDataset(root, cache=False, image_size=8)) == 11


def test_interrupted_frames_leave_nothing(tmp_path, robot):
    """A frame source that fails half-way: no episode, no file, the next episode gets the index."""
    root = tmp_path / "ds"
    rng = np.random.default_rng(2)
    frames, actions, ts = _episode(robot, rng, 4)

    def broken():
        yield frames[0]
        yield frames[1]
        raise RuntimeError("camera unplugged")

    w = DatasetWriter(root, robot, fps=10)
    with pytest.raises(RuntimeError):
        w.add_episode(broken(), actions, ts, "p1", "r1", "diri")
    assert not (root / "data").exists() or list((root / "data").rglob("*")) == []
    assert not (root / "images").exists()
    assert w.num_episodes == 0
    assert w.add_episode(iter(frames), actions, ts, "p1", "r1", "diri") == 0
    w.finalize()


def test_duplicate_recording_and_lock(tmp_path, robot):
    root = tmp_path / "ds"
    rng = np.random.default_rng(3)
    w = DatasetWriter(root, robot, fps=10)
    w.add_episode(*_episode(robot, rng), "p1", "r1", "diri")
    with pytest.raises(DatasetError, match="already in the dataset"):
        w.add_episode(*_episode(robot, rng), "p1", "r1", "diri")
    with pytest.raises(DatasetError, match="another DatasetWriter"):
        DatasetWriter(root, robot, fps=10)
    w.finalize()
    with pytest.raises(DatasetError, match="fps 10.0, writer was given 30.0"):
        DatasetWriter(root, robot, fps=30)
    with pytest.raises(DatasetError, match="image format 'jpg'"):
        DatasetWriter(root, robot, fps=10, image_format="png")


def test_unknown_robot(tmp_path):
    with pytest.raises(DatasetError, match="unknown robot 'marvin'"):
        DatasetWriter(tmp_path / "ds", "marvin", fps=10)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda f, a, t: (f, a[:, :25], t), r"actions must be \[T, 26\] \(nicol\), got shape \[3, 25\]"),
        (lambda f, a, t: (f, _set(a, (1, 4), np.nan), t), r"action row 1, 'r_joint5' is nan"),
        (lambda f, a, t: (f, _set(a, (2, 0), np.inf), t), r"action row 2, 'r_joint1' is inf"),
        (lambda f, a, t: (f, a, np.array([0.0, 0.2, 0.1])), r"timestamps not increasing at frame 2"),
        (lambda f, a, t: (f, a, np.array([0.0, np.nan, 0.2])), r"timestamp of frame 1 is nan"),
        (lambda f, a, t: (f[:2], a, t), r"2 frames for 3 actions"),
        (lambda f, a, t: ([f[0], f[1], f[2][:16]], a, t), r"frame 2 is \[16, 32, 3\]"),
        (lambda f, a, t: ([f[0], f[1], f[2].astype(np.float32)], a, t), r"frame 2 must be an HxWx3 uint8"),
        (lambda f, a, t: (f[:0], a[:0], t[:0]), r"episode has no frames"),
    ],
)
def test_bad_episode(tmp_path, robot, change, match):
    rng = np.random.default_rng(4)
    w = DatasetWriter(tmp_path / "ds", robot, fps=10)
    frames, actions, ts = change(*_episode(robot, rng))
    with pytest.raises(DatasetError, match=match) as err:
        w.add_episode(frames, actions, ts, "p1", "rec7", "diri")
    assert "episode 0 (recording 'rec7')" in str(err.value)
    assert w.num_episodes == 0
    with pytest.raises(DatasetError, match="no episodes were written"):
        w.finalize()


def _set(a, where, value):
    a = a.copy()
    a[where] = value
    return a


def test_bad_image_files(tmp_path, robot):
    rng = np.random.default_rng(5)
    _, actions, ts = _episode(robot, rng, 2)
    good = tmp_path / "good.png"
    from PIL import Image

    Image.fromarray(smooth_frames(rng, 1)[0]).save(good)
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    w = DatasetWriter(tmp_path / "ds", robot, fps=10)
    with pytest.raises(DatasetError, match=r"frame 1: image file .*missing.jpg not found"):
        w.add_episode([good, tmp_path / "missing.jpg"], actions, ts, "p1", "r", "diri")
    with pytest.raises(DatasetError, match=r"frame 1: cannot read image .*broken.jpg"):
        w.add_episode([good, broken], actions, ts, "p1", "r", "diri")
    # png given to a jpg dataset is re-encoded
    w.add_episode([good, good], actions, ts, "p1", "r", "diri")
    w.finalize()
    stored = load_meta(tmp_path / "ds").episode_images(0)
    assert all(b[:3] == b"\xff\xd8\xff" for b in stored)  # JPEG


def test_extra_features_must_match(tmp_path, robot):
    rng = np.random.default_rng(6)
    w = DatasetWriter(tmp_path / "ds", robot, fps=10)
    w.add_episode(
        *_episode(robot, rng), "p1", "r1", "diri", extra={"observation.human_keypoints": np.zeros((3, 51))}
    )
    with pytest.raises(DatasetError, match="differ from the dataset's"):
        w.add_episode(
            *_episode(robot, rng), "p1", "r2", "diri", extra={"observation.human_keypoints": np.zeros((3, 4))}
        )
    with pytest.raises(DatasetError, match=r"extra 'observation.human_keypoints' row 0, column 3 is nan"):
        bad = np.zeros((3, 51))
        bad[0, 3] = np.nan
        w.add_episode(*_episode(robot, rng), "p1", "r2", "diri", extra={"observation.human_keypoints": bad})
    with pytest.raises(DatasetError, match="reserved"):
        w.add_episode(*_episode(robot, rng), "p1", "r2", "diri", extra={"action": np.zeros((3, 2))})
    w.finalize()


def test_empty_dataset(tmp_path, robot):
    root = tmp_path / "ds"
    DatasetWriter(root, robot, fps=10).close()
    with pytest.raises(DatasetError, match="the dataset is empty"):
        load_meta(root)
    with pytest.raises(DatasetError, match="not a dataset"):
        load_meta(tmp_path / "nothing")
