"""`dirigent data upgrade DIR`: bring a dataset to the current layout, in place, resumably.

What it changes (each step is idempotent, so an interrupted upgrade is finished by running it again):
  1. frames kept as files under images/ are embedded, byte for byte, in each episode's data file;
  2. meta/episodes gains `meta/episodes/chunk_index` / `file_index`; meta/tasks.parquet is indexed by the
     task string; info.json gains lerobot's file-size fields and `storage: "embedded"`;
  3. meta/stats.json is recomputed (now with the camera's entry); then images/ is removed;
  4. the dataset's own fields (camera, image_key, image_storage, total_participants, ...) move from info.json,
     which keeps lerobot's fields only, to meta/dirigent.json.

It adds no copy of the robot (meta/robot/) by itself: which version of a robot the data were recorded with is
not known afterwards, so such a dataset goes on using the installed built-in robot of its `robot_type`.
`--robot SPEC` says which (a spec file, a robot folder or a built-in name): its copy is written to meta/robot/
and recorded in meta/dirigent.json, refused where its name or action names are not the dataset's, or where the
dataset already carries a copy of another version. The copy is written under a temporary name and renamed
into place, then recorded (an interrupted upgrade leaves the dataset as it was; run it again to finish).
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from dirigent.data import format as fmt
from dirigent.data.errors import DatasetError
from dirigent.data.stats import compute_stats
from dirigent.data.writer import write_data_file
from dirigent.utils.io import atomic_path, write_json_atomic
from dirigent.utils.progress import progress


@dataclasses.dataclass
class UpgradeReport:
    root: Path
    episodes_embedded: int = 0
    frames_embedded: int = 0
    bytes_embedded: int = 0
    removed_images_dir: bool = False
    changed_meta: list[str] = dataclasses.field(default_factory=list)

    def summary(self) -> str:
        if not (self.episodes_embedded or self.removed_images_dir or self.changed_meta):
            return f"{self.root}: already in the current layout; nothing changed"
        lines = [f"{self.root}: upgraded"]
        if self.episodes_embedded:
            lines.append(
                f"  embedded {self.frames_embedded} frames ({self.bytes_embedded / 1e6:.1f} MB) of "
                f"{self.episodes_embedded} episode(s) in their data files"
            )
        if self.changed_meta:
            lines.append("  metadata: " + ", ".join(self.changed_meta))
        if self.removed_images_dir:
            lines.append("  removed images/ (every frame is in data/)")
        return "\n".join(lines)


def _embed_episode(
    root: Path, ep: dict, key: str, ext: str, extras: dict[str, int]
) -> tuple[int, int] | None:
    """Rewrite one legacy data file with its frames embedded; None if it already is."""
    e = ep["episode_index"]
    path = root / fmt.data_relpath(e)
    table = fmt.read_parquet(path, "data")
    if key not in table.column_names:
        raise DatasetError(f"{path}: column {key!r} missing")
    col = table.column(key)
    if pa.types.is_struct(col.type):
        return None
    if not pa.types.is_string(col.type):
        raise DatasetError(f"{path}: column {key!r} is {col.type}, expected file paths (string)")
    rels = col.to_pylist()
    data: list[bytes] = []
    for r, rel in enumerate(rels):
        src = root / rel
        if not src.is_file():
            raise DatasetError(f"{path}: row {r}: image file {src} not found; nothing was changed for it")
        data.append(src.read_bytes())
    images = pa.StructArray.from_arrays(
        [pa.array(data, pa.binary()), pa.array([fmt.frame_name(r, ext) for r in range(len(rels))])],
        fields=list(fmt.IMAGE_STRUCT),
    )
    n_actions = table.schema.field("action").type.list_size
    schema = fmt.frame_schema(n_actions, key, extras)
    arrays = [images if name == key else table.column(name) for name in schema.names]
    new = pa.Table.from_arrays(arrays, schema=schema)
    with atomic_path(path) as tmp:
        write_data_file(new, tmp, key)
    return len(rels), sum(len(d) for d in data)


def add_robot_copy(root: Path, robot: Any) -> str | None:
    """Write `robot`'s copy to root/meta/robot/ and record it (a dataset recorded for it before robots
    travelled with their data); None where that copy is already there, else what changed. Refuses
    (`DatasetError`) a robot of another name or action names, and a dataset carrying another version."""
    from dirigent.robots import bundle

    info = fmt.read_info(root)
    names = list(info["features"]["action"].get("names") or [])
    where = root / fmt.INFO_PATH
    if robot.name != info["robot_type"]:
        raise DatasetError(
            f"{where}: the dataset was recorded for robot {info['robot_type']!r}, not {robot.name!r}"
        )
    if list(robot.action_names) != names:
        diff = next(
            (
                f"; action {i} is {a!r} in the dataset, {b!r} in the robot"
                for i, (a, b) in enumerate(zip(names, robot.action_names, strict=False))
                if a != b
            ),
            "",
        )
        raise DatasetError(
            f"{where}: the dataset's {len(names)} actions are not those of robot {robot.name!r} "
            f"({robot.spec.path}: {len(robot.action_names)}){diff}"
        )
    try:
        have = info.get("robot")
        if have and have.get("bundle"):
            bundle.check_same_copy(robot, have, root / have["bundle"], str(root / fmt.DIRIGENT_PATH))
            return None
        sha = bundle.write_bundle(robot, root / fmt.ROBOT_PATH)
    except bundle.BundleError as e:
        raise DatasetError(str(e)) from None
    info["robot"] = bundle.bundle_record(root / fmt.ROBOT_PATH, root)
    fmt.write_info(root, info)
    return f"robot copy {fmt.ROBOT_PATH}/ ({robot.name}, sha256 {sha[:12]}, from {robot.spec.path})"


def upgrade_dataset(root: str | Path, robot: Any = None) -> UpgradeReport:
    """Upgrade `root` in place (see the module docstring); holds the writer's lock while it works. `robot`
    (a `Robot`): the robot the dataset was recorded for, whose copy it gains (`add_robot_copy`)."""
    root = Path(root)
    info = fmt.read_info(root)
    report = UpgradeReport(root=root)
    with open(root / "meta" / ".writer.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetError(f"{root}: a DatasetWriter has it open; upgrade it afterwards") from None
        key = info["image_key"]
        feature = info["features"][key]
        ext = feature["info"]["format"]
        extras = fmt.extra_features(info)
        episodes = fmt.read_episodes(root)
        bar = progress(total=len(episodes), desc="embed frames", unit="ep")
        for ep in episodes:
            done = _embed_episode(root, ep, key, ext, extras)
            if done is not None:
                report.episodes_embedded += 1
                report.frames_embedded += done[0]
                report.bytes_embedded += done[1]
            bar.update(1)
        bar.close()

        if episodes and any(f.name not in episodes[0] for f in fmt.EPISODES_SCHEMA):
            for ep in episodes:
                ep.setdefault("meta/episodes/chunk_index", 0)
                ep.setdefault("meta/episodes/file_index", 0)
            with atomic_path(root / fmt.EPISODES_PATH) as tmp:
                pq.write_table(pa.Table.from_pylist(episodes, schema=fmt.EPISODES_SCHEMA), tmp)
            report.changed_meta.append("episodes table (meta/episodes columns)")

        tasks_table = fmt.read_parquet(root / fmt.TASKS_PATH, "tasks")
        if (tasks_table.schema.metadata or {}).get(b"pandas") is None:
            tasks = [str(t) for t in tasks_table.column("task").to_pylist()]
            with atomic_path(root / fmt.TASKS_PATH) as tmp:
                pq.write_table(fmt.tasks_table(tasks), tmp)
            report.changed_meta.append("tasks.parquet (indexed by task)")

        new_info = dict(info)
        new_info["features"] = {**info["features"], key: {**feature, "info": dict(feature["info"])}}
        image_info = new_info["features"][key]["info"]
        image_info["storage"] = fmt.IMAGE_STORAGE
        image_info.pop("path", None)
        new_info["image_storage"] = {"storage": fmt.IMAGE_STORAGE, "format": ext}
        new_info.pop("image_path", None)
        new_info.setdefault("data_files_size_in_mb", fmt.DATA_FILES_SIZE_IN_MB)
        new_info.setdefault("video_files_size_in_mb", fmt.VIDEO_FILES_SIZE_IN_MB)
        moved = fmt.fields_to_move(root)
        if new_info != info or moved or not (root / fmt.DIRIGENT_PATH).exists():
            fmt.write_info(root, new_info)
            report.changed_meta.append("info.json")
            if moved:
                report.changed_meta.append(f"fields {', '.join(moved)} moved to {fmt.DIRIGENT_PATH}")

        stats_path = root / fmt.STATS_PATH
        stale = not stats_path.exists() or key not in json.loads(stats_path.read_text())
        if episodes and (stale or report.episodes_embedded):
            write_json_atomic(stats_path, compute_stats(root))
            report.changed_meta.append("stats.json (camera entry)")

        images_dir = root / "images"
        if images_dir.exists():
            shutil.rmtree(images_dir)
            report.removed_images_dir = True
        if robot is not None:
            added = add_robot_copy(root, robot)
            if added:
                report.changed_meta.append(added)
    return report


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", type=Path, metavar="DIR", help="dataset folder, upgraded in place")
    parser.add_argument(
        "--robot",
        default=None,
        metavar="SPEC",
        help="the robot the dataset was recorded for (spec file, robot folder or built-in name): a copy of "
        "it is added to meta/robot/ (refused if its name or action names differ from the dataset's)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        robot = None
        if args.robot is not None:
            from dirigent.robots import load_robot

            robot = load_robot(args.robot)
        report = upgrade_dataset(args.root, robot)
    except (DatasetError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0
