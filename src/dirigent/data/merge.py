"""Sharded simulated recordings: which episodes shard K of N records, and `merge_shards`, which joins the
finished shards into the dataset that the unsharded `dirigent sim record` would have written.

Episode n of a recording is its position in the unsharded order (person-major: n = person * recordings +
recording); shard K of N records the episodes with n % N == K. Every episode's random streams come from
(seed, person, recording) only, so a shard's episodes are the unsharded run's, byte for byte. A merge puts
them back in the unsharded order and renumbers what depends on the order (episode, global frame and task
indices, the data file names); it reads nothing but the shards' files, so it needs no simulator.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from dirigent import __version__
from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.utils.io import read_json, write_json_atomic

SETTINGS_PATH = "meta/sim_record.json"
SHARD_KEY = "shard"
"""The key of meta/sim_record.json that only a shard's folder has."""
SHARD_FORMAT = 1
"""Version of this contract (episode order, round-robin assignment, what the shard block holds)."""
# info.json fields that follow from the episodes; every other field must agree between shards.
INFO_TOTALS = ("total_episodes", "total_frames", "total_tasks", "total_participants", "splits")


@dataclasses.dataclass(frozen=True)
class Shard:
    """Shard `index` of `count` (0-based): the episodes n with n % count == index."""

    index: int
    count: int

    def __post_init__(self) -> None:
        if self.count < 1 or not 0 <= self.index < self.count:
            raise ValueError(f"shard {self.index}/{self.count}: want K/N with N >= 1 and 0 <= K < N")

    @classmethod
    def parse(cls, text: str) -> Shard:
        """Parse "K/N", e.g. "0/4" (the first of four); Slurm's $SLURM_ARRAY_TASK_ID is K."""
        k, sep, n = text.strip().partition("/")
        if not sep or not k.strip().isdigit() or not n.strip().isdigit():
            raise ValueError(f"--shard {text!r}: want K/N, e.g. 0/4 (shard K of N, counted from 0)")
        return cls(int(k), int(n))

    def takes(self, episode: int) -> bool:
        return episode % self.count == self.index

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def as_dict(self) -> dict[str, Any]:
        """What a shard's meta/sim_record.json keeps under "shard" (a merge refuses shards that differ)."""
        return {
            "index": self.index,
            "count": self.count,
            "format": SHARD_FORMAT,
            "dirigent": __version__,
            "codebase_version": fmt.CODEBASE_VERSION,
        }


def recording_name(person: str, recording: int) -> str:
    """The episode's `recording` field (unique in a dataset; what resuming and merging match on)."""
    return f"{person}/rec-{recording}"


def episode_recordings(people: list[str], recordings: int) -> list[str]:
    """Recording names in the unsharded order: episode n is the n-th."""
    return [recording_name(p, r) for p in people for r in range(recordings)]


@dataclasses.dataclass
class _ShardIn:
    root: Path
    info: dict[str, Any]
    settings: dict[str, Any]
    shard: Shard
    episodes: list[dict[str, Any]]


def _read_shard(root: Path) -> _ShardIn:
    info = fmt.read_info(root)
    fmt.require_current_layout(root, info)
    path = root / SETTINGS_PATH
    if not path.exists():
        raise DatasetError(f"{path}: not found; {root} was not recorded by `dirigent sim record --shard`")
    try:
        settings = read_json(path)
    except ValueError as e:
        raise DatasetError(str(e)) from None
    block = settings.get(SHARD_KEY)
    if not isinstance(block, dict):
        raise DatasetError(
            f"{path}: no field {SHARD_KEY!r}; {root} is a whole recording, not one recorded with --shard K/N"
        )
    want = Shard(0, 1).as_dict()
    for field in ("format", "codebase_version", "dirigent"):
        if block.get(field) != want[field]:
            raise DatasetError(
                f"{path}: field {SHARD_KEY}.{field} is {block.get(field)!r}; this dirigent "
                f"({__version__}) merges {field} {want[field]!r}: record the shard again with this version"
            )
    try:
        shard = Shard(int(block["index"]), int(block["count"]))
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(f"{path}: field {SHARD_KEY} is {block!r}: {e}") from None
    return _ShardIn(root, info, settings, shard, fmt.read_episodes(root))


def _check_together(shards: list[_ShardIn]) -> None:
    """Refuse shards of different recordings, a missing or duplicated shard and unfinished shards."""
    ref = shards[0]
    ref_settings = {k: v for k, v in ref.settings.items() if k != SHARD_KEY}
    for s in shards[1:]:
        path = s.root / SETTINGS_PATH
        if s.shard.count != ref.shard.count:
            raise DatasetError(
                f"{path}: field {SHARD_KEY}.count is {s.shard.count}, {ref.root / SETTINGS_PATH} has "
                f"{ref.shard.count}: these are shards of different splits"
            )
        have = {k: v for k, v in s.settings.items() if k != SHARD_KEY}
        for key in sorted(set(have) | set(ref_settings)):
            if have.get(key) != ref_settings.get(key):
                raise DatasetError(
                    f"{path}: field {key!r} is {have.get(key)!r}, {ref.root / SETTINGS_PATH} has "
                    f"{ref_settings.get(key)!r}: not shards of one recording"
                )
        for key in sorted(set(s.info) | set(ref.info)):
            if key not in INFO_TOTALS and s.info.get(key) != ref.info.get(key):
                file = fmt.info_file(key)
                raise DatasetError(
                    f"{s.root / file}: field {key!r} is {s.info.get(key)!r}, "
                    f"{ref.root / file} has {ref.info.get(key)!r}: not shards of one recording"
                )
    count = ref.shard.count
    seen: dict[int, Path] = {}
    for s in shards:
        if s.shard.index in seen:
            raise DatasetError(
                f"{s.root / SETTINGS_PATH}: field {SHARD_KEY}.index: {s.root} and {seen[s.shard.index]} are "
                f"both shard {s.shard}; give each shard once"
            )
        seen[s.shard.index] = s.root
    missing = [k for k in range(count) if k not in seen]
    if missing:
        raise DatasetError(
            f"{ref.root / SETTINGS_PATH}: field {SHARD_KEY}.count is {count}, but shard(s) "
            f"{', '.join(f'{k}/{count}' for k in missing)} are missing from the inputs"
        )
    names = episode_recordings(list(ref_settings["people"]), int(ref_settings["recordings"]))
    for s in shards:
        want = [r for n, r in enumerate(names) if s.shard.takes(n)]
        have = [ep["recording"] for ep in s.episodes]
        path = s.root / fmt.EPISODES_PATH
        extra = sorted(set(have) - set(want))
        if extra:
            raise DatasetError(
                f"{path}: field 'recording' has {extra[0]!r}, which is not an episode of shard {s.shard} "
                f"({len(extra)} such)"
            )
        absent = [r for r in want if r not in set(have)]
        if absent:
            raise DatasetError(
                f"{path}: shard {s.shard} is unfinished: {len(have)} of {len(want)} episodes, first missing "
                f"recording {absent[0]!r}; rerun its `dirigent sim record ... --shard {s.shard}` (it resumes)"
            )


def merge_shards(
    out: str | os.PathLike, inputs: list[str | os.PathLike], progress_bar: bool = True, check: bool = True
) -> dict[str, Any]:
    """Join the shard folders `inputs` (all N of them, any order) into a new dataset at `out`.

    The merge is written to a temporary folder beside `out` and renamed onto it at the end, so `out` is
    either absent or complete. check: run `check_dataset` (quick) on the result before the rename.
    """
    from dirigent.data.check import check_dataset
    from dirigent.data.stats import compute_stats
    from dirigent.data.writer import write_data_file
    from dirigent.utils.progress import progress

    out = Path(out)
    if not inputs:
        raise DatasetError("no shards to merge")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(f"{out}: already exists; merge into a new folder")
    shards = sorted((_read_shard(Path(p)) for p in inputs), key=lambda s: s.shard.index)
    _check_together(shards)
    ref = shards[0]
    settings = {k: v for k, v in ref.settings.items() if k != SHARD_KEY}
    names = episode_recordings(list(settings["people"]), int(settings["recordings"]))
    where = {ep["recording"]: (s, ep) for s in shards for ep in s.episodes}
    info = dict(ref.info)
    key = info["image_key"]
    schema = fmt.frame_schema(len(info["features"]["action"]["names"]), key, fmt.extra_features(info))

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.merge-", dir=out.parent))
    quiet = {} if progress_bar else {"disable": True}
    bar = progress(total=len(names), unit="episode", desc="data merge", **quiet)
    try:
        rows: list[dict[str, Any]] = []
        tasks: dict[str, int] = {}
        start = 0
        for n, name in enumerate(names):
            shard, ep = where[name]
            src = shard.root / fmt.data_relpath(ep["episode_index"])
            table = fmt.read_parquet(src, "data").combine_chunks()
            length = ep["length"]
            if table.num_rows != length:
                raise DatasetError(
                    f"{src}: {table.num_rows} rows, {shard.root / fmt.EPISODES_PATH} says {length}"
                )
            task_index = tasks.setdefault(ep["task"], len(tasks))
            # Only what depends on the episode's place in the dataset changes; frames and labels are copied.
            renumbered = {
                "episode_index": pa.array([n] * length, pa.int64()),
                "index": pa.array(range(start, start + length), pa.int64()),
                "task_index": pa.array([task_index] * length, pa.int64()),
            }
            try:
                cols = [renumbered.get(f.name, table.column(f.name)) for f in schema]
            except KeyError as e:
                raise DatasetError(f"{src}: no column {e}") from None
            dst = tmp / fmt.data_relpath(n)
            dst.parent.mkdir(parents=True, exist_ok=True)
            write_data_file(pa.Table.from_arrays(cols, schema=schema), dst, key)
            chunk, file = fmt.chunk_file(n)
            rows.append(
                dict(
                    ep,
                    episode_index=n,
                    dataset_from_index=start,
                    dataset_to_index=start + length,
                    task_index=task_index,
                    **{"data/chunk_index": chunk, "data/file_index": file},
                )
            )
            start += length
            bar.update(1)
        (tmp / fmt.EPISODES_PATH).parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(rows, schema=fmt.EPISODES_SCHEMA), tmp / fmt.EPISODES_PATH)
        pq.write_table(fmt.tasks_table(list(tasks)), tmp / fmt.TASKS_PATH)
        # The writer's totals (DatasetWriter._write_info), from the merged episodes.
        info.update(
            total_episodes=len(rows),
            total_frames=start,
            total_tasks=len(tasks),
            total_participants=len({r["participant"] for r in rows}),
            splits={"train": f"0:{len(rows)}"},
        )
        record = info.get("robot")
        if record and record.get("bundle"):  # the robot's copy (the same in every shard: checked above)
            from dirigent.robots.bundle import BundleError, check_bundle

            try:
                check_bundle(ref.root / record["bundle"], record.get("sha256"), record.get("files"))
            except BundleError as e:
                raise DatasetError(str(e)) from None
            shutil.copytree(ref.root / record["bundle"], tmp / record["bundle"])
        fmt.write_info(tmp, info)
        write_json_atomic(tmp / fmt.STATS_PATH, compute_stats(tmp))
        write_json_atomic(tmp / SETTINGS_PATH, settings)
        if check:
            report = check_dataset(tmp, quick=True)
            if not report.ok:
                raise DatasetError(f"{out}: the merge fails `dirigent data check`:\n{report.summary()}")
        if out.exists():
            out.rmdir()  # empty (checked above); rename needs the name free
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        bar.close()
    return {
        "out": str(out),
        "shards": len(shards),
        "total_episodes": len(rows),
        "total_frames": start,
        "total_participants": info["total_participants"],
    }
