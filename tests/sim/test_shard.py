"""`dirigent sim record --shard K/N` + `dirigent data merge`: the merge of shards recorded in separate
processes is the unsharded recording, frame for frame and file for file; shards that do not belong
together are refused, naming the file and the field; an interrupted shard resumes."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from dirigent.cli import main
from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.merge import Shard, episode_recordings, merge_shards
from dirigent.sim.recorder import RecordSettings, record

# 3 people x 2 recordings: with 2 shards every person's recordings are split between the shards.
SIZE = dict(participants=3, recordings=2, seconds=2.0, seed=5, resolution=32)
FLAGS = [
    "--participants", "3", "--recordings", "2", "--seconds", "2", "--seed", "5", "--resolution", "32",
]  # fmt: skip
# Metadata fields a merge may legitimately write differently from the unsharded recording. None: the
# recorder keeps no creation time or host, and a merge leaves no trace of the shards in the dataset.
MAY_DIFFER: dict[str, set[str]] = {
    fmt.INFO_PATH: set(),
    fmt.STATS_PATH: set(),
    "meta/sim_record.json": set(),
}


def digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".writer.lock"
    }


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> dict[str, Path]:
    """The unsharded recording (in this process) and shards 0/2 and 1/2 (two processes, meanwhile)."""
    root = tmp_path_factory.mktemp("shard")
    env = dict(os.environ, DIRIGENT_PROGRESS="0")
    procs = {
        k: subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dirigent.cli",
                "sim",
                "record",
                "--out",
                str(root / f"shard{k}"),
                *FLAGS,
                "--shard",
                f"{k}/2",
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for k in (0, 1)
    }
    assert main(["sim", "record", "--out", str(root / "whole"), *FLAGS]) == 0
    for k, p in procs.items():
        out, _ = p.communicate(timeout=900)
        assert p.returncode == 0, out
        assert f"shard {k}/2 now 3 episodes" in out, out
    return {"root": root, "whole": root / "whole", "s0": root / "shard0", "s1": root / "shard1"}


@pytest.fixture(scope="module")
def merged(recorded) -> Path:
    out = recorded["root"] / "merged"
    assert main(["data", "merge", str(out), str(recorded["s1"]), str(recorded["s0"])]) == 0
    return out


def test_shards_take_alternate_episodes(recorded):
    names = episode_recordings([f"participant-0{i}" for i in range(3)], 2)
    for k in (0, 1):
        eps = fmt.read_episodes(recorded[f"s{k}"])
        assert [e["recording"] for e in eps] == names[k::2]
        settings = json.loads((recorded[f"s{k}"] / "meta/sim_record.json").read_text())
        assert settings["shard"]["index"] == k and settings["shard"]["count"] == 2


def test_merge_equals_unsharded_frame_for_frame(recorded, merged):
    whole = recorded["whole"]
    eps_w, eps_m = fmt.read_episodes(whole), fmt.read_episodes(merged)
    assert eps_m == eps_w  # indices, lengths, participants, recordings, start times, reports
    for ep in eps_w:
        rel = fmt.data_relpath(ep["episode_index"])
        a, b = pq.read_table(whole / rel), pq.read_table(merged / rel)
        assert b.schema.equals(a.schema, check_metadata=True)
        for name in a.column_names:  # every column: images (bytes), actions, keypoints, indices, ...
            assert b.column(name).to_pylist() == a.column(name).to_pylist(), (rel, name)
    assert pq.read_table(merged / fmt.TASKS_PATH).equals(pq.read_table(whole / fmt.TASKS_PATH))
    for rel, allowed in MAY_DIFFER.items():
        a, b = (json.loads((r / rel).read_text()) for r in (whole, merged))
        differ = {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
        assert differ <= allowed, (rel, differ)
    # And the strongest form: the same bytes in every file (MAY_DIFFER is empty).
    assert digest(merged) == digest(whole)
    assert not [p for p in merged.parent.iterdir() if ".merge-" in p.name]  # the temp folder was renamed
    assert main(["data", "check", str(merged)]) == 0


def test_interrupted_shard_resumes(recorded, tmp_path, robot):
    out = tmp_path / "s1"
    with pytest.raises(KeyboardInterrupt):
        record(
            out,
            RecordSettings(**SIZE),
            robot=robot,
            progress_bar=False,
            stop_after_frames=40,
            shard=Shard(1, 2),
        )
    with pytest.raises(DatasetError, match=r"episodes/chunk-000/file-000.parquet: shard 1/2 is unfinished"):
        merge_shards(tmp_path / "m", [recorded["s0"], out], progress_bar=False)
    assert not (tmp_path / "m").exists()
    with pytest.raises(ValueError, match=r"sim_record.json: field shard.index is 1, this run has 0"):
        record(out, RecordSettings(**SIZE), robot=robot, progress_bar=False, shard=Shard(0, 2))
    again = record(out, RecordSettings(**SIZE), robot=robot, progress_bar=False, shard=Shard(1, 2))
    assert again["recordings_written"] == 2 and again["recordings_skipped"] == 1
    assert digest(out) == digest(recorded["s1"])


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".writer.lock"))
    return dst


def _edit(path: Path, change) -> None:
    d = json.loads(path.read_text())
    change(d)
    path.write_text(json.dumps(d))


def test_merge_refuses_shards_that_do_not_belong_together(recorded, tmp_path):
    s0, s1 = recorded["s0"], recorded["s1"]
    out = tmp_path / "out"

    def refused(inputs, pattern):
        with pytest.raises(DatasetError, match=pattern):
            merge_shards(out, inputs, progress_bar=False)
        assert not out.exists()
        assert not [p for p in tmp_path.iterdir() if ".merge-" in p.name]

    refused([s0], r"shard\(s\) 1/2 are missing")
    refused([s0, _copy(s0, tmp_path / "dup"), s1], r"dup and .*shard0 are both shard 0/2|shard0 and .*dup")
    seed = _copy(s1, tmp_path / "seed")
    _edit(seed / "meta/sim_record.json", lambda d: d.update(seed=6))
    refused([s0, seed], r"seed/meta/sim_record.json: field 'seed' is 6, .*shard0/meta/sim_record.json has 5")
    robot = _copy(s1, tmp_path / "robot")
    _edit(robot / fmt.INFO_PATH, lambda d: d.update(robot_type="nico"))
    refused([s0, robot], r"robot/meta/info.json: field 'robot_type' is 'nico'")
    version = _copy(s1, tmp_path / "version")
    _edit(version / "meta/sim_record.json", lambda d: d["shard"].update(dirigent="0.0.0"))
    refused([s0, version], r"version/meta/sim_record.json: field shard.dirigent is '0.0.0'")
    layout = _copy(s1, tmp_path / "layout")
    _edit(layout / fmt.INFO_PATH, lambda d: d.update(codebase_version="v2.1"))
    refused([s0, layout], r"layout/meta/info.json: codebase_version is 'v2.1'")
    split = _copy(s1, tmp_path / "split")
    _edit(split / "meta/sim_record.json", lambda d: d["shard"].update(count=3))
    refused([s0, split], r"split/meta/sim_record.json: field shard.count is 3")
    refused([s0, recorded["whole"]], r"whole/meta/sim_record.json: no field 'shard'")
    (out / "x").parent.mkdir()
    (out / "x").write_text("")
    with pytest.raises(DatasetError, match="already exists"):
        merge_shards(out, [s0, s1], progress_bar=False)


def test_shard_flag_errors(tmp_path, capsys):
    for command, flag in ((["sim", "record"], "--shard"), (["data", "merge"], "--no-check")):
        with pytest.raises(SystemExit) as done:  # the help texts format (argparse %-expands them)
            main([*command, "--help"])
        assert done.value.code == 0 and flag in capsys.readouterr().out
    for bad in ("2/2", "1", "a/b", "-1/2", "0/0"):
        with pytest.raises(ValueError, match="K/N"):
            Shard.parse(bad)
    assert Shard.parse(" 3/4 ") == Shard(3, 4) and str(Shard(3, 4)) == "3/4"
    assert main(["sim", "record", "--robot", "nico", "--out", str(tmp_path / "e"), "--shard", "0/2"]) == 2
    assert "--shard is for DIRI" in capsys.readouterr().err
    assert main(["sim", "record", "--out", str(tmp_path / "f"), "--shard", "2/2"]) == 2
    assert main(["sim", "record", "--out", str(tmp_path / "f"), *FLAGS, "--shard", "6/7"]) == 2
    assert "has 6 episodes, so shard 6 would get none" in capsys.readouterr().err
    assert not (tmp_path / "f").exists()
    assert main(["data", "merge", str(tmp_path / "g"), str(tmp_path / "nothing")]) == 2
    assert "not a dataset" in capsys.readouterr().err


def test_whole_recording_is_not_resumed_as_a_shard(recorded, tmp_path, robot):
    whole = _copy(recorded["whole"], tmp_path / "whole")
    with pytest.raises(ValueError, match=r"field 'shard': this folder holds a whole recording"):
        record(whole, RecordSettings(**SIZE), robot=robot, progress_bar=False, shard=Shard(0, 2))
