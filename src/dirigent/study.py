"""`dirigent study`: the paper's Table 1 on a dataset, one command: every row trained, evaluated, tabulated.

    dirigent study --data outputs/demo/data --out outputs/study --minutes 10
    dirigent study --study-preset cpu --data outputs/demo/data --out outputs/study_cpu   # 2-core CPU, < 3 h

Rows (`--rows`, comma-separated keys, default all that the dataset allows), each a `dirigent train` run in
OUT/runs/<key> (or a re-evaluation of another row's run) with the paper's metrics on its held-out frames:

- random: DIRI random 90:10 (split random)
- fold: DIRI fold 10 (split fold=K, the last participant by default)
- horopose: HoRoPose DIRI fold 10 (--model-kind baseline)
- pose2d, pose3d: DIRI fold 10 Pose 2D / 3D from a real detector's keypoints (`dirigent data detect-poses`,
  BlazePose; 3D: its world landmarks' depth), as the paper's rows (a detector with its errors)
- pose2d_oracle, pose3d_oracle: the same from the simulator's *exact* keypoints (and depths): upper bounds
- no_cartesian_loss, no_joint_loss: DIRI fold 10 - Cartesian loss / - Joint loss (w_cartesian / w_joint = 0)
- consistency, direct_cartesian: + Cartesian consistency / + Direct Cartesian generation
- no_noisy_input: - noisy input for training (--model.noisy-input false)
- steps50: + 50 iterative denoising steps (the `fold` run, evaluated with 50 DDIM steps)
- past_frames: + overlayed past frame (--model.past-frames 10)
- epochs80: + 80 epochs (4x the per-row steps)
- retarget: what practitioners use instead (not in the paper): BlazePose's 3D landmarks, mirrored and scaled
  to NICOL's arms by a per-person calibration on each recording's first 3 s, the posture IK, a One-Euro filter
  (the historic row, kept as it was measured)
- retarget_fair: the same made fair (`dirigent.inference.retarget_fit`): per-axis gains fitted on the fold's
  training people, the person's frame, gains shrunk by cross-validation on them, targets clipped to the work
  box; the unseen person needs no known pose, every fold frame is scored
- all_folds: DIRI average from all folds (every fold=k trained; only when named in --rows)
- emil_random: EMIL random 90:10 (a dataset of `dirigent sim record --robot nico`)
- emil_tasks: EMIL average from all tasks, the paper's cross-task test (`--rows cross_task` is the same): one
  model per task (split train-task=<task>, each with the row budget), each evaluated on every other task
  separately (4 x 3 evaluations for the 4 tasks), averaged; study.md adds the per-task table

Every trained row gets the same work: `--steps-per-row` optimizer steps (by default what `--minutes` of
training gives on this machine, measured by a short calibration run of the fold row; `epochs80` gets 4x),
`--seeds` seeds (every cell mean +- sd), and the same flags; study.md lists each run's steps and seconds and
checks the paper's section 5 claims against the seeds' spread (`dirigent.study_claims`). The study
resumes: a finished row's numbers are read back (OUT/rows/<key>.json), an interrupted one continues with what
is left of its budget. It writes
OUT/study.json, OUT/study.md and OUT/study.html: our numbers beside the paper's, per row. On an EMIL
dataset `all` means the EMIL rows; on a DIRI dataset the DIRI rows.
"""

from __future__ import annotations

import argparse
import html
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.data.keypoints import DETECTED_3D_KEY, DETECTED_KEY, KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.training.budget import train_within_budget
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args, to_dict
from dirigent.utils.io import read_json, write_json_atomic, write_text_atomic


@dataclass(frozen=True)
class StudyRow:
    key: str
    paper: str
    """Name of the Table 1 row (`dirigent.evaluation.paper_numbers.ROWS`)."""
    split: str = "fold"
    """random or fold."""
    train: tuple[str, ...] = ()
    """Extra `dirigent train` flags."""
    baseline: bool = False
    eval_steps: int | None = None
    reuse: str | None = None
    """Evaluate this other row's run instead of training one."""
    needs: tuple[str, ...] = ()
    """Dataset features the row needs."""
    emil: bool = False
    """An EMIL row (a NICO dataset of tasks); the others need DIRI data (participants to hold out)."""
    steps_factor: int = 1
    """Train this many times the per-row steps (the paper's 80 epochs against its 20: 4)."""


ROWS: tuple[StudyRow, ...] = (
    StudyRow("random", "DIRI random 90:10", split="random"),
    StudyRow("fold", "DIRI fold 10"),
    StudyRow("horopose", "HoRoPose DIRI fold 10", baseline=True),
    StudyRow(
        "pose2d",
        "DIRI fold 10 Pose 2D",
        train=("--model.condition", "pose2d", "--model.keypoints", "detected"),
        needs=(DETECTED_KEY,),
    ),
    StudyRow(
        "pose3d",
        "DIRI fold 10 Pose 3D",
        train=("--model.condition", "pose3d", "--model.keypoints", "detected"),
        needs=(DETECTED_KEY, DETECTED_3D_KEY),
    ),
    StudyRow(
        "pose2d_oracle", "DIRI fold 10 Pose 2D", train=("--model.condition", "pose2d"), needs=(KEYPOINTS_KEY,)
    ),
    StudyRow(
        "pose3d_oracle",
        "DIRI fold 10 Pose 3D",
        train=("--model.condition", "pose3d"),
        needs=(KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY),
    ),
    StudyRow("no_cartesian_loss", "DIRI fold 10 - Cartesian loss", train=("--model.w-cartesian", "0")),
    StudyRow("no_joint_loss", "DIRI fold 10 - Joint loss", train=("--model.w-joint", "0")),
    StudyRow(
        "consistency",
        "DIRI fold 10 + Cartesian consistency",
        train=("--model.cartesian-in-diffusion", "true", "--model.cartesian-consistency", "true"),
    ),
    StudyRow(
        "direct_cartesian",
        "DIRI fold 10 + Direct Cartesian generation",
        train=("--model.cartesian-in-diffusion", "true"),
    ),
    StudyRow(
        "no_noisy_input", "DIRI fold 10 - noisy input for training", train=("--model.noisy-input", "false")
    ),
    StudyRow("steps50", "DIRI fold 10 + 50 iterative denoising steps", eval_steps=50, reuse="fold"),
    StudyRow("past_frames", "DIRI fold 10 + overlayed past frame", train=("--model.past-frames", "10")),
    StudyRow("epochs80", "DIRI fold 10 + 80 epochs", steps_factor=4),
    StudyRow(
        "retarget",
        "not in the paper: BlazePose 3D + retargeting + IK, fold 10",
        needs=(DETECTED_KEY, DETECTED_3D_KEY),
    ),
    StudyRow(
        "retarget_fair",
        "not in the paper: BlazePose 3D + per-axis gains fitted on the training people + IK, fold 10",
        needs=(DETECTED_KEY, DETECTED_3D_KEY),
    ),
)
ALL_FOLDS = StudyRow("all_folds", "DIRI average from all folds")
EMIL_ROWS = (
    StudyRow("emil_random", "EMIL Random 90:10", split="random", emil=True),
    StudyRow("emil_tasks", "EMIL Average from all tasks", split="cross_task", emil=True),
)
KEYS = [r.key for r in ROWS] + [ALL_FOLDS.key] + [r.key for r in EMIL_ROWS]
ALIASES = {"cross_task": "emil_tasks"}
METRICS = ("joint_mse", "cartesian_mse")


PAPER_DIRI_ROWS = (
    "random,fold,horopose,pose2d,pose3d,no_cartesian_loss,no_joint_loss,consistency,direct_cartesian,"
    "no_noisy_input,steps50,past_frames,epochs80,retarget,retarget_fair"
)
STUDY_PRESETS: dict[str, dict[str, Any]] = {
    # The whole DIRI table on a 2-core CPU (measured in the README): the `small` network (a third of the
    # `cpu` preset's training time) with the demo's recipe, a fixed step count per row (equal work on any
    # machine), 2 seeds, 600 evaluation frames per row; the HoRoPose-style row as the paper ran HoRoPose: its
    # own recipe, mean-pose start and default batch (64), for the same epochs (training samples) as ours.
    "cpu": {
        "rows": PAPER_DIRI_ROWS,
        "preset": "small",
        "train_args": "--recipe cpu",
        "baseline_preset": "paper",
        "baseline_args": "--recipe horopose --baseline.init mean",
        "baseline_batch_size": 64,
        "batch_size": 16,
        "steps_per_row": 300,
        "seeds": 2,
        "max_eval_frames": 600,
    },
}


@dataclass
class StudyConfig:
    study_preset: str = ""
    """A named study setting (its values, then the flags given): cpu = the paper's whole DIRI table (the rows
    below but the oracle rows) on a 2-core CPU in about 2 hours: preset small, recipe cpu, batch 16, 300
    steps per row, 2 seeds, 600 evaluation frames, the HoRoPose-style row at its batch 64 for the same
    samples; the pose rows need `dirigent data detect-poses` first."""
    data: Path = Path("outputs/demo/data")
    """Dataset folder (`dirigent sim record` or `dirigent data import` output)."""
    out: Path = Path("outputs/study")
    """Study folder: runs/<row>/ and study.{json,md,html}."""
    rows: str = "all"
    """Comma-separated row keys (listed below), or all (every row but all_folds)."""
    fold: int = -1
    """Participant fold of the 'fold 10' rows: an index into the participants, -1 = the last one."""
    minutes: float = 10.0
    """Sets the steps per row: a calibration run measures this machine's steps per minute for the `fold`
    row and every row then trains that many minutes' worth of steps (equal work, not equal minutes)."""
    steps_per_row: int | None = None
    """Optimizer steps per trained row, instead of calibrating from --minutes."""
    max_steps: int | None = None
    """Deprecated alias of --steps-per-row (kept for scripts)."""
    seeds: int = 2
    """Seeds per row (seed, seed + 1, ...): every cell is mean +- sd over them."""
    epochs: int = 20
    """Upper bound on epochs per row (the paper: 20)."""
    preset: str = "paper"
    """Model preset of the DIRIGENt rows."""
    batch_size: int = 6
    """Training batch size (the paper: 6)."""
    seed: int = 0
    """Seed of every split, training and evaluation."""
    max_eval_frames: int | None = None
    """Evaluate on at most this many held-out frames per row (evenly spaced); default all."""
    train_args: str = ""
    """More `dirigent train` flags for the DIRIGENt rows, as one shell-quoted string."""
    baseline_args: str = ""
    """More `dirigent train` flags for the HoRoPose row."""
    baseline_batch_size: int | None = None
    """The HoRoPose-style row's batch (default: --batch-size). Its steps then give it the same training
    samples as a DIRIGENt row (steps x batch-size / this), as the paper trained HoRoPose: its default
    hyperparameters (batch 64) for the same epochs as DIRIGENt (batch 6)."""
    baseline_preset: str = "paper"
    """The HoRoPose-style row's preset: paper (ResNet-18, 128 px: CPU-sized) or horopose (ResNet-50, 256 px,
    refined from the mean pose, with HoRoPose's recipe: clip 5, augmentation, cosine decay; GPU-sized)."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, StudyConfig)
    parser.epilog = "rows: " + ", ".join(KEYS)


def _cli(argv: list[str]) -> None:
    from dirigent.cli import run_or_exit

    run_or_exit(argv, "study")


def select_rows(
    spec: str, features: set[str], emil: bool = False
) -> tuple[list[StudyRow], list[tuple[str, str]]]:
    """(rows to run, [(key, why skipped)]) for a --rows spec, the dataset's features and kind."""
    keys = [ALIASES.get(k.strip(), k.strip()) for k in spec.split(",") if k.strip()]
    if keys == ["all"]:
        keys = [r.key for r in (EMIL_ROWS if emil else ROWS)]
    unknown = [k for k in keys if k not in KEYS]
    if unknown:
        raise ValueError(f"unknown study rows {unknown}; choose from {KEYS}")
    by_key = {r.key: r for r in (*ROWS, ALL_FOLDS, *EMIL_ROWS)}
    rows, skipped = {}, []
    for key in keys:
        row = by_key[key]
        missing = [f for f in row.needs if f not in features]
        if missing:
            skipped.append((key, f"the dataset has no {', '.join(missing)}"))
            continue
        if row.emil != emil:
            why = (
                "an EMIL row needs `dirigent sim record --robot nico` data"
                if row.emil
                else ("a DIRI row: an EMIL dataset has no participants to hold out")
            )
            skipped.append((key, why))
            continue
        if row.reuse:  # the run it re-evaluates is trained, and listed, too
            rows[row.reuse] = by_key[row.reuse]
        rows[key] = row
    order = {k: i for i, k in enumerate(KEYS)}
    return sorted(rows.values(), key=lambda r: order[r.key]), skipped


def baseline_batch(cfg: StudyConfig) -> int:
    return cfg.baseline_batch_size or cfg.batch_size


def baseline_steps(cfg: StudyConfig, steps: int) -> int:
    """The HoRoPose-style row's steps: the same training samples (epochs) as a DIRIGENt row at its own batch
    (the paper's protocol: HoRoPose's default hyperparameters, the same 20 epochs)."""
    return max(1, round(steps * cfg.batch_size / baseline_batch(cfg)))


def _train_argv(cfg: StudyConfig, row: StudyRow, split: str, seed: int, steps: int | None) -> list[str]:
    epochs = cfg.epochs * row.steps_factor
    batch = baseline_batch(cfg) if row.baseline else cfg.batch_size
    argv = ["--data", str(cfg.data), "--split", split, "--epochs", str(epochs)]
    # --no-calibrate: the study scores rows and never imitates with them (the hold's fit took ~76 s a row)
    argv += ["--batch-size", str(batch), "--seed", str(seed), "--no-calibrate"]
    if steps is not None:
        row_steps = baseline_steps(cfg, steps) if row.baseline else steps
        argv += ["--max-steps", str(row_steps * row.steps_factor)]
    if row.baseline:
        preset = ["--preset", cfg.baseline_preset] + (
            ["--recipe", "horopose"] if cfg.baseline_preset == "horopose" else []
        )
        return ["--model-kind", "baseline", *argv, *preset, *shlex.split(cfg.baseline_args)]
    # Image augmentation and the mirror act on RGB frames: the keypoint rows train without them.
    pose = ["--augment", "none", "--mirror", "false"] if "--model.condition" in row.train else []
    return [*argv, "--preset", cfg.preset, *row.train, *shlex.split(cfg.train_args), *pose]


def _summary(metrics: dict[str, Any]) -> dict[str, Any]:
    out = {k: metrics[k] for k in METRICS}
    if "cartesian_mse_7" in metrics:
        out["cartesian_mse_7"] = metrics["cartesian_mse_7"]
    out["axis_error_m"] = {a: metrics["axis_error_m"][a] for a in "xyz"}
    out["n_frames"] = metrics.get("n_frames")
    return out


def _mean(results: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(results)
    out: dict[str, Any] = {k: sum(r[k] for r in results) / n for k in METRICS}
    out["axis_error_m"] = {a: sum(r["axis_error_m"][a] for r in results) / n for a in "xyz"}
    out["n_frames"] = sum(r["n_frames"] or 0 for r in results)
    return out


def run_name(key: str, j: int) -> str:
    """Run folder of seed index j (the first seed keeps the row's own name)."""
    return key if j == 0 else f"{key}-seed{j}"


def run_row(
    cfg: StudyConfig, row: StudyRow, fold_spec: str, folds: list[str], steps: int | None
) -> dict[str, Any]:
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.study_claims import aggregate

    runs = cfg.out / "runs"

    # With a step count every run trains exactly that many steps; without one (--minutes 0 and no steps)
    # the epochs end it.
    def trained(key: str, split: str, spec_row: StudyRow, j: int = 0) -> Path:
        run = runs / run_name(key, j)
        train_within_budget(_train_argv(cfg, spec_row, split, cfg.seed + j, steps), run, None, _cli)
        return run

    def evaluated(run: Path, eval_steps: int | None) -> dict[str, Any]:
        print(f"\n[study] evaluating {run}" + (f" with {eval_steps} steps" if eval_steps else ""), flush=True)
        m = evaluate(run, steps=eval_steps, max_frames=cfg.max_eval_frames, seed=cfg.seed)
        return {**_summary(m), **_work(run)}

    if row.key == ALL_FOLDS.key:
        fold_row = next(r for r in ROWS if r.key == "fold")
        per_fold = []
        for spec in folds:
            key = "fold" if spec == fold_spec else f"fold-{spec.split('=')[1]}"
            per_fold.append(evaluated(trained(key, spec, fold_row), None))
        return {**_mean(per_fold), "folds": folds}
    seeds = range(max(cfg.seeds, 1))
    if row.key == "retarget":  # no training: detection + per-person calibration + IK on the fold's frames
        from dirigent.data import load_meta, make_split
        from dirigent.inference.retarget import evaluate_retarget

        meta = load_meta(cfg.data)
        return {
            **_summary(evaluate_retarget(meta, make_split(meta, fold_spec)[1])),
            "split": fold_spec,
            "keypoints": "detected",
            "calibration_s": 3.0,
        }
    if row.key == "retarget_fair":  # no training: a fit on the fold's training people, then IK on its frames
        from dirigent.data import load_meta, make_split
        from dirigent.inference.retarget_fit import deterministic_sd, evaluate_fair, fit_on_dataset

        meta = load_meta(cfg.data)
        train, test = make_split(meta, fold_spec)
        fit = fit_on_dataset(meta, train)
        fit.save(cfg.out / "rows" / "retarget_fair_fit.json")
        summary = _summary(evaluate_fair(meta, test, fit))
        return {**summary, "sd": deterministic_sd(), "split": fold_spec, "keypoints": "detected",
                "fit": fit.to_dict()}  # fmt: skip
    if row.reuse:
        return aggregate([evaluated(runs / run_name(row.reuse, j), row.eval_steps) for j in seeds])
    if row.split == "cross_task":
        return cross_task(cfg, row, trained)
    split = "random" if row.split == "random" else fold_spec
    per_seed = [evaluated(trained(row.key, split, row, j), row.eval_steps) for j in seeds]
    out = {**aggregate(per_seed), "split": split}
    if "--model.condition" in row.train:  # which keypoints a pose row drew: exact or a detector's
        out["keypoints"] = "detected" if "detected" in row.train else "exact (the simulator's)"
    return out


def _work(run: Path) -> dict[str, Any]:
    """Steps trained and training seconds of a run (its last checkpoint)."""
    from dirigent.training.budget import training_state

    state = training_state(run) or {}
    return {"steps": state.get("step"), "train_seconds": round(float(state.get("train_seconds", 0.0)), 1)}


def calibrate_steps(cfg: StudyConfig, fold_spec: str) -> dict[str, Any]:
    """This machine's training steps per minute for the `fold` row (a short run), -> steps for --minutes."""
    path = cfg.out / "rows" / "_calibration.json"
    if path.exists():
        return read_json(path)
    run = cfg.out / "runs" / "_calibration"
    fold_row = next(r for r in ROWS if r.key == "fold")
    minutes = min(1.0, max(cfg.minutes / 4, 0.25))
    print(f"\n[study] calibrating: the fold row's steps per minute ({minutes:g} min)", flush=True)
    train_within_budget(_train_argv(cfg, fold_row, fold_spec, cfg.seed, None), run, minutes, _cli)
    work = _work(run)
    rate = (work["steps"] or 0) / max(work["train_seconds"], 1e-9) * 60
    out = {
        "steps_per_minute": rate,
        "minutes": cfg.minutes,
        "steps_per_row": max(1, round(rate * cfg.minutes)),
        **work,
    }
    write_json_atomic(path, out)
    return out


def cross_task(cfg: StudyConfig, row: StudyRow, trained: Any) -> dict[str, Any]:
    """One model per task (train-task=<task>), evaluated on each other task separately; their mean."""
    from dirigent.data import load_meta
    from dirigent.evaluation.evaluate import evaluate

    tasks = load_meta(cfg.data).tasks
    if len(tasks) < 2:
        raise ValueError(f"{cfg.data}: the cross-task test needs at least 2 tasks, the dataset has {tasks}")
    per: dict[str, dict[str, Any]] = {}
    for source in tasks:
        run = trained(f"{row.key}-{source}", f"train-task={source}", row)
        for target in tasks:
            if target == source:
                continue
            print(f"\n[study] {row.key}: model of {source!r} on {target!r}", flush=True)
            m = evaluate(
                run,
                split=f"task={target}",
                max_frames=cfg.max_eval_frames,
                seed=cfg.seed,
                figures=False,
                write=False,
            )
            per[f"{source}->{target}"] = _summary(m)
    return {**_mean(list(per.values())), "split": "cross_task", "cross_task": per, "tasks": tasks}


def cross_task_md(result: dict[str, Any]) -> str:
    """The 4 x 3 table: rows = trained on, columns = tested on; cells: x / y / z error in mm."""
    tasks = result["tasks"]
    head = "| trained on \\ tested on | " + " | ".join(tasks) + " |"
    lines = [head, "|" + " --- |" * (len(tasks) + 1)]
    for source in tasks:
        cells = []
        for target in tasks:
            r = result["cross_task"].get(f"{source}->{target}")
            cells.append(
                "-" if r is None else " / ".join(f"{1000 * r['axis_error_m'][a]:.0f}" for a in "xyz")
            )
        lines.append(f"| {source} | " + " | ".join(cells) + " |")
    return (
        "\n".join(lines)
        + "\n\nCells: mean end-effector error along x / y / z (mm) on the tested task's frames.\n"
    )


def _table(results: dict[str, dict[str, Any]], rows: list[StudyRow]) -> list[list[str]]:
    from dirigent.evaluation.paper_numbers import ROWS as PAPER
    from dirigent.study_claims import fmt as fmt_sd

    out = []
    for row in rows:
        r, p = results[row.key], PAPER.get(row.paper)
        sd = r.get("sd", {})
        pose7 = fmt_sd(r["cartesian_mse_7"], sd.get("cartesian_mse_7")) if "cartesian_mse_7" in r else "-"
        ours = [
            fmt_sd(r["joint_mse"], sd.get("joint_mse")),
            fmt_sd(r["cartesian_mse"], sd.get("cartesian_mse")),
            pose7,
            *(fmt_sd(r["axis_error_m"][a], sd.get("axis_error_m", {}).get(a)) for a in "xyz"),
        ]
        paper = (
            ["-"] * 5
            if p is None
            else [f"{p.joint_loss:g}", f"{p.cartesian_loss:g}", *(f"{v:g}" for v in p.base_frame)]
        )
        out.append([row.key, row.paper if p is not None else f"({row.paper})", *ours, *paper])
    return out


AXES_NOTE = (
    "Axes: ours are NICOL's base frame (x forward from the robot, the depth its eye sees; y lateral; z up). "
    "The paper's text calls its x the up-down axis, y the reach and z the depth lost in 2D images, so its "
    "DIRI numbers are shown in our axes: its x column as our z and its z column as our x."
)
HEADER = ["row", "Table 1", "joint", "cart. (m²)", "cart. 7 values", "x (m)", "y (m)", "z (m)"]
HEADER += ["paper joint", "paper cart.", "paper x", "paper y", "paper z"]


def write_outputs(cfg: StudyConfig, rows: list[StudyRow], results: dict, info: dict[str, Any]) -> None:
    table = _table(results, rows)
    md = ["| " + " | ".join(HEADER) + " |", "|" + " --- |" * len(HEADER)]
    md += ["| " + " | ".join(cells) + " |" for cells in table]
    note = (
        f"{info['dataset']}; "
        + (f"fold rows hold out {info['fold_participant']}; " if info.get("fold_participant") else "")
        + f"the horopose row is HoRoPose-style (JointNet + FK keypoints), preset {cfg.baseline_preset}; "
        + "budget per trained model: "
        f"{info['budget']}; preset {cfg.preset}, seed {cfg.seed}. Ours: joint MSE of normalised actions, "
        "Cartesian MSE in m² (positions) and over the 7 values of section 3.3 (position in m + unit "
        "quaternion, mixed units), mean absolute end-effector distance per axis in m. "
        "Paper: Table 1, DIRI rows in our axes (its x and z swapped)."
    )
    skipped = "".join(f"\n- {k}: skipped ({why})" for k, why in info["skipped"])
    refs = info.get("references") or {}
    ref_rows = [
        [
            name,
            f"{r['joint_mse']:.4f}",
            f"{r['cartesian_mse']:.4f}",
            *(f"{r['axis_error_m'][a]:.4f}" for a in "xyz"),
        ]
        for name, r in refs.items()
    ]
    ref_head = [
        "reference (no images: labels, and exact keypoints for the floor)",
        "joint",
        "cart.",
        "x (m)",
        "y (m)",
        "z (m)",
    ]
    ref_md = ""
    if ref_rows:
        ref_md = "\n".join(
            ["", "| " + " | ".join(ref_head) + " |", "|" + " --- |" * len(ref_head)]
            + ["| " + " | ".join(c) + " |" for c in ref_rows]
        )
        ref_md += (
            "\n\nThe floor: what perfect perception of the person reaches (`dirigent sim difficulty`).\n"
            if any("floor" in k for k in refs)
            else "\n"
        )
    from dirigent.study_claims import check_claims, claims_md

    claims = check_claims(results)
    info["claims"] = claims
    work = [
        "| row | seeds | steps per run | training seconds per run | row wall minutes (train + eval) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        per = results[row.key].get("per_seed") or [results[row.key]]
        steps_ = ", ".join(str(r.get("steps", "-")) for r in per)
        secs = (
            ", ".join(f"{r['train_seconds']:.0f}" for r in per if r.get("train_seconds") is not None) or "-"
        )
        wall = results[row.key].get("wall_seconds")
        wall_ = "-" if wall is None else f"{wall / 60:.1f}"
        work.append(f"| {row.key} | {len(per)} | {steps_} | {secs} | {wall_} |")
    extra_md = "\n### Work per row\n\n" + "\n".join(work) + "\n"
    if info.get("wall_minutes_total") is not None:
        extra_md += (
            f"\nWall time of the whole study: {info['wall_minutes_total']:.1f} min (every row, the "
            "references and the step calibration, summed over interrupted runs) on "
            f"{info.get('cpu', 'this machine')}.\n"
        )
    if claims:
        extra_md += "\n### The paper's claims\n\n" + claims_md(claims)
    from dirigent.study_claims import separations, separations_md

    seps = separations(results, {row.key: row.paper for row in rows})
    info["separations"] = seps
    if seps:
        extra_md += "\n### Rows the paper separates by more than 2x\n\n" + separations_md(seps)
    extra_md += f"\n{AXES_NOTE}\n"
    cross = "".join(
        f"\n### {row.key}: cross-task errors\n\n{cross_task_md(results[row.key])}"
        for row in rows
        if "cross_task" in results.get(row.key, {})
    )
    write_text_atomic(
        cfg.out / "study.md", "\n".join(md) + f"\n{ref_md}\n{extra_md}{cross}\n{note}\n{skipped}\n"
    )
    write_json_atomic(cfg.out / "study.json", {"rows": results, "info": info, "config": to_dict(cfg)})
    cells = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in table)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in HEADER)
    page = (
        "<!doctype html><meta charset='utf-8'><title>DIRIGENt study</title>"
        "<style>body{font-family:sans-serif;margin:2em}td,th{border:1px solid #ccc;padding:4px 8px;"
        "text-align:right}td:nth-child(-n+2){text-align:left}table{border-collapse:collapse}</style>"
        f"<h1>DIRIGENt study: Table 1</h1><table><tr>{head}</tr>{cells}</table>"
        + (
            "<h2>References</h2><table><tr>"
            + "".join(f"<th>{html.escape(h)}</th>" for h in ref_head)
            + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in ref_rows)
            + "</table>"
            if ref_rows
            else ""
        )
        + f"<p>{html.escape(note)}</p>"
        + "".join(f"<p>{html.escape(k)}: skipped ({html.escape(w)})</p>" for k, w in info["skipped"])
    )
    write_text_atomic(cfg.out / "study.html", page)


def _mean_pose_row(joints: np.ndarray, ee: np.ndarray, train: np.ndarray, test: np.ndarray) -> dict[str, Any]:
    """What predicting the training frames' mean pose for every test frame scores (the paper's metrics)."""
    err = ee[test] - ee[train].mean(0)
    return {
        "n_frames": int(len(test)),
        "joint_mse": float(((joints[test] - joints[train].mean(0)) ** 2).mean()),
        "cartesian_mse": float((err**2).mean()),
        "axis_error_m": dict(zip("xyz", np.abs(err).reshape(-1, 3).mean(0).tolist(), strict=True)),
    }


def reference_rows(cfg: StudyConfig, meta: Any, fold_participant: str | None) -> dict[str, dict[str, Any]]:
    """Mean pose (any dataset) and the pose-oracle floor of `dirigent sim difficulty` (DIRI data with the
    simulator's exact keypoints) on the study's splits: every row is read against them. On EMIL data the
    splits are random 90:10 and, for the cross-task rows, each task's mean pose on each other task."""
    import torch

    from dirigent.data import make_split
    from dirigent.data.meta import dataset_robot

    robot = dataset_robot(meta)
    q = torch.as_tensor(np.array(meta.read_column("action"), dtype=np.float64))
    with torch.no_grad():
        ee = torch.cat([robot.forward_kinematics(c).position for c in q.split(8192)]).numpy()
        joints = robot.normalize(q).numpy()
    out: dict[str, dict[str, Any]] = {}
    splits = {"random 90:10": make_split(meta, "random", cfg.seed)[1]}
    if fold_participant is not None:
        splits = {
            f"fold ({fold_participant} unseen)": np.flatnonzero(meta.frame_participant == fold_participant),
            **splits,
        }
    for name, test in splits.items():
        train = np.setdiff1d(np.arange(meta.n_frames), test)
        out[f"mean pose, {name}"] = _mean_pose_row(joints, ee, train, test)
    if fold_participant is None and len(meta.tasks) > 1:
        pairs = [
            _mean_pose_row(
                joints, ee, np.flatnonzero(meta.frame_task == a), np.flatnonzero(meta.frame_task == b)
            )
            for a in meta.tasks
            for b in meta.tasks
            if a != b
        ]
        out["mean pose, cross-task (each task's on each other task)"] = _mean(pairs)
    if {KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY} <= set(meta.info["features"]):
        from dirigent.sim.difficulty import floor_rows, load_labels

        labels = load_labels(cfg.data)
        for name, test in splits.items():
            train = np.setdiff1d(np.arange(meta.n_frames), test)
            for key, r in floor_rows(labels, train, {name: test}).items():
                out[f"pose-oracle floor ({r['oracle']}), {key}"] = r
    return out


def study(cfg: StudyConfig) -> dict[str, dict[str, Any]]:
    """Run (or resume) the study; returns {row key: metrics}."""
    from dirigent.data import all_folds, load_meta

    t0 = time.time()
    meta = load_meta(cfg.data)
    emil = meta.robot == "nico"
    rows, skipped = select_rows(cfg.rows, set(meta.info["features"]), emil=emil)
    if not rows:
        raise ValueError(f"no study row runs on {cfg.data}: " + "; ".join(f"{k}: {w}" for k, w in skipped))
    people = meta.participants
    if not emil and not -len(people) <= cfg.fold < len(people):
        raise ValueError(f"--fold {cfg.fold}: {cfg.data} has {len(people)} participants")
    k = cfg.fold % len(people)
    fold_spec = f"fold={k}"
    folds = all_folds(meta)
    steps = cfg.steps_per_row if cfg.steps_per_row is not None else cfg.max_steps
    calibration = None
    if steps is None and cfg.minutes > 0:
        calibration = calibrate_steps(cfg, "random" if emil else fold_spec)
        steps = calibration["steps_per_row"]
    results: dict[str, dict[str, Any]] = {}
    for i, row in enumerate(rows, 1):
        done = cfg.out / "rows" / f"{row.key}.json"
        if done.exists():
            results[row.key] = read_json(done)
            print(f"[study] row {i}/{len(rows)}: {row.key}: done earlier ({done})", flush=True)
            continue
        print(f"\n[study] row {i}/{len(rows)}: {row.key} ({row.paper})", flush=True)
        t_row = time.time()
        results[row.key] = run_row(cfg, row, fold_spec, folds, steps)
        # an interrupted row's earlier wall time is lost; its runs' training seconds are not
        results[row.key]["wall_seconds"] = round(time.time() - t_row, 1)
        write_json_atomic(done, results[row.key])
    if steps is None:
        budget = f"{cfg.epochs} epochs per row"
    else:
        budget = f"{steps} steps per row" + (
            f" ({calibration['steps_per_minute']:.0f} steps/min measured here x {cfg.minutes:g} min)"
            if calibration
            else ""
        )
    if steps is not None and cfg.baseline_batch_size and any(r.baseline for r in rows):
        budget += (
            f" at batch {cfg.batch_size} (horopose: {baseline_steps(cfg, steps)} steps at its batch "
            f"{cfg.baseline_batch_size}, the same training samples)"
        )
    budget += f", {max(cfg.seeds, 1)} seed(s)"
    refs = cfg.out / "rows" / "_references.json"
    if not refs.exists():
        t_ref = time.time()
        write_json_atomic(refs, reference_rows(cfg, meta, None if emil else people[k]))
        write_json_atomic(cfg.out / "rows" / "_references_time.json", {"wall_seconds": time.time() - t_ref})
    ref_time = cfg.out / "rows" / "_references_time.json"
    from dirigent.utils.device import cpu_info, cpu_label

    cpu = cpu_info()
    wall = sum(r.get("wall_seconds") or 0.0 for r in results.values())
    wall += read_json(ref_time)["wall_seconds"] if ref_time.exists() else 0.0
    wall += (calibration or {}).get("train_seconds") or 0.0
    info = {
        "references": read_json(refs),
        "dataset": f"{meta.n_frames} frames of {len(people)} people in {cfg.data}",
        "fold_participant": None if emil else people[k],
        "budget": budget,
        "steps_per_row": steps,
        "calibration": calibration,
        "seeds": max(cfg.seeds, 1),
        "skipped": skipped,
        "minutes": round((time.time() - t0) / 60, 2),
        "wall_minutes_total": round(wall / 60, 2),
        "cpu": cpu_label(cpu),
        "study_preset": cfg.study_preset or None,
    }
    write_outputs(cfg, rows, results, info)
    print("\n" + (cfg.out / "study.md").read_text())
    print(f"study: {(cfg.out / 'study.html').resolve()}")
    return results


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    """The StudyConfig of the flags: a --study-preset's values first, then the flags given."""
    name = getattr(args, "study_preset", "") or ""
    if not name:
        return dataclass_from_args(StudyConfig, args)
    if name not in STUDY_PRESETS:
        raise ValueError(f"unknown --study-preset {name!r}; choose one of {sorted(STUDY_PRESETS)}")
    values = dict(STUDY_PRESETS[name])
    if "max_steps" in vars(args) or "minutes" in vars(args):  # the step flags given replace the preset's
        values.pop("steps_per_row", None)
    return dataclass_from_args(StudyConfig, args, base=StudyConfig(study_preset=name, **values))


def run(args: argparse.Namespace) -> int:
    try:
        study(config_from_args(args))
    except (ValueError, FileNotFoundError) as e:
        print(f"dirigent study: {e}", file=sys.stderr)
        return 2
    return 0
