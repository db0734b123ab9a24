"""The format rules that make the real lerobot (0.4.x) load our datasets, pinned without lerobot installed.

benchmarks/lerobot_interop.py checks the same datasets with lerobot itself.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from dirigent.data import load_meta

KEY = "observation.images.left_eye"


def test_image_column_is_lerobots_embedded_image(dataset):
    root, written = dataset
    schema = pq.read_schema(root / "data/chunk-000/file-002.parquet")
    # datasets.Image's storage type: bytes + path; the bytes make it readable from any working directory
    assert schema.field(KEY).type == pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    hf = json.loads(schema.metadata[b"huggingface"])
    assert hf["info"]["features"][KEY] == {"_type": "Image"}
    # what lerobot's hf_transform_to_torch gets after datasets decodes the bytes with PIL
    row = pq.read_table(root / "data/chunk-000/file-002.parquet").column(KEY).to_pylist()[3]
    decoded = np.asarray(Image.open(io.BytesIO(row["bytes"])).convert("RGB"))
    np.testing.assert_array_equal(decoded, load_meta(root).image(7 + 3))
    assert np.abs(decoded.astype(int) - written["frames"][2][3]).mean() < 1.5


def test_info_fields_lerobot_reads(dataset):
    root, _ = dataset
    info = json.loads((root / "meta/info.json").read_text())
    for field in ("codebase_version", "fps", "robot_type", "total_episodes", "total_frames", "total_tasks",
                  "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "data_path", "video_path",
                  "splits", "features"):  # fmt: skip
        assert field in info, field
    assert info["codebase_version"] == "v3.0" and info["video_path"] is None
    img = info["features"][KEY]
    assert img["dtype"] == "image" and img["shape"] == [32, 32, 3]
    assert img["names"] == ["height", "width", "channels"] and img["info"]["storage"] == "embedded"
    for name, feat in info["features"].items():  # lerobot turns each shape into a datasets feature
        assert isinstance(feat["shape"], list) and len(feat["shape"]) in (1, 3), name


def test_tasks_indexed_by_task_string(dataset):
    root, _ = dataset
    table = pq.read_table(root / "meta/tasks.parquet")
    pandas_meta = json.loads(table.schema.metadata[b"pandas"])
    assert pandas_meta["index_columns"] == ["task"]
    assert [c["name"] for c in pandas_meta["columns"]] == ["task_index", "task"]
    assert table.column_names == ["task_index", "task"]
    pd = pytest.importorskip("pandas")
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.iloc[1].name == "wave" and int(tasks.loc["diri", "task_index"]) == 0


def test_episode_file_columns(dataset):
    root, _ = dataset
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    for ep in eps:
        for col in ("data/chunk_index", "data/file_index", "meta/episodes/chunk_index",
                    "meta/episodes/file_index", "dataset_from_index", "dataset_to_index", "tasks",
                    "length"):  # fmt: skip
            assert col in ep, col
        assert (ep["meta/episodes/chunk_index"], ep["meta/episodes/file_index"]) == (0, 0)


def test_camera_stats(dataset):
    root, _ = dataset
    stats = json.loads((root / "meta/stats.json").read_text())
    cam = stats[KEY]
    assert set(cam) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    for name in ("min", "max", "mean", "std", "q01", "q50", "q99"):
        assert np.asarray(cam[name]).shape == (3, 1, 1), name
    meta = load_meta(root)
    # short episodes: every frame is sampled, so the figures are exact
    pixels = np.stack([meta.image(i) for i in range(meta.n_frames)]).reshape(-1, 3) / 255.0
    assert cam["count"] == [meta.n_frames]
    np.testing.assert_allclose(np.asarray(cam["mean"]).reshape(3), pixels.mean(0), atol=1e-9)
    np.testing.assert_allclose(np.asarray(cam["std"]).reshape(3), pixels.std(0), atol=1e-9)
    np.testing.assert_allclose(np.asarray(cam["min"]).reshape(3), pixels.min(0))
    np.testing.assert_allclose(np.asarray(cam["q50"]).reshape(3), np.quantile(pixels, 0.5, axis=0,
                               method="inverted_cdf"))  # fmt: skip


def test_frames_stored_once(dataset):
    """Each data file is its other columns plus at most the frames' bytes once (snappy may shave headers)."""
    root, _ = dataset
    meta = load_meta(root)
    assert not (root / "images").exists()
    for e in range(meta.n_episodes):
        path = root / f"data/chunk-000/file-{e:03d}.parquet"
        jpeg = sum(len(b) for b in meta.episode_images(e))
        buf = io.BytesIO()
        pq.write_table(pq.read_table(path).drop_columns([KEY]), buf, row_group_size=128)
        grown = path.stat().st_size - len(buf.getvalue())
        assert 0.5 * jpeg < grown < jpeg + 1_000, (e, jpeg, grown)
