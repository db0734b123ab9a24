"""metrics.py against numbers worked out by hand; paper_numbers.py's row choice."""

from __future__ import annotations

import numpy as np
import pytest

from dirigent.evaluation.metrics import EvalCollector, compute_metrics
from dirigent.evaluation.paper_numbers import ROWS, TABLE1, rows_for
from dirigent.evaluation.report import comparison_rows

# 3 frames, 2 normalised actions, 2 arms.
PRED_N = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, -0.5]])
TRUE_N = np.array([[0.0, 1.0], [1.0, -1.0], [0.5, 0.5]])
# squared errors: [0, 1], [0, 4], [0, 1] -> joint MSE 6 / 6 = 1.0; participant a (frames 0, 2): 2/4, b: 4/2
TRUE_P = np.zeros((3, 2, 3))
PRED_P = np.array([
    [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]],
    [[0.0, 0.0, -0.3], [0.4, 0.0, 0.0]],
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
])  # fmt: skip
PEOPLE = ["a", "b", "a"]


def test_metrics_equal_hand_computed_numbers():
    m = compute_metrics(PRED_N, TRUE_N, PRED_P, TRUE_P, ["right", "left"], PEOPLE)
    assert m["n_frames"] == 3
    assert m["joint_mse"] == pytest.approx(1.0)
    # squares 0.01 + 0.04 + 0.09 + 0.16 = 0.30 over 3 frames x 2 arms x 3 axes = 18 values
    assert m["cartesian_mse"] == pytest.approx(0.30 / 18)
    # |x|: 0.1 + 0.4 = 0.5, |y|: 0.2, |z|: 0.3, each over 6 arm-frames
    ax = m["axis_error_m"]
    assert (ax["x"], ax["y"], ax["z"]) == pytest.approx((0.5 / 6, 0.2 / 6, 0.3 / 6))
    assert ax["mean"] == pytest.approx(1.0 / 18)
    assert m["ee_distance_m"] == pytest.approx((0.1 + 0.2 + 0.3 + 0.4) / 6)
    right, left = m["per_arm"]["right"], m["per_arm"]["left"]
    assert (right["axis_error_m"]["x"], right["axis_error_m"]["z"]) == pytest.approx((0.1 / 3, 0.3 / 3))
    assert (left["axis_error_m"]["x"], left["axis_error_m"]["y"]) == pytest.approx((0.4 / 3, 0.2 / 3))
    assert right["cartesian_mse"] == pytest.approx(0.10 / 9) and left["cartesian_mse"] == pytest.approx(
        0.20 / 9
    )
    a, b = m["per_participant"]["a"], m["per_participant"]["b"]
    assert (a["n_frames"], b["n_frames"]) == (2, 1)
    assert a["joint_mse"] == pytest.approx(0.5) and b["joint_mse"] == pytest.approx(2.0)
    assert a["axis_error_m"]["y"] == pytest.approx(0.2 / 4) and b["axis_error_m"]["y"] == 0.0
    assert b["ee_distance_m"] == pytest.approx(0.7 / 2)


def test_collector_matches_whole_array_metrics():
    c = EvalCollector(arm_names=["right", "left"])
    for sl in (slice(0, 2), slice(2, 3)):
        c.add(
            PRED_N[sl],
            TRUE_N[sl],
            PRED_P[sl],
            TRUE_P[sl],
            PEOPLE[sl],
            [0] * (sl.stop - sl.start),
            np.arange(sl.start, sl.stop),
            np.arange(sl.start, sl.stop),
        )
    assert len(c) == 3
    assert c.metrics() == compute_metrics(PRED_N, TRUE_N, PRED_P, TRUE_P, ["right", "left"], PEOPLE)


def test_metrics_refuse_mismatched_shapes():
    with pytest.raises(ValueError, match=r"\[N, arms, 3\]"):
        compute_metrics(PRED_N, TRUE_N, PRED_P[:, :, :2], TRUE_P[:, :, :2], ["right", "left"])
    with pytest.raises(ValueError, match="arm_names"):
        compute_metrics(PRED_N, TRUE_N, PRED_P, TRUE_P, ["right"])


def test_paper_rows_by_split_kind():
    assert len(TABLE1) == 16
    random_row = rows_for("random")
    assert [r.name for r in random_row] == ["DIRI random 90:10"]
    assert (random_row[0].joint_loss, random_row[0].x, random_row[0].y) == (0.0001, 0.002, 0.003)
    names = [r.name for r in rows_for("person=p3")]
    assert names[:2] == ["DIRI fold 10", "DIRI average from all folds"]
    assert [r.name for r in rows_for("fold=2")] == names
    assert rows_for("fold=2", steps=50)[0].name == "DIRI fold 10 + 50 iterative denoising steps"
    assert rows_for("fold=0", model={"condition": "pose2d"})[0].name == "DIRI fold 10 Pose 2D"
    # EMIL: the paper trains on one task and tests on the others; a held-out task has no row
    assert [r.name for r in rows_for("random", robot="nico")] == ["EMIL Random 90:10"]
    assert [r.name for r in rows_for("train-task=lift", robot="nico")] == ["EMIL Average from all tasks"]
    assert rows_for("task=lift", robot="nico") == [] and rows_for("task=lift") == []
    assert ROWS["DIRI fold 10"].cartesian_loss == 0.111 and ROWS["HoRoPose DIRI fold 10"].x == 0.226


def test_paper_diri_axes_in_the_base_frame():
    """The paper's x is up-down and its z the depth: beside ours (x forward, z up) they swap, EMIL stays."""
    assert ROWS["DIRI fold 10"].base_frame == (0.041, 0.060, 0.043)
    assert ROWS["DIRI fold 10 Pose 2D"].base_frame == (0.057, 0.064, 0.068)
    assert ROWS["EMIL Random 90:10"].base_frame == (0.003, 0.004, 0.004)
    ours = {"split": "person=p3", "steps": 1, "joint_mse": 0.0, "cartesian_mse": 0.0}
    ours["axis_error_m"] = {"x": 0.1, "y": 0.2, "z": 0.3}
    rows = dict(comparison_rows(ours))
    assert rows["paper: DIRI fold 10"][2:] == [0.041, 0.060, 0.043]


def test_pose7_mse_sign_invariant():
    from dirigent.evaluation.metrics import pose7_mse

    pos = np.zeros((4, 2, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (4, 2, 1))
    assert pose7_mse(pos, pos, q, -q) == 0.0  # q and -q: the same rotation
    shifted = pos + [0.07, 0.0, 0.0]
    assert pose7_mse(shifted, pos, q, q) == pytest.approx(0.07**2 / 7)
