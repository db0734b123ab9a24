"""Writer -> disk layout -> reader."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from data_helpers import EPISODES, KEYPOINTS, write_dataset

from dirigent.data import DiriDataset, load_meta


def test_layout_and_info(dataset, robot):
    root, _ = dataset
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["robot_type"] == "nicol" and info["fps"] == 10
    assert info["total_episodes"] == 5 and info["total_frames"] == 19 and info["total_tasks"] == 2
    assert info["chunks_size"] == 1000
    own = json.loads((root / "meta/dirigent.json").read_text())  # the dataset's own fields
    assert own["camera"] == "left_eye" and own["image_key"] == "observation.images.left_eye"
    assert own["total_participants"] == 3 and own["robot"]["bundle"] == "meta/robot"
    feats = info["features"]
    assert feats["action"] == {"dtype": "float32", "shape": [26], "names": list(robot.action_names)}
    img = feats["observation.images.left_eye"]
    assert img["dtype"] == "image" and img["shape"] == [32, 32, 3]
    assert img["info"]["format"] == "jpg" and img["info"]["quality"] == 95
    assert feats[KEYPOINTS] == {"dtype": "float32", "shape": [51], "names": None}
    for name in ("frame_index", "episode_index", "index", "task_index"):
        assert feats[name]["dtype"] == "int64"
    assert info["data_path"].format(chunk_index=0, file_index=3) == "data/chunk-000/file-003.parquet"

    table = pq.read_table(root / "data/chunk-000/file-002.parquet")
    assert table.schema.field("timestamp").type == "float"
    assert table.schema.field("action").type == pa.list_(pa.float32(), 26)
    assert table.column("index").to_pylist() == [7, 8, 9, 10, 11]
    frame = table.column("observation.images.left_eye").to_pylist()[1]
    assert frame["path"] == "frame-000001.jpg" and frame["bytes"][:3] == b"\xff\xd8\xff"
    assert table.num_rows == 5 and not (root / "images").exists()  # frames live only in the data file
    assert pq.read_table(root / "meta/tasks.parquet").to_pylist() == [
        {"task_index": 0, "task": "diri"},
        {"task_index": 1, "task": "wave"},
    ]
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["length"] for e in eps] == [4, 3, 5, 4, 3]
    assert eps[3]["dataset_from_index"] == 12 and eps[3]["dataset_to_index"] == 16
    assert eps[3]["tasks"] == ["wave"] and eps[3]["participant"] == "p2" and eps[3]["recording"] == "p2_run2"
    assert eps[3]["data/chunk_index"] == 0 and eps[3]["data/file_index"] == 3
    assert eps[0]["start_time"] == 100.0
    # timestamps are stored relative to the episode's first frame
    np.testing.assert_allclose(table.column("timestamp").to_numpy(), np.arange(5) / 10, atol=1e-6)


def test_stats(dataset):
    root, written = dataset
    stats = json.loads((root / "meta/stats.json").read_text())
    actions = np.concatenate(written["actions"]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0))
    np.testing.assert_allclose(stats["action"]["max"], actions.max(0))
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), rtol=1e-9, atol=1e-9)
    assert stats["action"]["count"] == [19]
    kp = np.concatenate(written["keypoints"]).astype(np.float64)
    np.testing.assert_allclose(stats[KEYPOINTS]["mean"], kp.mean(0), rtol=1e-9)
    assert stats["index"]["max"] == [18] and stats["frame_index"]["max"] == [4]


def test_read_back_jpg(dataset):
    root, written = dataset
    ds = DiriDataset(root, image_size=32, cache=False, extra_keys=[KEYPOINTS])
    assert len(ds) == 19
    frames = [f for ep in written["frames"] for f in ep]
    actions = np.concatenate(written["actions"])
    errs = []
    for i in range(len(ds)):
        item = ds[i]
        assert item["image"].dtype == torch.float32 and item["image"].shape == (3, 32, 32)
        assert item["image"].min() >= 0.0 and item["image"].max() <= 1.0
        assert torch.equal(item["action"], torch.from_numpy(actions[i]))  # bit-exact
        got = (item["image"].permute(1, 2, 0).numpy() * 255).round()
        errs.append(np.abs(got - frames[i]).mean())
        assert item["index"] == i
    assert max(errs) < 1.5, max(errs)  # JPEG q95 4:4:4 on smooth images: about one grey level
    item = ds[13]
    assert (item["episode_index"], item["frame_index"], item["participant"], item["task"]) == (
        3,
        1,
        "p2",
        "wave",
    )
    np.testing.assert_array_equal(item[KEYPOINTS].numpy(), written["keypoints"][3][1])


def test_read_back_png_exact(tmp_path, robot):
    root = tmp_path / "png"
    written = write_dataset(root, robot, image_format="png", episodes=EPISODES[:2], keypoints=False)
    ds = DiriDataset(root, image_size=32, cache=False)
    frames = [f for ep in written["frames"] for f in ep]
    for i in range(len(ds)):
        got = (ds[i]["image"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        np.testing.assert_array_equal(got, frames[i])
    assert load_meta(root).episode_images(1)[2][:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(load_meta(root).image(6), frames[6])


def test_copy_image_files(tmp_path, robot):
    """Frames given as files are copied byte for byte when already in the dataset's format."""
    from PIL import Image

    from dirigent.data import DatasetWriter

    src = tmp_path / "src"
    src.mkdir()
    paths = []
    for i in range(3):
        arr = np.full((24, 20, 3), 40 * i, dtype=np.uint8)
        Image.fromarray(arr).save(src / f"{i}.jpg", quality=80)
        paths.append(src / f"{i}.jpg")
    with DatasetWriter(tmp_path / "ds", robot, fps=5) as w:
        w.add_episode(paths, np.zeros((3, 26), np.float32), [0.0, 0.2, 0.4], "p1", "r", "t")
    assert load_meta(tmp_path / "ds").episode_images(0)[2] == paths[2].read_bytes()
    assert load_meta(tmp_path / "ds").info["features"]["observation.images.left_eye"]["shape"] == [24, 20, 3]


def test_meta_and_resize(dataset):
    root, _ = dataset
    meta = load_meta(root)
    assert meta.robot == "nicol" and meta.n_actions == 26 and meta.n_frames == 19
    assert meta.participants == ["p1", "p2", "p10"]  # natural order
    assert meta.tasks == ["diri", "wave"]
    assert meta.frame_participant.tolist() == ["p1"] * 7 + ["p2"] * 9 + ["p10"] * 3
    assert meta.frame_task.tolist()[11:13] == ["diri", "wave"]
    assert meta.read_column("action").shape == (19, 26)
    ds = DiriDataset(root, indices=[3, 17], image_size=8, cache=False, meta=meta)
    assert len(ds) == 2 and ds[1]["index"] == 17 and ds[0]["image"].shape == (3, 8, 8)


def test_past_frames(dataset):
    root, _ = dataset
    ds = DiriDataset(root, image_size=16, cache=False, past_frames=3)
    # episode 1 covers indices 4..6
    np.testing.assert_array_equal(ds.past_indices(4), [4, 4, 4])
    np.testing.assert_array_equal(ds.past_indices(5), [4, 4, 4])
    np.testing.assert_array_equal(ds.past_indices(6), [4, 4, 5])
    np.testing.assert_array_equal(ds.past_indices(11), [8, 9, 10])
    item = ds[6]
    assert item["past_images"].shape == (3, 3, 16, 16)
    assert torch.equal(item["past_images"][0], ds[4]["image"])
    assert torch.equal(item["past_images"][2], ds[5]["image"])


def test_cache_built_once_reused_and_rebuilt(dataset, robot):
    root, _ = dataset
    a = DiriDataset(root, image_size=16, cache=True)
    path = a.cache_path
    assert path is not None and path.parent == root / "cache" and path.name.startswith("images_16px_")
    cached = np.load(path, mmap_mode="r")
    assert cached.shape == (19, 16, 16, 3) and cached.dtype == np.uint8
    mtime = path.stat().st_mtime_ns
    b = DiriDataset(root, image_size=16, cache=True)
    assert b.cache_path == path and path.stat().st_mtime_ns == mtime
    nocache = DiriDataset(root, image_size=16, cache=False)
    for i in (0, 7, 18):
        assert torch.equal(a[i]["image"], nocache[i]["image"])

    # pickling (DataLoader workers) does not carry the memory map
    import pickle

    clone = pickle.loads(pickle.dumps(a))
    assert clone._images is None and torch.equal(clone[3]["image"], a[3]["image"])

    # appending an episode changes the data -> a new cache, the stale one is removed
    from data_helpers import random_actions, smooth_frames

    from dirigent.data import DatasetWriter

    rng = np.random.default_rng(5)
    with DatasetWriter(root, robot, fps=10) as w:
        w.add_episode(
            smooth_frames(rng, 2),
            random_actions(robot, rng, 2),
            [0.0, 0.1],
            "p3",
            "p3_run1",
            "diri",
            extra={KEYPOINTS: np.zeros((2, 51))},
        )
    c = DiriDataset(root, image_size=16, cache=True)
    assert c.cache_path != path and not path.exists() and len(c) == 21
    assert np.load(c.cache_path, mmap_mode="r").shape[0] == 21


def test_dataloader_workers(dataset):
    root, _ = dataset
    ds = DiriDataset(root, image_size=8, cache=True, past_frames=1)
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2)
    batches = list(loader)
    assert sum(len(b["index"]) for b in batches) == 19
    assert batches[0]["image"].shape == (8, 3, 8, 8) and batches[0]["participant"][0] == "p1"


@pytest.mark.parametrize("bad", [[-1], [19]])
def test_reader_rejects_bad_indices(dataset, bad):
    from dirigent.data import DatasetError

    with pytest.raises(DatasetError, match="out of range"):
        DiriDataset(dataset[0], indices=bad, cache=False)


def test_cache_with_missing_image_fails_cleanly(dataset):
    from dirigent.data import DatasetError

    root, _ = dataset
    victim = root / "data/chunk-000/file-003.parquet"
    table = pq.read_table(victim)
    key = "observation.images.left_eye"
    col = table.column(key).combine_chunks()
    frames = col.field("bytes").to_pylist()
    frames[2] = None
    broken = pa.StructArray.from_arrays(
        [pa.array(frames, pa.binary()), col.field("path")], fields=list(col.type)
    )
    pq.write_table(table.set_column(table.column_names.index(key), key, broken), victim)
    with pytest.raises(DatasetError, match=f"{victim}: row 2: {key} has no image bytes"):
        DiriDataset(root, image_size=8, cache=True)
    assert [p.name for p in (root / "cache").iterdir() if p.suffix in (".npy", ".tmp")] == []
