"""`dirigent data check`: passes on good data, fails with the right message on each kind of bad data."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from data_helpers import EPISODES, write_dataset

from dirigent.cli import main
from dirigent.data.check import check_dataset

DATA1 = "data/chunk-000/file-001.parquet"
DATA2 = "data/chunk-000/file-002.parquet"


@pytest.fixture
def good(tmp_path, robot):
    root = tmp_path / "ds"
    write_dataset(root, robot, episodes=EPISODES[:3])
    return root


def test_good_dataset(good, capsys):
    assert main(["data", "check", str(good)]) == 0
    out = capsys.readouterr().out
    assert "episodes: 3   frames: 12   images checked: 12" in out
    assert "participants (2): p1, p2" in out and "tasks (1): diri" in out
    assert "r_joint1" in out and "OK: no problems found" in out
    assert main(["data", "check", str(good), "--quick"]) == 0
    assert "images checked: " in capsys.readouterr().out


def _rewrite(root, rel, fn):
    path = root / rel
    table = pq.read_table(path)
    pq.write_table(fn(table), path)


def _set_column(table, name, values, type_=None):
    i = table.column_names.index(name)
    return table.set_column(i, pa.field(name, type_ or table.schema.field(name).type), values)


def _actions(table, fn, width=26):
    a = table.column("action").combine_chunks().flatten().to_numpy().reshape(-1, 26).copy()
    a = fn(a)
    arr = pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1).astype(np.float32)), width)
    return _set_column(table, "action", arr, pa.list_(pa.float32(), width))


def _nan(a):
    a[1, 3] = np.nan
    return a


def _too_high(a):
    a[0, 0] = 9.0
    return a


def _image(table, row, data):
    key = "observation.images.left_eye"
    col = table.column(key).combine_chunks()
    frames = col.field("bytes").to_pylist()
    frames[row] = data
    new = pa.StructArray.from_arrays(
        [pa.array(frames, pa.binary()), col.field("path")], fields=list(col.type)
    )
    return _set_column(table, key, new)


def _drop_tasks_index(root):
    path = root / "meta/tasks.parquet"
    pq.write_table(pq.read_table(path).replace_schema_metadata(None), path)


CORRUPTIONS = {
    "missing image": (
        lambda r: _rewrite(r, DATA1, lambda t: _image(t, 2, None)),
        f"{DATA1}: row 2: image bytes missing (episode 1, frame 2)",
    ),
    "undecodable image": (
        lambda r: _rewrite(r, DATA2, lambda t: _image(t, 0, b"xx")),
        f"{DATA2}: row 0: cannot decode image (episode 2, frame 0)",
    ),
    "tasks not indexed by task": (
        _drop_tasks_index,
        "tasks.parquet: not indexed by the task string",
    ),
    "no camera stats": (
        lambda r: (r / "meta/stats.json").write_text(
            json.dumps(
                {
                    k: v
                    for k, v in json.loads((r / "meta/stats.json").read_text()).items()
                    if "images" not in k
                }
            )
        ),
        "stats.json: no entry for the camera 'observation.images.left_eye'",
    ),
    "nan action": (
        lambda r: _rewrite(r, DATA1, lambda t: _actions(t, _nan)),
        f"{DATA1}: row 1: action r_joint4 is nan",
    ),
    "wrong action width": (
        lambda r: _rewrite(r, DATA1, lambda t: _actions(t, lambda a: a[:, :25], width=25)),
        f"{DATA1}: column 'action' is fixed_size_list",
    ),
    "timestamps backwards": (
        lambda r: _rewrite(
            r, DATA1, lambda t: _set_column(t, "timestamp", pa.array(np.array([0, 0.2, 0.1], np.float32)))
        ),
        f"{DATA1}: row 2: timestamps not increasing",
    ),
    "index gap": (
        lambda r: _rewrite(
            r,
            DATA1,
            lambda t: _set_column(t, "index", pa.array(np.array([4, 5, 7]))),
        ),
        f"{DATA1}: row 2: index not contiguous",
    ),
    "out of limits": (
        lambda r: _rewrite(r, DATA1, lambda t: _actions(t, _too_high)),
        "actions outside the robot's limits: r_joint1 [",
    ),
    "column not in info": (
        lambda r: _rewrite(r, DATA1, lambda t: t.append_column("surprise", pa.array([1, 2, 3]))),
        f"{DATA1}: columns missing [], not in info.json ['surprise']",
    ),
    "missing data file": (lambda r: (r / DATA1).unlink(), f"{DATA1}: data file not found"),
    "stale stats": (
        lambda r: (r / "meta/stats.json").write_text(json.dumps({"action": {"count": [3]}})),
        "stats.json: computed over 3 frames, the data has 12 (stale)",
    ),
    "unknown robot": (
        lambda r: (r / "meta/info.json").write_text(
            (r / "meta/info.json").read_text().replace('"robot_type": "nicol"', '"robot_type": "marvin"')
        ),
        "unknown robot 'marvin'",
    ),
}


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_bad_dataset(good, kind, capsys):
    corrupt, message = CORRUPTIONS[kind]
    corrupt(good)
    assert main(["data", "check", str(good)]) == 1
    out = capsys.readouterr().out
    assert "PROBLEMS (" in out
    assert message in out, out


def test_empty_dataset(tmp_path, robot, capsys):
    from dirigent.data import DatasetWriter

    DatasetWriter(tmp_path / "empty", robot, fps=10).close()
    assert main(["data", "check", str(tmp_path / "empty")]) == 1
    assert "the dataset is empty" in capsys.readouterr().out
    assert not check_dataset(tmp_path / "nowhere").ok
