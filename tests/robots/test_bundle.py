"""Robot bundles (dirigent.robots.bundle): a robot's spec, URDF and referenced files copied into a folder with
a content hash that is the same on every machine; a changed copy is refused, naming the folder, both hashes
and the file; a URDF naming files by package:// URIs or outside its folder cannot be bundled."""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings

import pytest
import torch
import yaml

from dirigent.robots import load_robot
from dirigent.robots.bundle import (
    BUNDLE_SPEC,
    BundleError,
    RobotCopyWarning,
    builtin_sha,
    bundle_files,
    bundle_record,
    bundle_sha,
    content_sha,
    load_bundle,
    recorded_robot,
    write_bundle,
)
from dirigent.robots.robot import ASSETS


def test_content_hash_is_the_documented_formula():
    files = {"b/m.stl": b"xy", "a.urdf": b"<robot/>"}
    want = hashlib.sha256(b"a.urdf\x008\x00<robot/>" + b"b/m.stl\x002\x00xy").hexdigest()
    assert content_sha(files) == want == content_sha(dict(reversed(files.items())))
    assert content_sha({"a": b"bc"}) != content_sha({"ab": b"c"})  # the path and bytes do not run together


def test_bundle_of_a_spec_robot_travels(spec_robot, tmp_path):
    spec = spec_robot(mesh=True)
    robot = load_robot(spec)
    sha = write_bundle(robot, tmp_path / "a" / "robot")
    names = sorted(p.relative_to(tmp_path / "a" / "robot").as_posix() for p in (tmp_path / "a").rglob("*.*"))
    assert {"robot.yaml", "mini_nico.urdf", "meshes/torso.stl"} <= set(names)
    assert sha == bundle_sha(tmp_path / "a" / "robot") == content_sha(bundle_files(robot))
    # a copy elsewhere, later, has the same hash (paths are relative, nothing of the machine goes in)
    assert write_bundle(spec, tmp_path / "b") == sha
    shutil.rmtree(spec.parent)  # the original is gone: the bundle alone is the robot
    copy = load_bundle(tmp_path / "a" / "robot", expected_sha=sha)
    same = load_robot(tmp_path / "b")  # a bundle folder is a robot path too
    assert copy.name == same.name == "mini_nico" and copy.action_names == robot.action_names
    q = robot.sample(16, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(copy.forward_kinematics(q).position, robot.forward_kinematics(q).position)
    assert (tmp_path / "a" / "robot" / "meshes" / "torso.stl").read_bytes().startswith(b"solid")
    # writing the copy of a copy changes no byte (the spec is copied as it is: it already points inside)
    assert write_bundle(copy, tmp_path / "c") == sha
    first = (tmp_path / "a" / "robot" / BUNDLE_SPEC).read_bytes()
    assert (tmp_path / "c" / BUNDLE_SPEC).read_bytes() == first


def test_spec_with_absolute_urdf_or_json_is_rewritten_to_point_inside(tmp_path):
    spec = yaml.safe_load((ASSETS / "nico.yaml").read_text())
    spec.update(name="elsewhere", urdf=str(ASSETS / "nico.urdf"))
    spec.pop("collision", None)
    path = tmp_path / "elsewhere.json"
    path.write_text(json.dumps(spec))
    write_bundle(load_robot(path), tmp_path / "bundle")
    written = yaml.safe_load((tmp_path / "bundle" / BUNDLE_SPEC).read_text())
    assert written["urdf"] == "nico.urdf" and written["name"] == "elsewhere"
    assert load_robot(tmp_path / "bundle").urdf_path == (tmp_path / "bundle" / "nico.urdf").resolve()


def test_changed_copy_is_refused_naming_folder_hashes_and_file(spec_robot, tmp_path):
    dest = tmp_path / "robot"
    sha = write_bundle(load_robot(spec_robot(mesh=True)), dest)
    record = bundle_record(dest, tmp_path)
    urdf = dest / "mini_nico.urdf"
    urdf.write_text(urdf.read_text().replace('upper="', 'upper="1', 1))  # a wider joint limit
    with pytest.raises(BundleError) as e:
        load_bundle(dest, sha, record["files"])
    msg = str(e.value)
    assert str(dest) in msg and sha in msg and bundle_sha(dest) in msg and "changed: mini_nico.urdf" in msg
    (dest / "meshes" / "torso.stl").unlink()
    with pytest.raises(BundleError, match=r"missing: meshes/torso\.stl"):
        recorded_robot("mini_nico", record, tmp_path, "somewhere/config.json")
    load_robot(dest)  # without a record nothing is checked (a folder someone edits on purpose)


@pytest.mark.parametrize(
    "ref, message",
    [
        ("package://mini_nico/meshes/torso.stl", r"a package:// URI"),
        ("../outside.stl", r"lies outside the robot's folder"),
        ("/abs/torso.stl", r"an absolute path"),
        ("meshes/absent.stl", r"file .*absent\.stl not found"),
    ],
)
def test_urdf_references_that_cannot_travel(spec_robot, tmp_path, ref, message):
    spec = spec_robot(mesh=True)
    urdf = spec.parent / "mini_nico.urdf"
    urdf.write_text(urdf.read_text().replace('filename="meshes/torso.stl"', f'filename="{ref}"'))
    (spec.parent.parent / "outside.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(BundleError, match=message) as e:
        write_bundle(load_robot(spec), tmp_path / "bundle")
    assert str(urdf) in str(e.value) and f"filename={ref!r}" in str(e.value)  # the file and the attribute
    assert not (tmp_path / "bundle").exists()


def test_recorded_robot_resolves_copies_and_builtin_names(tmp_path):
    # no copy: a built-in name, as every folder written before bundles
    assert recorded_robot("nicol", {"name": "nicol"}, tmp_path, "x").urdf_path == ASSETS / "nicol.urdf"
    with pytest.raises(BundleError, match=r"x: robot 'pepper' is not built in .* no copy"):
        recorded_robot("pepper", None, tmp_path, "x")
    # a copy of a built-in robot that matches the installed one: used, silently
    sha = write_bundle("nico", tmp_path / "robot")
    assert sha == builtin_sha("nico")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = recorded_robot("nico", bundle_record(tmp_path / "robot", tmp_path), tmp_path, "x")
    assert robot.urdf_path == (tmp_path / "robot" / "nico.urdf").resolve()
    # a copy of another version of the built-in: still used (the data were made with it), with a warning
    urdf = tmp_path / "robot" / "nico.urdf"
    urdf.write_text(urdf.read_text() + "<!-- an older nico -->\n")
    with pytest.warns(RobotCopyWarning, match=r"x: its copy of the built-in robot 'nico' .* differs"):
        robot = recorded_robot("nico", bundle_record(tmp_path / "robot", tmp_path), tmp_path, "x")
    assert robot.urdf_path == urdf.resolve()
    with pytest.raises(BundleError, match=r"records robot 'nicol', but its copy .* is robot 'nico'"):
        recorded_robot("nicol", bundle_record(tmp_path / "robot", tmp_path), tmp_path, "x")
    with pytest.raises(BundleError, match=r"the copy of robot 'nico' it records .* is missing"):
        recorded_robot("nico", {"bundle": "gone", "sha256": sha}, tmp_path, "x")


def test_a_folder_without_spec_is_no_robot(tmp_path):
    with pytest.raises(ValueError, match="not a robot bundle"):
        load_robot(tmp_path)
    with pytest.raises(BundleError, match="not a robot bundle"):
        load_bundle(tmp_path)
