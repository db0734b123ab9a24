"""The study's verdicts: a claim holds only beyond 2 sd of the seeds; the paper's > 2x rows must separate."""

from __future__ import annotations

import pytest

from dirigent.study import ROWS
from dirigent.study_claims import aggregate, check_claims, compare, separations, separations_md


def row(joint: float, ee: float, spread: float = 0.0) -> dict:
    seeds = [
        {
            "joint_mse": joint + d * joint,
            "cartesian_mse": 0.01,
            "axis_error_m": {a: ee + d * ee for a in "xyz"},
        }
        for d in (-spread, spread)
    ]
    return aggregate(seeds)


def test_compare_needs_the_difference_beyond_the_noise():
    results = {
        "fold": row(0.01, 0.05, 0.01),
        "no_noisy_input": row(0.03, 0.10, 0.01),
        "pose2d": row(0.01, 0.051, 0.2),
    }
    assert compare(results, "fold", "no_noisy_input", "ee_error_m")["verdict"] == "holds"
    assert compare(results, "no_noisy_input", "fold", "joint_mse")["verdict"] == "does not hold"
    assert compare(results, "fold", "pose2d", "ee_error_m")["verdict"] == "within noise"
    assert compare(results, "fold", "missing", "ee_error_m") is None
    verdicts = {c["worse"]: c["verdict"] for c in check_claims(results)}
    assert verdicts == {"no_noisy_input": "holds", "pose2d": "within noise"}


def test_separations_list_the_papers_2x_rows_and_whether_ours_separate():
    names = {r.key: r.paper for r in ROWS}
    results = {
        "fold": row(0.01, 0.05, 0.01),
        "no_joint_loss": row(0.5, 0.09, 0.01),  # the paper: joint 13x worse -> separates
        "horopose": row(0.011, 0.052, 0.1),  # the paper: 2.3x / 3.2x worse -> ours do not separate
        "direct_cartesian": row(0.5, 0.5, 0.01),  # the paper: < 2x apart -> not listed
    }
    seps = separations(results, names)
    got = {(s["row"], s["metric"]): s["separates"] for s in seps}
    assert got == {
        ("no_joint_loss", "joint_mse"): True,
        ("horopose", "joint_mse"): False,
        ("horopose", "ee_error_m"): False,
    }
    ratio = next(s for s in seps if s["row"] == "no_joint_loss")
    assert round(ratio["paper_ratio"], 1) == 13.4 and round(ratio["our_ratio"]) == 50
    assert "| no_joint_loss | joint_mse | 13.40 | 50.00 | yes |" in separations_md(seps)
    assert separations({"horopose": results["horopose"]}, names) == []  # no fold row: nothing to compare


def test_the_fair_retargeting_is_compared_per_axis_against_the_fold_seeds_noise():
    from dirigent.inference.retarget_fit import deterministic_sd

    seeds = [{"joint_mse": 0.01, "cartesian_mse": 0.01, "axis_error_m": {"x": x, "y": 0.04, "z": 0.03}}
             for x in (0.058, 0.062)]  # fmt: skip
    fold = aggregate(seeds)
    fair = {"joint_mse": 0.02, "cartesian_mse": 0.01, "axis_error_m": {"x": 0.073, "y": 0.049, "z": 0.0305},
            "sd": deterministic_sd()}  # fmt: skip
    claims = {
        c["metric"]: c
        for c in check_claims({"fold": fold, "retarget_fair": fair})
        if c["worse"] == "retarget_fair"
    }
    assert set(claims) == {"axis_error_m.x", "axis_error_m.y", "axis_error_m.z"}
    assert claims["axis_error_m.x"]["difference"] == pytest.approx(0.013)
    assert claims["axis_error_m.x"]["noise_sd"] == pytest.approx(
        fold["sd"]["axis_error_m"]["x"]
    )  # fold's only
    assert claims["axis_error_m.x"]["verdict"] == "holds" and claims["axis_error_m.y"]["verdict"] == "holds"
    assert claims["axis_error_m.z"]["verdict"] == "holds"  # 0.5 mm, but the fold's seeds agree on z exactly
    fair["axis_error_m"]["x"] = 0.050
    x = next(
        c for c in check_claims({"fold": fold, "retarget_fair": fair}) if c["metric"] == "axis_error_m.x"
    )
    assert x["verdict"] == "does not hold" and "depth (x)" in x["claim"]
