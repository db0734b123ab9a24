"""`dirigent eval` and `evaluate()` on a tiny trained run: the promised files, keys and consistent numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dirigent.cli import main
from dirigent.evaluation.evaluate import evaluate, output_suffix

KEYS = {
    "joint_mse",
    "cartesian_mse",
    "axis_error_m",
    "per_arm",
    "per_participant",
    "n_frames",
    "split",
    "steps",
    "checkpoint",
}


def test_eval_cli_writes_metrics_table_figure_and_report(person_run: Path, capsys):
    assert main(["eval", "--run", str(person_run), "--batch-size", "16"]) == 0
    out = capsys.readouterr().out
    assert "paper: DIRI fold 10" in out
    m = json.loads((person_run / "metrics.json").read_text())
    assert set(m) >= KEYS
    assert set(m["axis_error_m"]) == {"x", "y", "z", "mean"}
    assert (m["split"], m["steps"], m["n_frames"]) == ("person=p2", 1, 40)  # both held-out p2 episodes
    assert m["checkpoint"]["name"] == "last" and m["checkpoint"]["epoch"] == 1
    assert list(m["per_participant"]) == ["p2"] and set(m["per_arm"]) == {"right", "left"}
    # the whole is consistent with its parts
    arms = m["per_arm"].values()
    assert m["cartesian_mse"] == pytest.approx(np.mean([a["cartesian_mse"] for a in arms]))
    for axis in "xyz":
        assert m["axis_error_m"][axis] == pytest.approx(np.mean([a["axis_error_m"][axis] for a in arms]))
        assert 0 < m["axis_error_m"][axis] < 2.0
    assert m["per_participant"]["p2"]["joint_mse"] == pytest.approx(m["joint_mse"])
    split = json.loads((person_run / "split.json").read_text())
    assert m["split_info"]["test_sha256"] == split["test_sha256"]

    md = (person_run / "metrics.md").read_text()
    for text in (
        "| ours: person=p2, 1 step |",
        "paper: DIRI fold 10",
        "paper: DIRI average from all folds",
        "## Per participant",
        "| p2 | 40 |",
    ):
        assert text in md, text
    png = person_run / "figures" / "trajectory.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert m["trajectory"]["n_frames"] == 20  # one whole held-out episode, consecutive frames
    assert (m["trajectory"]["first_frame"], m["trajectory"]["last_frame"]) == (0, 19)
    html = (person_run / "report.html").read_text()
    assert "data:image/png;base64," in html and "DIRI average from all folds" in html and "<table>" in html


def test_other_steps_and_splits_do_not_overwrite(person_run: Path):
    if not (person_run / "metrics.json").exists():
        assert main(["eval", "--run", str(person_run)]) == 0
    before = (person_run / "metrics.json").read_text()
    m2 = evaluate(person_run, steps=2, max_frames=10, figures=False)
    assert (person_run / "metrics_steps2.json").exists() and (person_run / "metrics_steps2.md").exists()
    assert (person_run / "metrics.json").read_text() == before
    assert m2["steps"] == 2 and m2["n_frames"] == 10
    # a split that overlaps the training frames is evaluated, and the overlap is recorded
    m3 = evaluate(person_run, split="person=p1", max_frames=8, write=False)
    assert m3["split_info"]["overlap_with_training"] == 8 and list(m3["per_participant"]) == ["p1"]
    assert output_suffix("person=p1", "person=p2", 50, 1, "epoch-001") == "_split-person-p1_steps50_epoch-001"
    # the function API is reproducible (seeded noise)
    again = evaluate(person_run, write=False)
    assert again["joint_mse"] == json.loads(before)["joint_mse"]


def test_eval_reports_a_missing_checkpoint(person_run: Path, capsys):
    assert main(["eval", "--run", str(person_run), "--checkpoint", "epoch-009"]) == 1
    assert "no such checkpoint" in capsys.readouterr().err


def test_split_all_evaluates_a_foreign_dataset(person_run: Path, tmp_path: Path, capsys):
    """A run trained with `person=p2` on a dataset evaluated on every frame of another one, whose people
    have other names (the run's own split would fail there)."""
    import importlib.util

    path = Path(__file__).parents[1] / "training" / "tinyrun.py"
    spec = importlib.util.spec_from_file_location("tinyrun_eval", path)
    tinyrun = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tinyrun)
    from dirigent.data import load_meta

    other = tinyrun.write_learnable_dataset(tmp_path / "other", seed=5, people=("q1", "q2"))
    meta = load_meta(other)
    assert main(["eval", "--run", str(person_run), "--data", str(other)]) == 1  # no p2 there
    assert "unknown participant 'p2'" in capsys.readouterr().err
    assert main(["eval", "--run", str(person_run), "--data", str(other), "--split", "all"]) == 0
    m = json.loads((person_run / "metrics_split-all.json").read_text())
    assert m["n_frames"] == meta.n_frames and m["split"] == "all"
    assert "overlap with training not checked" in m["split_info"]["note"]
    assert {"arm_joint_mse", "hand_mse"} <= set(m)
    assert min(m["arm_joint_mse"], m["joint_mse"]) >= 0


def test_joint_mse_splits_into_arm_joints_and_hands():
    from dirigent.evaluation.metrics import compute_metrics

    n = 4
    pred = np.zeros((n, 4))
    true = np.zeros((n, 4))
    true[:, 0] = 1.0  # an arm joint off by 1
    true[:, 3] = 0.5  # a hand motor off by 0.5
    pos = np.zeros((n, 1, 3))
    m = compute_metrics(pred, true, pos, pos, ["right"], ["p"] * n, arm_joint_indices=[0, 1])
    assert m["arm_joint_mse"] == pytest.approx(0.5) and m["hand_mse"] == pytest.approx(0.125)
    assert m["joint_mse"] == pytest.approx((1 + 0.25) / 4)
    assert m["per_participant"]["p"]["hand_mse"] == pytest.approx(0.125)
