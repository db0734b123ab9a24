"""Robot bundles: a robot that travels with its data.

A bundle is a folder holding everything `load_robot` needs to build a robot, and nothing else::

    robot.yaml          the spec (dirigent.robots.spec), its file fields (`urdf`, `collision`) pointing
                        into the folder
    <name>.urdf         the URDF (at its path relative to the spec's folder, or by its name)
    meshes/...          every file the URDF references (`<mesh filename>`, `<texture filename>`), at its
                        path relative to the spec's folder, so the URDF's relative paths still resolve
    <collision>.json    the self-collision model the spec names, if any

Its content hash (`content_sha`) is the sha256 over the sorted relative paths (POSIX, UTF-8) and the bytes of
every file, so it is the same on every machine. Datasets (`meta/robot/`), checkpoints (`robot/` next to
config.json) and ONNX exports (`robot/` next to deploy.json) carry a bundle and record its hash (and each
file's), and `recorded_robot` is the one function that turns such a record back into a `Robot`:

    sha = write_bundle(load_robot("my_robot.yaml"), "DIR/meta/robot")
    robot = load_bundle("DIR/meta/robot", expected_sha=sha)     # refuses a changed copy
    robot = load_robot("DIR/meta/robot")                          # a bundle folder is a robot path too

A URDF that references a file by a `package://` (or any other) URI, by an absolute path or outside the
robot's folder cannot be bundled: whoever makes the spec rewrites those references to relative paths first.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any

import yaml

from .robot import BUILTIN, BUNDLE_SPEC, Robot, load_robot

REFERENCES = (("mesh", "filename"), ("texture", "filename"))
"""URDF elements and attributes that name a file the robot needs."""
SPEC_FILES = (("collision", "collision_path"),)
"""Spec fields (besides `urdf`) that name a file the robot needs, and the RobotSpec attribute of its path."""


class BundleError(ValueError):
    """A robot that cannot be bundled, a bundle that was changed, or a recorded robot that cannot be found."""


class RobotCopyWarning(UserWarning):
    """A dataset or checkpoint carries a copy of a built-in robot that differs from the installed one."""


# ---------------------------------------------------------------------------------------------- contents
def _spec_mapping(path: Path) -> dict[str, Any]:
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise BundleError(f"{path}: cannot parse the spec: {e}") from None
    if not isinstance(data, dict):
        raise BundleError(f"{path}: the spec must be a mapping, got {type(data).__name__}")
    return data


def _inside(path: Path, root: Path) -> PurePosixPath | None:
    try:
        return PurePosixPath(path.relative_to(root).as_posix())
    except ValueError:
        return None


def bundle_files(source: Robot | str | os.PathLike) -> dict[str, bytes]:
    """The files of `source`'s bundle (relative path -> bytes), read from where the robot lives.

    `source`: a `Robot` or a spec file / bundle path. The robot's folder is the spec's folder when the URDF
    lies inside it, else the URDF's folder; every file the URDF references must lie inside that folder.
    The spec is copied byte for byte when its file fields already name their files' places in the bundle,
    else it is rewritten (as YAML) to do so.
    """
    spec = source.spec if isinstance(source, Robot) else load_robot(source).spec
    spec_path, urdf_path = Path(spec.path), Path(spec.urdf_path).resolve()
    spec_dir = spec_path.parent.resolve()
    urdf_rel = _inside(urdf_path, spec_dir)
    root = spec_dir if urdf_rel is not None else urdf_path.parent
    urdf_rel = urdf_rel if urdf_rel is not None else PurePosixPath(urdf_path.name)

    urdf_bytes = urdf_path.read_bytes()
    files: dict[str, bytes] = {}
    try:
        tree = ET.fromstring(urdf_bytes)
    except ET.ParseError as e:
        raise BundleError(f"{urdf_path}: invalid URDF XML: {e}") from None
    for tag, attr in REFERENCES:
        for el in tree.iter(tag):
            ref = el.get(attr)
            if ref is None:
                continue
            where = f"{urdf_path}: <{tag} {attr}={ref!r}>"
            if "://" in ref:
                scheme = ref.split("://", 1)[0]
                raise BundleError(
                    f"{where}: a {scheme}:// URI; a robot travels with its data only when the URDF names its "
                    "files by paths relative to the URDF (rewrite the URI to one, e.g. meshes/link.stl)"
                )
            if PurePosixPath(ref).is_absolute() or Path(ref).is_absolute():
                raise BundleError(
                    f"{where}: an absolute path; name the file by a path relative to the URDF, inside {root}"
                )
            target = (urdf_path.parent / ref).resolve()
            rel = _inside(target, root)
            if rel is None:
                raise BundleError(
                    f"{where}: {target} lies outside the robot's folder {root}; move the file into it"
                )
            if not target.is_file():
                raise BundleError(f"{where}: file {target} not found")
            if str(rel) in (BUNDLE_SPEC, str(urdf_rel)):
                raise BundleError(f"{where}: the referenced file would replace the bundle's {rel}")
            files[str(rel)] = target.read_bytes()
    places = {"urdf": (urdf_path, urdf_rel)}
    for field, attr in SPEC_FILES:  # other files the spec itself names (relative to the spec)
        path = getattr(spec, attr, None)
        if path is not None:
            path = Path(path).resolve()
            rel = _inside(path, root)
            places[field] = (path, rel if rel is not None else PurePosixPath(path.name))
    mapping = _spec_mapping(spec_path)
    rewrite = spec_path.suffix.lower() == ".json"
    for field, (path, rel) in places.items():
        if str(rel) == BUNDLE_SPEC or (field != "urdf" and str(rel) in files):
            raise BundleError(
                f"{spec_path}: field {field!r}: {path} would take the place of the bundle's {rel}"
            )
        files[str(rel)] = urdf_bytes if field == "urdf" else path.read_bytes()
        if mapping.get(field) != str(rel):
            mapping[field] = str(rel)
            rewrite = True
    spec_bytes = spec_path.read_bytes()
    if rewrite:
        spec_bytes = yaml.safe_dump(mapping, sort_keys=False, allow_unicode=True).encode()
    files[BUNDLE_SPEC] = spec_bytes
    return dict(sorted(files.items()))


def content_sha(files: Mapping[str, bytes]) -> str:
    """sha256 over the sorted relative paths and the bytes of `files` (path, NUL, size, NUL, bytes each)."""
    h = hashlib.sha256()
    for rel in sorted(files):
        data = files[rel]
        h.update(rel.encode("utf-8") + b"\0" + str(len(data)).encode() + b"\0")
        h.update(data)
    return h.hexdigest()


def file_hashes(files: Mapping[str, bytes]) -> dict[str, str]:
    """Relative path -> sha256 of each file (what a record keeps to name the file that changed)."""
    return {rel: hashlib.sha256(files[rel]).hexdigest() for rel in sorted(files)}


def folder_files(folder: str | os.PathLike) -> dict[str, bytes]:
    """Every regular file under `folder` (relative POSIX path -> bytes)."""
    folder = Path(folder)
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def bundle_sha(folder: str | os.PathLike) -> str:
    """The content hash of a bundle folder as it is on disk."""
    return content_sha(folder_files(folder))


@functools.cache
def builtin_sha(name: str) -> str:
    """The content hash a bundle of the installed built-in robot `name` has."""
    return content_sha(bundle_files(name))


# ---------------------------------------------------------------------------------------------- writing
def write_bundle(robot: Robot | str | os.PathLike, dest_dir: str | os.PathLike) -> str:
    """Write `robot`'s bundle to `dest_dir` (replacing what is there) and return its content hash.

    The folder is written beside `dest_dir` under a temporary name and renamed into place, so `dest_dir` is
    either the old bundle or the whole new one. A folder that already holds exactly this bundle is left as
    it is.
    """
    files = bundle_files(robot)
    sha = content_sha(files)
    dest = Path(dest_dir)
    if dest.is_dir() and folder_files(dest) == files:
        return sha
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / f".{dest.name}.partial-{os.getpid()}"
    old = dest.parent / f".{dest.name}.old-{os.getpid()}"
    for stale in [*dest.parent.glob(f".{dest.name}.partial-*"), *dest.parent.glob(f".{dest.name}.old-*")]:
        shutil.rmtree(stale, ignore_errors=True)  # left by an interrupted write
    try:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            os.chmod(path, 0o644)
        if dest.exists():
            os.replace(dest, old)
        os.replace(tmp, dest)
    finally:
        for leftover in (tmp, old):
            if leftover.exists():
                shutil.rmtree(leftover)
    return sha


def bundle_record(folder: str | os.PathLike, base: str | os.PathLike) -> dict[str, Any]:
    """What a dataset or checkpoint records about the bundle `folder`: its path relative to `base`, its
    content hash and each file's hash."""
    files = folder_files(folder)
    return {
        "bundle": Path(folder).relative_to(base).as_posix(),
        "sha256": content_sha(files),
        "files": file_hashes(files),
    }


# ---------------------------------------------------------------------------------------------- reading
def _changes(have: Mapping[str, bytes], want: Mapping[str, str]) -> str:
    now = file_hashes(have)
    changed = [f for f in want if f in now and now[f] != want[f]]
    missing = [f for f in want if f not in now]
    added = [f for f in now if f not in want]
    parts = [
        f"{what} {', '.join(names)}"
        for what, names in (("changed:", changed), ("missing:", missing), ("added:", added))
        if names
    ]
    return "; " + "; ".join(parts) if parts else ""


def check_bundle(
    folder: str | os.PathLike,
    expected_sha: str | None = None,
    expected_files: Mapping[str, str] | None = None,
) -> str:
    """The content hash of a bundle folder, refused (`BundleError`) where it is not `expected_sha`."""
    folder = Path(folder)
    if not (folder / BUNDLE_SPEC).is_file():
        raise BundleError(f"{folder}: not a robot bundle ({BUNDLE_SPEC} not found in it)")
    files = folder_files(folder)
    sha = content_sha(files)
    if expected_sha is not None and sha != expected_sha:
        detail = _changes(files, expected_files) if expected_files else ""
        raise BundleError(
            f"{folder}: the robot bundle was changed after it was written: its sha256 is {sha}, the record "
            f"says {expected_sha}{detail}; restore the folder from the original"
        )
    return sha


def load_bundle(
    folder: str | os.PathLike,
    expected_sha: str | None = None,
    expected_files: Mapping[str, str] | None = None,
) -> Robot:
    """The robot of a bundle folder. With `expected_sha` a folder whose content hash differs is refused,
    naming the folder, both hashes and (given the recorded `expected_files` hashes) the files that differ."""
    folder = Path(folder)
    check_bundle(folder, expected_sha, expected_files)
    robot = load_robot(folder)
    if _inside(Path(robot.urdf_path).resolve(), folder.resolve()) is None:
        raise BundleError(
            f"{folder / BUNDLE_SPEC}: field 'urdf' points outside the bundle ({robot.urdf_path})"
        )
    return robot


def check_same_copy(robot: Robot, record: Mapping[str, Any], folder: str | os.PathLike, where: str) -> str:
    """Refuse (`BundleError`) a `robot` whose bundle is not the recorded copy `folder` (its record: sha256,
    files): names and actions can agree while the kinematics, limits or meshes differ. The message names
    both: the copy and its record, and the robot's spec file, with both hashes and the files that differ.
    Returns the robot's content hash."""
    try:
        files = bundle_files(robot)
    except BundleError as e:
        raise BundleError(
            f"{where}: cannot compare robot {robot.name!r} with its recorded copy: {e}"
        ) from None
    sha = content_sha(files)
    want = record.get("sha256")
    if want and sha != want:
        detail = _changes(files, record["files"]) if record.get("files") else ""
        raise BundleError(
            f"{where}: recorded with another version of robot {robot.name!r}: the copy {folder} has sha256 "
            f"{want}, the robot given ({robot.spec.path}) {sha}{detail}; use the recorded copy (pass no "
            f"robot, or load_robot({str(folder)!r})) or the spec it was made from"
        )
    return sha


def recorded_robot(name: str, record: Mapping[str, Any] | None, base: str | os.PathLike, where: str) -> Robot:
    """The robot a dataset or a checkpoint was made for: the one function every "robot of this folder" goes
    through (`dirigent.data.meta.dataset_robot`, `dirigent.models.checkpoint.check_robot`).

    name: the robot's name (info.json `robot_type`, config.json `robot.name`); record: the recorded bundle
    ({"bundle": path relative to `base`, "sha256", "files"}) or None; where: the file that holds the record
    (for messages). With a copy, the copy is loaded and checked against the record; a copy of a built-in robot
    that differs from the installed one is still used (the data were made with it), with a
    `RobotCopyWarning`. Without a copy only a built-in name resolves (every folder written before robots
    travelled with their data).
    """
    rel = (record or {}).get("bundle")
    if rel:
        folder = Path(base) / rel
        if not folder.is_dir():
            raise BundleError(f"{where}: the copy of robot {name!r} it records ({folder}) is missing")
        robot = load_bundle(folder, record.get("sha256"), record.get("files"))
        if robot.name != name:
            raise BundleError(
                f"{where}: records robot {name!r}, but its copy {folder} is robot {robot.name!r}"
            )
        sha = record.get("sha256")
        if name in BUILTIN and sha and sha != builtin_sha(name):
            warnings.warn(
                f"{where}: its copy of the built-in robot {name!r} ({folder}, sha256 {sha[:12]}) differs "
                f"from the installed one (sha256 {builtin_sha(name)[:12]}); using the copy, which this data "
                "was made with",
                RobotCopyWarning,
                stacklevel=2,
            )
        return robot
    if name in BUILTIN:
        return load_robot(name)
    raise BundleError(
        f"{where}: robot {name!r} is not built in ({', '.join(BUILTIN)}) and no copy of it travels with this "
        "folder (written before robots travelled with their data); load its spec with load_robot(PATH) and "
        "pass the robot explicitly"
    )


__all__ = [
    "BUNDLE_SPEC",
    "BundleError",
    "RobotCopyWarning",
    "bundle_files",
    "bundle_record",
    "bundle_sha",
    "builtin_sha",
    "check_bundle",
    "check_same_copy",
    "content_sha",
    "file_hashes",
    "folder_files",
    "load_bundle",
    "recorded_robot",
    "write_bundle",
]
