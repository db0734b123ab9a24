"""`dirigent study` at a tiny budget: rows trained, evaluated, tabulated beside Table 1, resumed."""

from __future__ import annotations

import importlib.util
import json
import shlex
from pathlib import Path

import pytest

from dirigent.cli import main
from dirigent.study import ROWS, select_rows

_spec = importlib.util.spec_from_file_location(
    "tinyrun_for_study", Path(__file__).resolve().parent / "training" / "tinyrun.py"
)
tinyrun = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tinyrun)


def test_row_selection():
    rows, skipped = select_rows("steps50,pose2d_oracle", {"action"})
    assert [r.key for r in rows] == ["fold", "steps50"]  # steps50 re-evaluates the fold row's run
    assert skipped == [("pose2d_oracle", "the dataset has no observation.human_keypoints")]
    _, skipped = select_rows("pose2d", {"action"})
    assert skipped == [("pose2d", "the dataset has no observation.human_keypoints_detected")]
    rows, _ = select_rows(
        "all",
        {
            "observation.human_keypoints",
            "observation.human_keypoints_depth",
            "observation.human_keypoints_detected",
            "observation.human_keypoints_detected_3d",
        },
    )
    assert [r.key for r in rows] == [r.key for r in ROWS]
    with pytest.raises(ValueError, match="unknown study rows"):
        select_rows("fold,nope", set())
    # EMIL data: all = the EMIL rows; cross_task names the cross-task row; DIRI rows are skipped with a reason
    rows, skipped = select_rows("all", {"action"}, emil=True)
    assert [r.key for r in rows] == ["emil_random", "emil_tasks"]
    rows, skipped = select_rows("cross_task,fold", {"action"}, emil=True)
    assert [r.key for r in rows] == ["emil_tasks"] and skipped[0][0] == "fold"
    rows, skipped = select_rows("emil_random", {"action"}, emil=False)
    assert rows == [] and "EMIL row" in skipped[0][1]


def test_study_trains_evaluates_tabulates_and_resumes(tmp_path, capsys):
    data = tinyrun.write_learnable_dataset(tmp_path / "ds")
    out = tmp_path / "study"
    baseline = [a for a in tinyrun.BASELINE_TINY if a not in ("--model-kind", "baseline")]
    argv = [
        "study", "--data", str(data), "--out", str(out), "--minutes", "0", "--max-steps", "2",
        "--rows", "random,no_cartesian_loss,steps50,horopose,pose2d_oracle", "--max-eval-frames", "8",
        "--train-args", shlex.join(tinyrun.TINY), "--baseline-args", shlex.join(baseline),
    ]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "study.json").read_text())
    assert sorted(result["rows"]) == ["fold", "horopose", "no_cartesian_loss", "random", "steps50"]
    assert result["info"]["skipped"] == [["pose2d_oracle", "the dataset has no observation.human_keypoints"]]
    assert result["info"]["fold_participant"] == "p2"
    for row in result["rows"].values():
        assert row["joint_mse"] > 0 and set(row["axis_error_m"]) == {"x", "y", "z"}
    assert result["rows"]["random"]["split"] == "random" and result["rows"]["fold"]["split"] == "fold=1"
    # The 50-step row evaluates the fold run again: same frames, other numbers.
    assert result["rows"]["steps50"]["n_frames"] == result["rows"]["fold"]["n_frames"]
    assert result["rows"]["steps50"]["joint_mse"] != result["rows"]["fold"]["joint_mse"]
    runs = sorted(p.name for p in (out / "runs").iterdir())
    trained = ["fold", "horopose", "no_cartesian_loss", "random"]
    assert runs == sorted(trained + [f"{k}-seed1" for k in trained])  # two seeds by default
    for key in trained:  # equal work: every run trained the same steps, each seed its own seed
        row = result["rows"][key]
        assert row["seeds"] == 2 and [r["steps"] for r in row["per_seed"]] == [2, 2]
        assert row["sd"]["joint_mse"] >= 0
    seeds = [
        json.loads((out / "runs" / r / "train_config.json").read_text())["seed"]
        for r in ("fold", "fold-seed1")
    ]
    assert seeds == [0, 1]
    cfg = json.loads((out / "runs" / "no_cartesian_loss" / "train_config.json").read_text())
    assert cfg["model"]["w_cartesian"] == 0.0
    md = (out / "study.md").read_text()
    assert "| steps50 | DIRI fold 10 + 50 iterative denoising steps |" in md and "0.009" in md
    assert " ± " in md and "### Work per row" in md and "### The paper's claims" in md
    assert "The unseen person is harder than the random split | random vs fold" in md
    assert "its x column as our z" in md
    # the paper's fold 10 (printed x 0.043, z 0.041) in our axes: x is depth, z up
    fold_line = next(line for line in md.splitlines() if line.startswith("| fold | DIRI fold 10 |"))
    assert fold_line.endswith("| 0.01 | 0.111 | 0.041 | 0.06 | 0.043 |")
    assert "<table>" in (out / "study.html").read_text()
    assert "Wall time of the whole study:" in md and result["info"]["wall_minutes_total"] > 0
    assert all(r["wall_seconds"] > 0 for r in result["rows"].values())
    # A second call trains nothing and reads the rows back.
    capsys.readouterr()
    assert main(argv) == 0
    assert "$ dirigent train" not in capsys.readouterr().out
    assert json.loads((out / "study.json").read_text())["rows"] == result["rows"]


def test_pose_rows_train_on_detected_keypoints(tmp_path):
    import numpy as np

    from dirigent.data.detect_poses import detect_poses

    data = tinyrun.write_learnable_dataset(tmp_path / "ds")

    def fake_detector(frames):  # a detector's output: keypoints, scores and world landmarks
        rng = np.random.default_rng(len(frames))
        kp = rng.uniform(0.2, 0.8, (len(frames), 17, 3)).astype(np.float32)
        return kp, rng.normal(0.0, 0.1, (len(frames), 17, 3)).astype(np.float32)

    detect_poses(data, fake_detector, size=16, progress_bar=False)
    out = tmp_path / "study"
    argv = [
        "study", "--data", str(data), "--out", str(out), "--minutes", "0", "--steps-per-row", "1",
        "--seeds", "1", "--rows", "pose2d,pose3d,retarget", "--max-eval-frames", "8",
        "--train-args", shlex.join(tinyrun.TINY),
    ]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "study.json").read_text())
    for key, condition in (("pose2d", "pose2d"), ("pose3d", "pose3d")):
        assert result["rows"][key]["keypoints"] == "detected"
        cfg = json.loads((out / "runs" / key / "train_config.json").read_text())
        assert cfg["model"]["condition"] == condition and cfg["model"]["keypoints"] == "detected"
    # retargeting trains nothing: detection + calibration + IK, scored with the same metrics
    retarget = result["rows"]["retarget"]
    assert (
        retarget["keypoints"] == "detected"
        and retarget["joint_mse"] > 0
        and not (out / "runs" / "retarget").exists()
    )
    assert "| retarget | (not in the paper: BlazePose 3D" in (out / "study.md").read_text()


def test_study_preset_sets_the_cpu_table_and_flags_override_it():
    import argparse

    from dirigent.study import PAPER_DIRI_ROWS, STUDY_PRESETS, config_from_args, configure

    parser = argparse.ArgumentParser()
    configure(parser)
    cfg = config_from_args(parser.parse_args(["--study-preset", "cpu", "--seeds", "1"]))
    assert cfg.preset == "small" and cfg.steps_per_row == STUDY_PRESETS["cpu"]["steps_per_row"]
    assert cfg.seeds == 1 and cfg.batch_size == 16 and "--recipe cpu" in cfg.train_args
    assert cfg.rows == PAPER_DIRI_ROWS and "oracle" not in cfg.rows
    rows, skipped = select_rows(cfg.rows, {"observation.human_keypoints_detected",
                                           "observation.human_keypoints_detected_3d"})  # fmt: skip
    assert not skipped and {r.key for r in rows} >= {
        "fold",
        "horopose",
        "no_joint_loss",
        "epochs80",
        "retarget",
    }
    assert (
        config_from_args(parser.parse_args(["--study-preset", "cpu", "--max-steps", "7"])).steps_per_row
        is None
    )
    assert (
        config_from_args(parser.parse_args(["--study-preset", "cpu", "--minutes", "3"])).steps_per_row is None
    )
    assert config_from_args(parser.parse_args([])).preset == "paper"  # no preset: the defaults
    with pytest.raises(ValueError, match="unknown --study-preset"):
        config_from_args(parser.parse_args(["--study-preset", "gpu9"]))


def test_baseline_row_trains_the_same_samples_at_its_own_batch():
    """The paper's HoRoPose protocol: its default batch (64), the same epochs as DIRIGENt, so fewer steps."""
    from dirigent.study import StudyConfig, _train_argv

    by_key = {r.key: r for r in ROWS}
    cfg = StudyConfig(batch_size=16, baseline_batch_size=64)

    def flag(argv: list[str], name: str) -> int:
        return int(argv[argv.index(name) + 1])

    base = _train_argv(cfg, by_key["horopose"], "participant:9", 0, 300)
    ours = _train_argv(cfg, by_key["fold"], "participant:9", 0, 300)
    assert (flag(base, "--batch-size"), flag(base, "--max-steps")) == (64, 75)
    assert (flag(ours, "--batch-size"), flag(ours, "--max-steps")) == (16, 300)
    assert flag(base, "--batch-size") * flag(base, "--max-steps") == 16 * 300
    same = _train_argv(StudyConfig(batch_size=16), by_key["horopose"], "participant:9", 0, 300)
    assert (flag(same, "--batch-size"), flag(same, "--max-steps")) == (16, 300)  # default: the rows' batch
    assert "--no-calibrate" in base and "--no-calibrate" in ours  # scored, never imitated: no hold


def test_fair_retarget_row_fits_on_the_fold_training_people_only(tmp_path):
    import numpy as np

    from dirigent.data.detect_poses import detect_poses

    data = tinyrun.write_learnable_dataset(tmp_path / "ds")

    def fake_detector(frames):  # keypoints with scores, world landmarks that vary with the frame
        rng = np.random.default_rng(len(frames))
        kp = rng.uniform(0.2, 0.8, (len(frames), 17, 3)).astype(np.float32)
        world = rng.normal(0.0, 0.1, (len(frames), 17, 3)).astype(np.float32)
        world[:, :, 0] += frames.reshape(len(frames), -1).mean(axis=1)[:, None] / 2550.0
        return kp, world

    detect_poses(data, fake_detector, size=16, progress_bar=False)
    out = tmp_path / "study"
    argv = ["study", "--data", str(data), "--out", str(out), "--minutes", "0", "--seeds", "1",
            "--rows", "retarget_fair,retarget"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "study.json").read_text())
    row = result["rows"]["retarget_fair"]
    assert row["split"] == "fold=1" and row["fit"]["people"] == ["p1"]  # never the held-out p2
    assert row["n_frames"] == 40  # every frame of p2: no calibration frames, unlike `retarget`
    assert result["rows"]["retarget"]["n_frames"] < row["n_frames"]
    assert row["sd"]["axis_error_m"] == {"x": 0.0, "y": 0.0, "z": 0.0} and row["joint_mse"] > 0
    saved = json.loads((out / "rows" / "retarget_fair_fit.json").read_text())
    assert saved == row["fit"] and not (out / "runs" / "retarget_fair").exists()
    assert (
        "| retarget_fair | (not in the paper: BlazePose 3D + per-axis gains" in (out / "study.md").read_text()
    )
