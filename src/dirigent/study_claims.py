"""The study's statistics: seeds aggregated to mean +- sd, and the paper's section 5 claims checked.

A claim "A beats B" holds when B's error exceeds A's by more than twice the seeds' combined standard
deviation, does not hold when it is the other way round by as much, and is within noise otherwise. With one
seed there is no noise estimate: the verdict then only says which way the numbers point, and says so.
"""

from __future__ import annotations

import math
from typing import Any

METRICS = ("joint_mse", "cartesian_mse")
NOISE_SDS = 2.0


def ee_error(r: dict[str, Any]) -> float:
    """Mean over x, y, z of the mean absolute end-effector error (m)."""
    return sum(r["axis_error_m"][a] for a in "xyz") / 3


def aggregate(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean of each metric over seeds, with the standard deviations (n - 1) under "sd"."""
    n = len(per_seed)

    def mean_sd(values: list[float]) -> tuple[float, float]:
        m = sum(values) / n
        sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1)) if n > 1 else float("nan")
        return m, sd

    out: dict[str, Any] = {"sd": {"axis_error_m": {}}}
    for k in (*METRICS, "cartesian_mse_7"):
        if all(k in r for r in per_seed):
            out[k], out["sd"][k] = mean_sd([r[k] for r in per_seed])
    out["axis_error_m"] = {}
    for a in "xyz":
        out["axis_error_m"][a], out["sd"]["axis_error_m"][a] = mean_sd(
            [r["axis_error_m"][a] for r in per_seed]
        )
    out["ee_error_m"], out["sd"]["ee_error_m"] = mean_sd([ee_error(r) for r in per_seed])
    out["n_frames"] = per_seed[0].get("n_frames")
    out["seeds"] = n
    out["per_seed"] = per_seed
    return out


def fmt(value: float, sd: float | None) -> str:
    """ "0.0213 ± 0.0011", or the value alone without an sd."""
    if sd is None or not math.isfinite(sd):
        return f"{value:.4f}"
    return f"{value:.4f} ± {sd:.4f}"


def _sd(r: dict[str, Any], metric: str) -> float:
    sds = r.get("sd", {})
    if metric.startswith("axis_error_m."):  # one axis: "axis_error_m.x"
        sds, metric = sds.get("axis_error_m", {}), metric.split(".")[1]
    sd = sds.get(metric, float("nan"))
    return float(sd) if sd is not None else float("nan")


def _value(r: dict[str, Any], metric: str) -> float:
    if metric.startswith("axis_error_m."):
        return float(r["axis_error_m"][metric.split(".")[1]])
    return ee_error(r) if metric == "ee_error_m" else float(r[metric])


def compare(
    results: dict[str, dict[str, Any]], better: str, worse: str, metric: str
) -> dict[str, Any] | None:
    """Is row `better` better (lower `metric`) than row `worse`? None when either row is missing."""
    if better not in results or worse not in results:
        return None
    a, b = results[better], results[worse]
    diff = _value(b, metric) - _value(a, metric)
    noise = math.sqrt(_sd(a, metric) ** 2 + _sd(b, metric) ** 2)
    if not math.isfinite(noise):
        verdict = ("holds" if diff > 0 else "does not hold") + " (one seed: no noise estimate)"
    elif diff > NOISE_SDS * noise:
        verdict = "holds"
    elif diff < -NOISE_SDS * noise:
        verdict = "does not hold"
    else:
        verdict = "within noise"
    return {"better": better, "worse": worse, "metric": metric, "difference": diff, "noise_sd": noise,
            "verdict": verdict}  # fmt: skip


# (claim in the paper's section 5, row expected better, row expected worse, metric)
CLAIMS: tuple[tuple[str, str, str, str], ...] = (
    ("The noisy input helps (diffusion training beats the top noise level only)", "fold", "no_noisy_input",
     "ee_error_m"),
    ("Joint + Cartesian loss beats the joint loss alone (end-effector error)", "fold", "no_cartesian_loss",
     "ee_error_m"),
    ("Joint + Cartesian loss beats the Cartesian loss alone (joint error)", "fold", "no_joint_loss",
     "joint_mse"),
    ("RGB beats 2D poses (detected, BlazePose)", "fold", "pose2d", "ee_error_m"),
    ("RGB beats 3D poses (detected, BlazePose)", "fold", "pose3d", "ee_error_m"),
    ("RGB beats even exact 2D keypoints (not in the paper: an upper bound)", "fold", "pose2d_oracle",
     "ee_error_m"),
    ("RGB beats even exact 3D keypoints (not in the paper: an upper bound)", "fold", "pose3d_oracle",
     "ee_error_m"),
    ("HoRoPose is worse than DIRIGENt (unseen person)", "fold", "horopose", "ee_error_m"),
    ("The unseen person is harder than the random split", "random", "fold", "ee_error_m"),
    ("80 epochs beat 20 (here: 4x the steps)", "epochs80", "fold", "ee_error_m"),
    ("DIRIGENt beats pose detection + retargeting + IK (not in the paper)", "fold", "retarget", "ee_error_m"),
    *((f"DIRIGENt beats the fair retargeting (fitted on the training people) in {name} (not in the paper)",
       "fold", "retarget_fair", f"axis_error_m.{axis}")
      for axis, name in (("x", "depth (x)"), ("y", "the lateral axis (y)"), ("z", "height (z)"))),
)  # fmt: skip
"""A deterministic row (`retarget_fair`: no seeds) has an sd of 0: the fold row's seeds give the noise."""
STEPS_CLAIM = "50 denoising steps do not beat 1 step by much"


def check_claims(results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Each claim whose rows ran, with its verdict (module docstring)."""
    out = []
    for claim, better, worse, metric in CLAIMS:
        c = compare(results, better, worse, metric)
        if c is not None:
            out.append({"claim": claim, **c})
    c = compare(
        results, "steps50", "fold", "ee_error_m"
    )  # "does not beat by much": steps50 not clearly better
    if c is not None:
        holds = not c["verdict"].startswith("holds")
        verdict = ("holds" if holds else "does not hold") + (
            " (one seed: no noise estimate)" if "one seed" in c["verdict"] else "")  # fmt: skip
        out.append({"claim": STEPS_CLAIM, **c, "verdict": verdict})
    return out


def claims_md(claims: list[dict[str, Any]]) -> str:
    if not claims:
        return ""
    lines = ["| claim (paper, section 5) | rows | difference | seeds' noise (sd) | verdict |",
             "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for c in claims:
        unit = "m" if c["metric"] == "ee_error_m" or c["metric"].startswith("axis_error_m") else ""
        rows = f"{c['better']} vs {c['worse']} ({c['metric']})"
        diff = f"{c['difference']:+.4f} {unit}"
        lines.append(f"| {c['claim']} | {rows} | {diff} | {c['noise_sd']:.4f} | {c['verdict']} |")
    return (
        "\n".join(lines)
        + f"\n\nA claim holds when the difference exceeds {NOISE_SDS:g} x the seeds' combined sd "
        "(positive: the claimed-better row is better).\n"
    )


SEPARATION = 2.0
"""The paper's rows that differ from `fold` by more than this factor must separate in ours too."""


def separations(results: dict[str, dict[str, Any]], paper_names: dict[str, str]) -> list[dict[str, Any]]:
    """Every (row, metric) where Table 1 differs from the fold row by more than 2x (either way): the paper's
    ratio row / fold, ours, and whether ours separates the same way beyond the seeds' noise.
    `paper_names`: row key -> Table 1 row name."""
    from dirigent.evaluation.paper_numbers import ROWS as PAPER

    fold = PAPER.get(paper_names.get("fold", ""))
    if fold is None or "fold" not in results:
        return []
    out = []
    for key, name in paper_names.items():
        row = PAPER.get(name)
        if key == "fold" or row is None or key not in results:
            continue
        for metric, paper_row, paper_fold in (
            ("joint_mse", row.joint_loss, fold.joint_loss),
            ("ee_error_m", (row.x + row.y + row.z) / 3, (fold.x + fold.y + fold.z) / 3),
        ):
            ratio = paper_row / paper_fold
            if 1 / SEPARATION <= ratio <= SEPARATION:
                continue
            better, worse = ("fold", key) if ratio > 1 else (key, "fold")
            c = compare(results, better, worse, metric)
            ours = _value(results[key], metric) / max(_value(results["fold"], metric), 1e-12)
            out.append({"row": key, "metric": metric, "paper_ratio": ratio, "our_ratio": ours,
                        "separates": c is not None and c["verdict"].startswith("holds"),
                        "one_seed": c is not None and "one seed" in c["verdict"]})  # fmt: skip
    return out


def separations_md(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    lines = ["| row vs fold | metric | paper: row / fold | ours: row / fold | separates the same way |",
             "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['row']} | {r['metric']} | {r['paper_ratio']:.2f} | {r['our_ratio']:.2f} | "
            + ("yes" if r["separates"] else "no")
            + (" (one seed: no noise estimate)" if r.get("one_seed") else "")
            + " |"
        )
    return (
        "\n".join(lines)
        + f"\n\nRows Table 1 separates from `fold` by more than {SEPARATION:g}x; 'yes' = ours "
        f"differ the same way by more than {NOISE_SDS:g} x the seeds' combined sd.\n"
    )
