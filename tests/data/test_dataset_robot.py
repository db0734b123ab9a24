"""A dataset carries its robot (meta/robot/, hash in meta/dirigent.json) and keeps info.json to lerobot's own
fields; datasets written before either still read, check and upgrade."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pytest
import yaml
from data_helpers import write_dataset

from dirigent.cli import main
from dirigent.data import DatasetError, DatasetWriter, DiriDataset, check_dataset, dataset_robot, load_meta
from dirigent.data import format as fmt
from dirigent.robots import load_robot
from dirigent.robots.bundle import RobotCopyWarning, builtin_sha, bundle_record

SHORT = [("p1", "p1_run1", "diri", 3), ("p2", "p2_run1", "wave", 2)]


def make_legacy(root: Path) -> None:
    """What the writer before meta/dirigent.json wrote: every field in info.json, no copy of the robot."""
    info = json.loads((root / fmt.INFO_PATH).read_text())
    own = json.loads((root / fmt.DIRIGENT_PATH).read_text())
    own.pop("robot")
    (root / fmt.INFO_PATH).write_text(json.dumps({**info, **own}, indent=2, sort_keys=True))
    (root / fmt.DIRIGENT_PATH).unlink()
    shutil.rmtree(root / fmt.ROBOT_PATH)


def test_spec_robot_dataset_loads_its_robot_after_the_spec_is_gone(spec_robot, tmp_path):
    spec = spec_robot(mesh=True)
    robot = load_robot(spec)
    root = tmp_path / "ds"
    write_dataset(root, robot, episodes=SHORT, keypoints=False)
    shutil.rmtree(spec.parent)  # another machine: the spec file and its URDF are not there
    copy = dataset_robot(root)
    assert copy.name == "mini_nico" and copy.action_names == robot.action_names
    assert Path(copy.urdf_path).is_relative_to(root / fmt.ROBOT_PATH)
    assert (root / fmt.ROBOT_PATH / "meshes" / "torso.stl").is_file()
    meta = load_meta(root)
    assert meta.robot == "mini_nico" and meta.robot_record["bundle"] == fmt.ROBOT_PATH
    assert dataset_robot(meta).action_names == robot.action_names
    report = check_dataset(root)
    assert report.ok and report.limits is not None, report.summary()
    # appending with the dataset's own robot keeps the copy (the same bytes, the same hash)
    sha = meta.robot_record["sha256"]
    with DatasetWriter(root, copy, fps=10) as w:
        assert w.robot_record["sha256"] == sha
    assert load_meta(root).robot_record["sha256"] == sha


def test_info_json_holds_lerobots_fields_only(dataset):
    root, _ = dataset
    info = json.loads((root / fmt.INFO_PATH).read_text())
    assert set(info) <= set(fmt.LEROBOT_INFO_FIELDS), sorted(set(info) - set(fmt.LEROBOT_INFO_FIELDS))
    own = json.loads((root / fmt.DIRIGENT_PATH).read_text())
    assert set(own) == {"camera", "image_key", "image_storage", "total_participants", "robot"}
    assert own["robot"]["sha256"] == builtin_sha("nicol")  # the built-in robot is copied too
    installed = Path(load_robot("nicol").urdf_path).read_bytes()
    assert (root / fmt.ROBOT_PATH / "nicol.urdf").read_bytes() == installed
    merged = fmt.read_info(root)
    assert merged["camera"] == "left_eye" and merged["image_key"] == "observation.images.left_eye"
    # a lerobot tool that rewrites info.json (dropping what it does not know) loses nothing of ours
    (root / fmt.INFO_PATH).write_text(json.dumps(info))
    assert load_meta(root).camera == "left_eye" and check_dataset(root).ok


def test_legacy_dataset_reads_checks_and_upgrades(dataset, capsys):
    root, written = dataset
    make_legacy(root)
    meta = load_meta(root)
    assert meta.camera == "left_eye" and meta.robot_record is None and meta.n_frames == 19
    assert dataset_robot(meta).urdf_path == load_robot("nicol").urdf_path  # the built-in, as before
    assert DiriDataset(root, image_size=8)[0]["image"].shape == (3, 8, 8)
    report = check_dataset(root)
    assert report.ok, report.summary()
    assert any("dirigent data upgrade" in n and "total_participants" in n for n in report.notes)
    assert main(["data", "upgrade", str(root)]) == 0
    assert "moved to meta/dirigent.json" in capsys.readouterr().out
    info = json.loads((root / fmt.INFO_PATH).read_text())
    assert set(info) <= set(fmt.LEROBOT_INFO_FIELDS)
    own = json.loads((root / fmt.DIRIGENT_PATH).read_text())
    assert own["camera"] == "left_eye" and own["total_participants"] == 3 and "robot" not in own
    assert not (root / fmt.ROBOT_PATH).exists()  # an upgrade does not guess which robot version recorded it
    after = check_dataset(root)
    assert after.ok and not any("upgrade" in n for n in after.notes), after.summary()
    assert load_meta(root).episode_images(1) == meta.episode_images(1)
    assert main(["data", "upgrade", str(root)]) == 0
    assert "already in the current layout" in capsys.readouterr().out


def test_writer_appends_to_a_legacy_dataset_and_refuses_another_robot_version(dataset, robot, tmp_path):
    root, _ = dataset
    make_legacy(root)
    write_dataset(root, robot, episodes=[("p3", "p3_run1", "diri", 2)], keypoints=True)
    assert load_meta(root).robot_record["sha256"] == builtin_sha("nicol")  # now with its copy
    assert set(json.loads((root / fmt.INFO_PATH).read_text())) <= set(fmt.LEROBOT_INFO_FIELDS)
    # another version of nicol (a spec of the same name, another URDF) may not append to it
    other = tmp_path / "other"
    other.mkdir()
    urdf = Path(robot.urdf_path).read_text().replace("<robot ", "<!-- changed -->\n<robot ", 1)
    (other / "nicol.urdf").write_text(urdf)
    shutil.copy(robot.spec.path, other / "nicol.yaml")
    with pytest.raises(DatasetError, match=r"dirigent.json: the dataset's copy of robot 'nicol' .* another"):
        DatasetWriter(root, load_robot(other / "nicol.yaml"), fps=10)


def test_changed_copy_is_a_problem_another_version_a_note(dataset):
    root, _ = dataset
    urdf = root / fmt.ROBOT_PATH / "nicol.urdf"
    urdf.write_text(urdf.read_text() + "<!-- edited -->\n")
    with pytest.raises(DatasetError, match=r"meta/robot: the robot bundle was changed .*changed: nicol.urdf"):
        dataset_robot(root)
    report = check_dataset(root)
    assert not report.ok and "changed: nicol.urdf" in report.problems[0]
    # recorded so (a dataset of an older nicol): used, with a warning; `data check` says so and passes
    own = json.loads((root / fmt.DIRIGENT_PATH).read_text())
    own["robot"] = bundle_record(root / fmt.ROBOT_PATH, root)
    (root / fmt.DIRIGENT_PATH).write_text(json.dumps(own))
    with pytest.warns(RobotCopyWarning, match="differs from the installed one"):
        assert dataset_robot(root).urdf_path == urdf.resolve()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = check_dataset(root)
    assert report.ok and any("differs from the installed one" in n for n in report.notes), report.summary()


def test_robot_that_cannot_travel_is_refused_by_the_writer(spec_robot, tmp_path):
    spec = spec_robot(mesh=True)
    urdf = spec.parent / "mini_nico.urdf"
    urdf.write_text(urdf.read_text().replace("meshes/torso.stl", "package://mini/meshes/torso.stl"))
    with pytest.raises(DatasetError, match=r"mini_nico.urdf: <mesh filename='package://mini/.*:// URI"):
        DatasetWriter(tmp_path / "ds", load_robot(spec), fps=10)


def test_upgrade_with_robot_adds_the_copy_a_dataset_was_recorded_without(spec_robot, tmp_path, capsys):
    """`dirigent data upgrade DIR --robot SPEC`: a spec robot's dataset from before robots travelled gains its
    copy (then works without the spec); a robot of another name, other actions or another version is
    refused and nothing is written."""
    spec = spec_robot(mesh=True)
    root = tmp_path / "ds"
    write_dataset(root, load_robot(spec), episodes=SHORT, keypoints=False)
    make_legacy(root)
    with pytest.raises(DatasetError, match="not built in"):
        dataset_robot(root)
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file() and p.name != ".writer.lock"}

    other = spec_robot(tmp_path / "other", name="other_nico")
    reordered = tmp_path / "reordered"
    shutil.copytree(spec.parent, reordered)
    text = yaml.safe_load((reordered / "mini_nico.yaml").read_text())
    text["actions"] = text["actions"][::-1]
    (reordered / "mini_nico.yaml").write_text(yaml.safe_dump(text, sort_keys=False))
    for bad, says in (
        (other, "recorded for robot 'mini_nico', not 'other_nico'"),
        (reordered / "mini_nico.yaml", "action 0 is 'r_shoulder_z' in the dataset, 'r_wrist_x' in the robot"),
    ):
        assert main(["data", "upgrade", str(root), "--robot", str(bad)]) == 1
        assert says in capsys.readouterr().err
    assert main(["data", "upgrade", str(root)]) == 0  # the layout alone, as before: no copy
    capsys.readouterr()
    assert not (root / fmt.ROBOT_PATH).exists()

    assert main(["data", "upgrade", str(root), "--robot", str(spec)]) == 0
    assert "robot copy meta/robot/ (mini_nico" in capsys.readouterr().out
    own = json.loads((root / fmt.DIRIGENT_PATH).read_text())
    assert own["robot"] == bundle_record(root / fmt.ROBOT_PATH, root)
    assert (root / fmt.ROBOT_PATH / "meshes" / "torso.stl").is_file()
    changed = [p for p, b in before.items() if p.exists() and p.read_bytes() != b]
    assert {p.relative_to(root).as_posix() for p in changed} <= {fmt.INFO_PATH, fmt.DIRIGENT_PATH}
    assert not list((root / "meta").glob(".robot.*"))  # no temporary folder left
    assert main(["data", "upgrade", str(root), "--robot", str(spec)]) == 0  # the same copy: nothing to do
    assert "already in the current layout" in capsys.readouterr().out

    urdf = spec.parent / "mini_nico.urdf"  # another version of the robot under the same names
    urdf.write_text(urdf.read_text().replace('lower="-0.8"', 'lower="-0.7"', 1))
    assert main(["data", "upgrade", str(root), "--robot", str(spec)]) == 1
    err = capsys.readouterr().err
    assert "another version of robot 'mini_nico'" in err and "changed: mini_nico.urdf" in err
    assert json.loads((root / fmt.DIRIGENT_PATH).read_text())["robot"] == own["robot"]

    shutil.rmtree(spec.parent)  # another machine: the spec is gone, the dataset has its copy
    copy = dataset_robot(root)
    assert copy.name == "mini_nico" and Path(copy.urdf_path).is_relative_to(root / fmt.ROBOT_PATH)
    report = check_dataset(root)
    assert report.ok, report.summary()
