"""Stream synchronisation, the importer and `dirigent data import`."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from data_helpers import random_actions, smooth_frames
from PIL import Image

from dirigent.cli import main
from dirigent.data import DatasetError, DatasetWriter, import_recording, load_meta, synchronize


def test_synchronize_pinned():
    jt = np.array([0.0, 0.1, 0.2, 0.4])
    jv = np.array([[0.0, 10.0], [1.0, 10.0], [2.0, 20.0], [4.0, 0.0]])
    ft = np.array([-0.01, 0.05, 0.15, 0.3, 0.43, 0.6])
    r = synchronize(ft, jt, jv, tolerance=0.05)
    np.testing.assert_array_equal(r.kept, [0, 1, 2, 4])
    np.testing.assert_array_equal(r.dropped, [3, 5])
    np.testing.assert_allclose(r.values, [[0.0, 10.0], [0.5, 10.0], [1.5, 15.0], [4.0, 0.0]])
    np.testing.assert_allclose(r.distance, [0.01, 0.05, 0.05, 0.1, 0.03, 0.2], atol=1e-12)
    assert r.n_kept == 4 and r.n_dropped == 2 and r.duplicates == 0


def test_synchronize_duplicates_are_averaged():
    jt = np.array([0.0, 0.1, 0.1, 0.2])
    jv = np.array([[0.0], [1.0], [3.0], [2.0]])
    r = synchronize(np.array([0.05, 0.1, 0.15]), jt, jv, tolerance=0.1)
    assert r.duplicates == 1
    np.testing.assert_allclose(r.values[:, 0], [1.0, 2.0, 2.0])


def test_synchronize_errors():
    with pytest.raises(DatasetError, match=r"log.csv: row 4: joint timestamp 0.1 goes backwards"):
        synchronize(
            np.zeros(1), np.array([0.0, 0.2, 0.1]), np.zeros((3, 1)), 0.05, source="log.csv", row_base=2
        )
    with pytest.raises(DatasetError, match="row 1: joint value is not finite"):
        synchronize(np.zeros(1), np.array([0.0, 0.2]), np.array([[0.0], [np.nan]]), 0.05)
    with pytest.raises(DatasetError, match="no joint samples"):
        synchronize(np.zeros(1), np.zeros(0), np.zeros((0, 2)), 0.05)


def _recording(robot, rng, n_frames=6, rate=30.0, fps=10.0):
    """Frames at `fps`, a joint log at `rate` whose values are linear in time (so interpolation is exact)."""
    ft = 5.0 + np.arange(n_frames) / fps
    jt = 5.0 + np.arange(int(n_frames / fps * rate) + 1) / rate
    a0, a1 = random_actions(robot, rng, 2).astype(np.float64) * 0.5
    jv = a0 + (jt[:, None] - 5.0) * (a1 - a0)
    return smooth_frames(rng, n_frames), ft, jt, jv, a0, a1


def test_import_recording_reorders_and_interpolates(tmp_path, robot):
    rng = np.random.default_rng(0)
    frames, ft, jt, jv, a0, a1 = _recording(robot, rng)
    names = list(robot.action_names)
    perm = rng.permutation(len(names))
    w = DatasetWriter(tmp_path / "ds", robot, fps=10)
    kp = rng.random((len(ft), 51))
    report = import_recording(
        w,
        iter(frames),
        ft,
        jt,
        jv[:, perm],
        [names[i] for i in perm],
        "p1",
        "rec1",
        "diri",
        0.02,
        extra={"observation.human_keypoints": kp},
    )
    assert report.episode_index == 0 and report.frames_kept == 6 and report.frames_dropped == 0
    assert import_recording(w, frames, ft, jt, jv, names, "p1", "rec1", "diri", 0.02).skipped_existing
    w.finalize()
    actions = load_meta(tmp_path / "ds").read_column("action")
    expected = a0 + (ft[:, None] - 5.0) * (a1 - a0)
    np.testing.assert_allclose(actions, expected, atol=1e-6)
    np.testing.assert_allclose(
        load_meta(tmp_path / "ds").read_column("observation.human_keypoints"), kp, atol=1e-7
    )


def test_import_recording_bad_input(tmp_path, robot):
    rng = np.random.default_rng(1)
    frames, ft, jt, jv, *_ = _recording(robot, rng)
    names = list(robot.action_names)
    w = DatasetWriter(tmp_path / "ds", robot, fps=10)
    bad_names = ["shoulder_x"] + names[1:-1]
    with pytest.raises(DatasetError, match=r"unknown joint name\(s\) \['shoulder_x'\]; missing joint\(s\) "):
        import_recording(w, frames, ft, jt, jv[:, :-1], bad_names, "p1", "r", "diri", 0.05)
    nan = jv.copy()
    nan[3, 2] = np.nan
    with pytest.raises(DatasetError, match=rf"row 3: joint '{names[2]}' is nan"):
        import_recording(w, frames, ft, jt, nan, names, "p1", "r", "diri", 0.05)
    back = jt.copy()
    back[4] = back[1]
    with pytest.raises(DatasetError, match="row 4: timestamp .* goes backwards"):
        import_recording(w, frames, ft, back, jv, names, "p1", "r", "diri", 0.05)
    with pytest.raises(DatasetError, match="no frame left after synchronisation"):
        import_recording(w, frames, ft + 100, jt, jv, names, "p1", "r", "diri", 0.05)
    assert w.num_episodes == 0
    # skip_bad: the bad joint rows are skipped and counted, nothing silently
    both = nan.copy()
    report = import_recording(w, frames, ft, back, both, names, "p1", "r", "diri", 0.05, skip_bad=True)
    assert report.joint_rows_bad == 2 and report.frames_kept == 6
    assert load_episode_report(w)["joint_rows_bad"] == 2


def load_episode_report(w):
    import json

    return json.loads(w.episodes[-1]["report"])


def _write_csv(path, header, rows):
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        wr.writerows(rows)


def _folder(tmp_path, robot, name, csv_index=True, n=6):
    rng = np.random.default_rng(len(name))
    frames, ft, jt, jv, *_ = _recording(robot, rng, n_frames=n)
    d = tmp_path / name
    d.mkdir()
    rows = []
    for i, (f, t) in enumerate(zip(frames, ft, strict=True)):
        fname = f"img_{i:03d}.png" if csv_index else f"{t:.6f}.png"
        Image.fromarray(f).save(d / fname)
        rows.append([fname, f"{t:.6f}"])
    if csv_index:
        _write_csv(d / "frames.csv", ["file", "timestamp"], rows)
    names = list(robot.action_names)[::-1]  # columns in another order than the robot's
    joints = tmp_path / f"{name}_joints.csv"
    _write_csv(joints, ["timestamp", *names], [[f"{t:.6f}", *v[::-1]] for t, v in zip(jt, jv, strict=True)])
    return d, joints, jv


def test_import_cli_end_to_end(tmp_path, robot, capsys):
    out = tmp_path / "ds"
    d1, j1, _ = _folder(tmp_path, robot, "rec_a")
    d2, j2, _ = _folder(tmp_path, robot, "rec_b", csv_index=False)
    base = ["data", "import", "--out", str(out), "--robot", "nicol", "--task", "diri", "--tolerance", "0.02"]
    assert main([*base, "--frames", str(d1), "--joints", str(j1), "--participant", "p1"]) == 0
    text = capsys.readouterr().out
    assert "recording 'rec_a' -> episode 0" in text and "6 read, 6 kept, 0 dropped" in text
    assert main([*base, "--frames", str(d2), "--joints", str(j2), "--participant", "p2"]) == 0
    assert main([*base, "--frames", str(d2), "--joints", str(j2), "--participant", "p2"]) == 0
    assert "already in the dataset, skipped" in capsys.readouterr().out
    meta = load_meta(out)
    assert [e["recording"] for e in meta.episodes] == ["rec_a", "rec_b"] and meta.n_frames == 12
    assert meta.fps == 10.0
    assert len(meta.episode_images(1)) == 6 and not (out / "images").exists()
    assert main(["data", "check", str(out)]) == 0


def test_import_cli_bad_rows(tmp_path, robot, capsys):
    out = tmp_path / "ds"
    d, joints, _ = _folder(tmp_path, robot, "rec_c")
    lines = joints.read_text().splitlines()
    fields = lines[3].split(",")
    fields[1] = "oops"  # line 4: a non-number in the first joint column (the robot's last joint)
    lines[3] = ",".join(fields)
    joints.write_text("\n".join(lines) + "\n")
    (d / "img_002.png").write_bytes(b"garbage")
    args = [
        "data",
        "import",
        "--frames",
        str(d),
        "--joints",
        str(joints),
        "--out",
        str(out),
        "--participant",
        "p1",
    ]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert f"{joints}: row 4: joint '{robot.action_names[-1]}' is nan" in err
    assert main([*args, "--skip-bad"]) == 0
    text = capsys.readouterr().out
    assert "1 bad skipped" in text and "5 kept, 1 dropped" in text and "img_002.png" in text
    assert load_meta(out).n_frames == 5


def test_import_cli_missing_inputs(tmp_path, capsys):
    args = ["data", "import", "--frames", str(tmp_path / "none"), "--joints", str(tmp_path / "j.csv")]
    assert main([*args, "--out", str(tmp_path / "ds"), "--participant", "p1"]) == 1
    assert "frames folder not found" in capsys.readouterr().err


def test_import_cli_bad_frames(tmp_path, robot, capsys):
    out = tmp_path / "ds"
    d, joints, _ = _folder(tmp_path, robot, "rec_d", csv_index=False, n=4)
    first = sorted(d.iterdir())[1]
    first.write_bytes(b"not an image")
    (d / "frame_x.png").write_bytes(b"")  # not a timestamp name and no frames.csv
    args = [
        "data",
        "import",
        "--frames",
        str(d),
        "--joints",
        str(joints),
        "--out",
        str(out),
        "--participant",
        "p1",
    ]
    assert main(args) == 1
    assert f"{d / 'frame_x.png'}: file name is not a timestamp" in capsys.readouterr().err
    (d / "frame_x.png").unlink()
    assert main(args) == 1
    assert f"cannot read image {first}" in capsys.readouterr().err
    assert not (out / "meta/episodes").exists()  # nothing was committed
    assert main([*args, "--skip-bad"]) == 0
    assert (
        "4 read, 3 kept, 1 dropped (0 without a joint sample within tolerance, 1 bad)"
        in capsys.readouterr().out
    )
