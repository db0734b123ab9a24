"""`dirigent demo` (`make demo`): record a small simulated dataset, train, evaluate, write a report.

Stages, each resumable (a rerun reuses what is finished):
  1. `dirigent sim record`: ten simulated people imitating NICOL, seen by its left-eye camera.
  2. the shipped `nicol-sim` (pretrained on 150 other simulated people) scored as it comes on the held-out
     frames, then `dirigent train --init-from nicol-sim`: fine-tuned on every person but one (and 90% of
     their frames) within a time budget, `cpu` recipe, with half of its frames from 20 of nicol-sim's own
     bodies (recorded anew: `--replay`) and the run's weights 0.3 x the fine-tuned + 0.7 x the pretrained
     ones (`--wise-ft 0.3`), which keeps a new person's accuracy; the step count (the cosine schedule's
     horizon) comes from timing a few training steps here first. With `--init-from none`, trained from
     scratch instead: the preset chosen for this machine (`paper` on GPUs; `cpu` on CPUs, `small` on CPUs
     too slow for 5 epochs of `cpu` in the budget). Training ends by fitting the hold's calibration.
  3. `dirigent eval`: the paper's metrics on the held-out frames, split into people seen in training and the
     unseen person.
  4. a report folder: the metrics table beside the paper's numbers, the trajectory figure, and frames
     showing the person next to the robot in the predicted pose (index.html).
"""

from __future__ import annotations

import argparse
import html
import shutil
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.training.budget import train_within_budget
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args, to_dict
from dirigent.utils.io import read_json, write_json_atomic, write_text_atomic


@dataclass
class DemoConfig:
    out: Path = Path("outputs/demo")
    """Demo folder: data/, run/ and report/ are written inside it."""
    robot: str = "nicol"
    """The robot: nicol, or a robot folder / spec from `dirigent robots import` (its own simulated data, no
    paper rows in the report; fine-tuned from the shipped model for it if there is one, see --init-from)."""
    participants: int = 10
    """Simulated people to record; the last one is never seen in training."""
    recordings: int = 2
    """Recordings per person (each with its own stance and robot posture habits: two of 20 s generalised
    better to the unseen person than one of 40 s, benchmarks/learning_curve.py)."""
    seconds: float = 20.0
    """Length of each recording (s); at 15 frames/s this gives about 300 frames per recording."""
    camera_fps: float = 15.0
    """Camera frame rate (Hz) of the recordings (fewer frames per second of robot motion: 3 x 60 s at 3.33 Hz
    holds the same frames as 2 x 20 s at 15 Hz; README, "Sparser frames, more motion")."""
    resolution: int = 128
    """Stored frame size (px); the model sees its preset's image size (64 x 64; small128: 128 x 128)."""
    train_minutes: float | None = None
    """Training time budget (minutes) on this machine (default: 22 from scratch, FINETUNE_MINUTES when
    fine-tuning --init-from)."""
    epochs: int = 20
    """Upper bound on epochs (the step count from the calibration usually ends training first)."""
    preset: str = "auto"
    """Model preset: auto (paper on a GPU; on a CPU cpu, or small where cpu would get fewer than 5 epochs in
    the budget, from timing both here), small, small128 (small on 128 px frames), paper (the paper's network),
    cpu (FiLM noisy path, a quarter of the FLOPs), fast, predecessor or tiny."""
    recipe: str = "cpu"
    """Training recipe (dirigent/training/recipes.py): cpu (the best measured at CPU budgets) or paper."""
    batch_size: int | None = None
    """Training batch size (default: the recipe's; the paper: 6)."""
    lr: float | None = None
    """Peak learning rate (default: the recipe's; cpu: 5e-4)."""
    steps: int | None = None
    """Optimizer steps (default: what fits the time budget, from timing a few steps on this machine)."""
    seed: int = 0
    """Seed of the recording, split and training."""
    init_from: str | None = "auto"
    """Fine-tune from this run's weights and action normalisation (`dirigent train --init-from`): by default
    (`auto`) the shipped model pretrained for the robot (`nicol-sim` for NICOL, `g1-sim` for the G1 that
    `dirigent robots import example-robot-data:g1` writes; 150 simulated people of other phenotype seeds,
    scored zero-shot in the report first), else from scratch; a shipped name or run folder; or `none` to
    train from scratch. `--preset auto` then means that run's preset."""
    freeze_image_encoder: bool = False
    """With --init-from: keep that run's image encoder fixed (`dirigent train --freeze-image-encoder`)."""
    replay: bool = True
    """With --init-from a model that keeps replay bodies (nicol-sim's 20): record them with its pretraining
    protocol and mix their frames into half of the fine-tune's (`dirigent train --replay`), so it rehearses
    what the model learned instead of forgetting it."""
    wise_ft: float = 0.3
    """With --init-from: the run keeps this share of the fine-tuned weights, the rest the pretrained ones
    (`dirigent train --wise-ft`; 1: the fine-tuned weights). Replay + WiSE-FT kept new people's accuracy
    best at equal minutes; 0.3 is the largest share within 3 per cent of nicol-sim on new people
    (benchmarks/wise_alpha.py, docs/pretrained.md)."""
    report_frames: int = 6
    """Frames shown in the report (half from seen people, half from the unseen person)."""
    retarget: str = "auto"
    """The fair retargeting row (NICOL; `dirigent.inference.retarget_fit`: BlazePose + per-axis gains fitted
    on the training people + IK) on the unseen person: auto (when `dirigent data detect-poses --setup` made
    .venv-pose; `make demo` does), on (required) or off."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, DemoConfig)


def _cli(argv: list[str]) -> None:
    from dirigent.cli import run_or_exit

    run_or_exit(argv, "demo")


SCRATCH_MINUTES = 22.0
"""The training budget from scratch (the demo before 0.2.0)."""
FINETUNE_MINUTES = 8.0
"""The budget of fine-tuning `nicol-sim` (benchmarks/finetune.py compared the methods at this budget)."""

MIN_EPOCHS = 5.0
"""`--preset auto` on a CPU takes the `cpu` preset when it gets at least this many epochs in the budget, else
`small` (a third of its cost): on a first-generation Zen EPYC the cpu preset gets 2.9 epochs in 22 minutes, on
a Zen 3 EPYC 5.7 (README, "What `make demo` measured")."""


def auto_candidates(name: str) -> list[str]:
    """Presets to try in order (the first that fits MIN_EPOCHS wins, else the last): `auto` is paper on a
    GPU, cpu then small on a CPU."""
    if name != "auto":
        return [name]
    import torch

    return ["paper"] if torch.cuda.is_available() else ["cpu", "small"]


def choose_preset(name: str) -> str:
    """The preset `auto` means here before any timing (paper on a GPU, cpu on a CPU)."""
    return auto_candidates(name)[0]


def make_plan(cfg: DemoConfig, n_train: int) -> dict[str, Any]:
    """Preset, batch and step count for this machine: from `--steps`, or from timing training steps here
    (85% of the measured rate over the budget: data loading, validation and checkpoints take the rest)."""
    from dirigent.utils.device import cpu_info

    if cfg.steps:
        from dirigent.training.config import TrainConfig
        from dirigent.training.recipes import apply_recipe

        batch = cfg.batch_size or apply_recipe(TrainConfig(), cfg.recipe).batch_size
        plan = {"preset": choose_preset(cfg.preset), "recipe": cfg.recipe, "batch_size": batch}
        plan.update(
            samples_per_s=None, cpu=cpu_info(), steps=int(cfg.steps), epochs=cfg.steps * batch / n_train
        )
    else:
        tried = []
        for name in auto_candidates(cfg.preset):
            plan = calibrate(name, cfg.recipe, cfg.batch_size, robot=cfg.robot)
            samples = 0.85 * plan["samples_per_s"] * 60 * cfg.train_minutes
            plan.update(steps=max(int(samples / plan["batch_size"]), 1), epochs=samples / max(n_train, 1))
            tried.append({"preset": name, "samples_per_s": plan["samples_per_s"], "epochs": plan["epochs"]})
            if plan["epochs"] >= MIN_EPOCHS:
                break
        plan["tried"] = tried
    plan["requested"] = cfg.preset
    return plan


def _run_preset(run: Path) -> str:
    """The model preset a training run was made with (its train_config.json), for `--init-from`."""
    cfg_path = run / "train_config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(
            f"{cfg_path}: not found; with --init-from a folder that is not a `dirigent train` run, give the "
            "demo --preset (the network's)"
        )
    preset = read_json(cfg_path).get("preset")
    if not preset:
        raise ValueError(f"{cfg_path}: names no preset; give the demo --preset explicitly")
    return str(preset)


def calibrate(
    preset: str, recipe: str, batch_size: int | None, seconds: float = 20.0, robot: str = "nicol"
) -> dict[str, Any]:
    """Time training steps of this preset and recipe on random frames; returns samples/s and the batch."""
    import torch

    from dirigent.models import DirigentConfig, DirigentPolicy
    from dirigent.robots import load_robot
    from dirigent.training.augment import Augmenter
    from dirigent.training.config import TrainConfig
    from dirigent.training.recipes import apply_recipe
    from dirigent.utils.device import cpu_info

    cfg = apply_recipe(TrainConfig(model=DirigentConfig.preset(preset)), recipe)
    batch = batch_size or cfg.batch_size
    robot = load_robot(robot)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        policy = DirigentPolicy(cfg.model, robot).train()
        opt = torch.optim.Adam(policy.parameters(), lr=1e-5, fused=True)
        aug = Augmenter(cfg.augment, cfg.mirror, robot, 0)
        s = cfg.model.image_size
        data = {"image": torch.rand(batch, 3, s, s), "action": robot.sample(batch)}

        def step(k: int) -> None:
            loss, _ = policy.compute_loss(aug(data, k))
            loss.backward()
            opt.step()
            opt.zero_grad(set_to_none=True)

        for k in range(3):
            step(k)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds or n < 3:
            step(n)
            n += 1
        rate = n * batch / (time.perf_counter() - t0)
    return {"preset": preset, "recipe": recipe, "batch_size": batch, "samples_per_s": rate, "cpu": cpu_info()}


def _aggregate(per_participant: dict[str, Any], people: list[str]) -> dict[str, Any] | None:
    """Frame-weighted mean of per-participant metrics over `people`."""
    rows = [(per_participant[p], per_participant[p]["n_frames"]) for p in people if p in per_participant]
    if not rows:
        return None
    n = sum(w for _, w in rows)
    out: dict[str, Any] = {"n_frames": n}
    for key in ("joint_mse", "arm_joint_mse", "hand_mse", "cartesian_mse"):
        if all(key in r for r, _ in rows):
            out[key] = sum(r[key] * w for r, w in rows) / n
    out["axis_error_m"] = {a: sum(r["axis_error_m"][a] * w for r, w in rows) / n for a in "xyz"}
    return out


def _mean_pose_groups(meta: Any, run: Path, unseen: str) -> dict[str, dict[str, Any]]:
    """Reference rows: always answer the training frames' mean end-effector positions (a model that
    ignores the image). Anything that learned from the image must beat these."""
    import torch

    from dirigent.data.meta import dataset_robot
    from dirigent.training.loop import SPLIT_FILE

    actions = torch.tensor(np.stack(meta.read_column("action")), dtype=torch.float32)
    pos = dataset_robot(meta).forward_kinematics(actions).position.numpy()
    test = np.asarray(read_json(run / SPLIT_FILE)["test_indices"], dtype=np.int64)
    train = np.setdiff1d(np.arange(meta.n_frames), test)
    mean = pos[train].mean(axis=0)
    is_unseen = meta.frame_participant[test] == unseen
    out = {}
    for name, idx in (("seen people", test[~is_unseen]), (f"unseen person ({unseen})", test[is_unseen])):
        if len(idx):
            err = np.abs(pos[idx] - mean).reshape(-1, 3)
            out[f"reference, mean pose: {name}"] = {
                "n_frames": int(len(idx)),
                "cartesian_mse": float((err**2).mean()),
                "axis_error_m": dict(zip("xyz", err.mean(axis=0).tolist(), strict=True)),
            }
    return out


def _zero_shot_groups(cfg: DemoConfig, data: Path, meta: Any, split: str, unseen: str) -> dict[str, Any]:
    """Rows of the model the demo fine-tunes, as it comes (`--init-from`), on the demo's held-out frames
    (the split the training run makes: same spec, same seed). Cached in OUT/zero_shot.json."""
    from dirigent.data import make_split
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.pretrained import weights_sha256
    from dirigent.training.loop import index_hash

    path = cfg.out / "zero_shot.json"
    _, test = make_split(meta, split, cfg.seed)
    key = {"init_from": str(cfg.init_from), "weights_sha256": weights_sha256(cfg.init_from)}
    key["test_sha256"] = index_hash(test)
    if path.exists() and read_json(path).get("key") == key:
        return read_json(path)["groups"]
    m = evaluate(cfg.init_from, data, split=split, test_indices=test, figures=False, write=False)
    seen = [p for p in meta.participants if p != unseen]
    label = "pretrained, zero-shot"  # the model as it came, before the demo fine-tunes it
    groups = {
        f"{label}: held-out frames of seen people": _aggregate(m["per_participant"], seen),
        f"{label}: unseen person ({unseen})": _aggregate(m["per_participant"], [unseen]),
    }
    write_json_atomic(path, {"key": key, "groups": groups})
    return groups


def _oracle_groups(data: Path, meta: Any, run: Path, unseen: str) -> dict[str, dict[str, Any]]:
    """The pose-oracle floor rows (`dirigent sim difficulty`): what perfect perception of the person's
    exact keypoints reaches on the same split. Absent for data without the simulator's keypoints."""
    from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
    from dirigent.sim.difficulty import floor_rows, load_labels
    from dirigent.training.loop import SPLIT_FILE

    if not {KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY} <= set(meta.info["features"]):
        return {}
    labels = load_labels(data)
    test = np.asarray(read_json(run / SPLIT_FILE)["test_indices"], dtype=np.int64)
    train = np.setdiff1d(np.arange(meta.n_frames), test)
    is_unseen = meta.frame_participant[test] == unseen
    name = f"unseen person ({unseen})"
    rows = floor_rows(labels, train, {"seen people": test[~is_unseen], name: test[is_unseen]})
    out = {f"reference, pose-oracle floor ({r['oracle']}): {k}": r for k, r in rows.items()}
    # what a perfect 2D pose of the new person gives: the image networks' depth sits at about this level
    for k, r in floor_rows(labels, train, {name: test[is_unseen]}, depth=False).items():
        out[f"reference, pose oracle on 2D keypoints only ({r['oracle']}): {k}"] = r
    return out


def _metrics_table(groups: dict[str, dict[str, Any] | None], paper: bool = True) -> str:
    """The report's table; the paper's DIRI rows only where they apply (`paper`: NICOL)."""
    from dirigent.evaluation.paper_numbers import TABLE1

    lines = [
        "| evaluation | frames | joint MSE | Cartesian MSE (ours: m², paper: unit not stated) "
        "| x (m) | y (m) | z (m) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, m in groups.items():
        if m is None:
            continue
        ax = m["axis_error_m"]
        joint = f"{m['joint_mse']:.4f}" if "joint_mse" in m else ""
        lines.append(
            f"| {name} | {m['n_frames']} | {joint} | {m['cartesian_mse']:.4f} "
            f"| {ax['x']:.3f} | {ax['y']:.3f} | {ax['z']:.3f} |"
        )
    for row in TABLE1 if paper else ():
        if row.name in ("DIRI random 90:10", "DIRI fold 10", "DIRI average from all folds"):
            lines.append(
                f"| paper: {row.name} | | {row.joint_loss} | {row.cartesian_loss} "
                "| " + " | ".join(f"{v:g}" for v in row.base_frame) + " |"
            )
    return "\n".join(lines) + "\n"


def _frames_figure(run: Path, data: Path, indices: np.ndarray, unseen: str, path: Path) -> None:
    """Each chosen frame beside NICOL drawn in the predicted pose (and the pose the person imitated)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dirigent.data import load_meta
    from dirigent.inference import Imitator
    from dirigent.robots.draw import draw_robot

    meta = load_meta(data)
    imitator = Imitator.from_pretrained(run)
    robot = imitator.policy.robot
    actions = meta.read_column("action")
    n = len(indices)
    cols = min(n, 3)  # three (frame, robot) pairs per row
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(4.4 * cols, 2.4 * rows))
    for k, idx in enumerate(indices):
        image = meta.image(int(idx))
        pred = imitator(image)
        person = meta.frame_participant[idx]
        ax = fig.add_subplot(rows, 2 * cols, 2 * k + 1)
        ax.imshow(image)
        ax.set_axis_off()
        tag = "unseen person" if person == unseen else "seen, held-out frame"
        ax.set_title(f"{person}\n({tag}), frame {int(meta.frame_index[idx])}", fontsize=8)
        ax3 = fig.add_subplot(rows, 2 * cols, 2 * k + 2, projection="3d")
        label = np.array(actions[idx], dtype=np.float32)
        draw_robot(ax3, robot, label, color="0.6", label="pose the person imitated")
        draw_robot(ax3, robot, pred, color="tab:red", label="DIRIGENt prediction")
        ax3.view_init(elev=15, azim=200)  # from behind NICOL, roughly its camera's view
        ax3.tick_params(labelsize=6)
        if k == 0:
            ax3.legend(loc="upper left", fontsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _index_html(report: Path, table_md: str, info: dict[str, Any]) -> None:
    rows = [r for r in table_md.strip().splitlines() if not r.startswith("| ---")]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cells[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in cells[1:])
    figures = "".join(
        f'<h2>{html.escape(title)}</h2><img src="{html.escape(name)}" style="max-width:100%">'
        for title, name in info["figures"]
    )
    paper_note = (
        "The paper's rows are from its Table 1 (real DIRI data of NICOL, 20 epochs on a GPU), its x "
        "(up-down) and z (depth) swapped into our axes; ours come from a small simulated dataset and a "
        "short CPU training, so they show the pipeline, not the paper's scale."
        if info.get("paper", True)
        else "The paper has no rows for this robot (its numbers are NICOL's): the reference rows are the bar."
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>DIRIGENt demo report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}</style></head><body>
<h1>DIRIGENt demo</h1>
<p>{html.escape(info["summary"])}</p>
<table><tr>{head}</tr>{body}</table>
<p>Joint MSE: mean squared error of the actions normalised to [-1, 1] by the joint limits.
Cartesian MSE: mean squared end-effector position error in m². x, y, z: mean absolute end-effector
distance per axis in metres, averaged over both arms, in {html.escape(info.get("robot", "nicol"))}'s base
frame (x forward: the depth the camera sees; y lateral; z up). {paper_note}
The reference rows answer the training frames' mean pose for every image: a model that learned from the
images must beat them. The pose-oracle
floor rows are what a small model on the simulator's exact keypoints of the person reaches on the same
split (`dirigent sim difficulty`): perfect perception, the human imitation error left in; the 2D-only row
is the same from the keypoints' image positions alone, without their depths.</p>
{figures}
</body></html>
"""
    write_text_atomic(report / "index.html", page)


def _replay_flags(cfg: DemoConfig) -> list[str]:
    """Record --init-from's replay bodies (resumable) and return the `dirigent train` flags that mix them
    in; none without --init-from, with --no-replay, or for a model that keeps no bodies."""
    if not cfg.init_from or not cfg.replay:
        return []
    from dirigent.pretrained import resolve_run
    from dirigent.pretrained.replay import replay_record_argv, replay_source

    source = replay_source(resolve_run(cfg.init_from))
    if source is None:
        print(f"demo: {cfg.init_from} keeps no replay bodies; fine-tuning without replay", file=sys.stderr)
        return []
    out = cfg.out / "replay-data"
    _cli(replay_record_argv(source, out, cfg.robot))
    return ["--replay", str(out), "--replay-fraction", "0.5"]


def _model_for_robot(cfg: DemoConfig) -> DemoConfig:
    """`--init-from auto`: the shipped model pretrained for the robot, else from scratch (said)."""
    from dirigent.pretrained import for_robot, why_not
    from dirigent.robots import BUILTIN

    if cfg.init_from != "auto":
        return cfg
    name = for_robot(cfg.robot)
    if name is None:
        near = why_not(cfg.robot)
        pretrain = f" `dirigent pretrain --robot {cfg.robot}` makes one (45 min on a 2-core CPU)"
        hint = "" if cfg.robot in BUILTIN else pretrain + ", then give it as --init-from."
        print(f"demo: no shipped model is pretrained for robot {cfg.robot}"
              f"{f' ({near})' if near else ''}; training from scratch.{hint}", file=sys.stderr)  # fmt: skip
    return replace(cfg, init_from=name)


def _robot_of_model(cfg: DemoConfig) -> DemoConfig:
    """A model of another robot is refused before anything is recorded; one whose robot equals this one
    only to FLOAT_TOLERANCE records with its own copy, which it accepts."""
    from dirigent.pretrained import FLOAT_TOLERANCE, robot_copy, robot_match

    match = robot_match(cfg.init_from, cfg.robot)
    if match is None:
        raise ValueError(
            f"--init-from {cfg.init_from} was trained for another robot than --robot {cfg.robot} (or "
            "another version of it): give a model of this robot, or --init-from none"
        )
    if match == "close":
        copy = robot_copy(cfg.init_from)
        print(f"demo: robot {cfg.robot} is {cfg.init_from}'s robot with numbers within {FLOAT_TOLERANCE:g} "
              f"(not byte for byte); recording with its copy {copy}, which the run then carries: use the run "
              "without --robot", file=sys.stderr)  # fmt: skip
        cfg = replace(cfg, robot=str(copy))
    return cfg


def demo(cfg: DemoConfig) -> Path:
    """Run the demo; returns the report folder."""
    from dirigent.utils.device import cpu_label

    t0 = time.time()
    if str(cfg.init_from).lower() in ("none", ""):
        cfg = replace(cfg, init_from=None)
    cfg = _model_for_robot(cfg)
    if cfg.train_minutes is None:
        cfg = replace(cfg, train_minutes=FINETUNE_MINUTES if cfg.init_from else SCRATCH_MINUTES)
    if cfg.init_from and cfg.preset == "auto":  # before recording: a wrong folder fails at once
        from dirigent.pretrained import resolve_run

        cfg = replace(cfg, preset=_run_preset(resolve_run(cfg.init_from)))
    if cfg.init_from:
        cfg = _robot_of_model(cfg)
    data, run, report = cfg.out / "data", cfg.out / "run", cfg.out / "report"
    _cli(
        [
            "sim",
            "record",
            "--out",
            str(data),
            "--participants",
            str(cfg.participants),
            "--recordings",
            str(cfg.recordings),
            "--seconds",
            str(cfg.seconds),
            "--resolution",
            str(cfg.resolution),
            "--camera-fps",
            str(cfg.camera_fps),
            "--seed",
            str(cfg.seed),
        ]
        + (["--robot", str(cfg.robot)] if cfg.robot != "nicol" else [])
    )

    from dirigent.data import load_meta

    meta = load_meta(data)
    unseen = meta.participants[-1]
    split = f"person={unseen}+random"
    n_train = int(0.9 * int((meta.frame_participant != unseen).sum()))  # the split's +random keeps 90%
    plan_path = cfg.out / "plan.json"  # the step count stays fixed when an interrupted demo continues
    plan = read_json(plan_path) if plan_path.exists() else None
    if plan is None or (plan.get("requested", plan["preset"]), plan["recipe"]) != (cfg.preset, cfg.recipe):
        plan = make_plan(cfg, n_train)
        write_json_atomic(plan_path, plan)
    preset = plan["preset"]
    rate = f"{plan['samples_per_s']:.1f} samples/s measured" if plan["samples_per_s"] else "steps given"
    rate += (f", {plan['epochs']:.1f} epochs" if "epochs" in plan else "") + "".join(
        f"; {t['preset']}: {t['epochs']:.1f} epochs" for t in plan.get("tried", [])[:-1]
    )
    print(
        f"demo: preset {preset}, recipe {cfg.recipe}, batch {plan['batch_size']}, {plan['steps']} steps "
        f"({rate} on {plan['cpu']['model']}, {plan['cpu']['isa']})",
        file=sys.stderr,
    )
    train = [
        "--data",
        str(data),
        "--split",
        split,
        "--preset",
        preset,
        "--recipe",
        cfg.recipe,
        "--epochs",
        str(cfg.epochs),
        "--batch-size",
        str(plan["batch_size"]),
        "--max-steps",
        str(plan["steps"]),
        "--schedule-steps",
        str(plan["steps"]),
        "--seed",
        str(cfg.seed),
    ] + (["--init-from", str(cfg.init_from)] if cfg.init_from else [])
    train += ["--freeze-image-encoder"] if cfg.freeze_image_encoder else []
    train += _replay_flags(cfg)
    train += ["--wise-ft", f"{cfg.wise_ft:g}"] if cfg.init_from and cfg.wise_ft < 1 else []
    train += ["--lr", f"{cfg.lr:g}"] if cfg.lr else []
    zero_shot = _zero_shot_groups(cfg, data, meta, split, unseen) if cfg.init_from else {}
    # An interrupted demo continues with what is left of its time budget; a spent budget is done.
    train_within_budget(train, run, cfg.train_minutes, _cli)
    _cli(["eval", "--run", str(run)])

    metrics = read_json(run / "metrics.json")
    seen_people = [p for p in meta.participants if p != unseen]
    groups = {  # "ours": the demo's run (fine-tuned from --init-from when given)
        "ours: held-out frames of seen people": _aggregate(metrics["per_participant"], seen_people),
        f"ours: unseen person ({unseen})": _aggregate(metrics["per_participant"], [unseen]),
    }
    groups.update(zero_shot)
    groups.update(_mean_pose_groups(meta, run, unseen))
    groups.update(_oracle_groups(data, meta, run, unseen))
    paper = meta.robot == "nicol"
    from dirigent.inference.retarget_report import demo_groups, demo_verdicts

    groups.update(demo_groups(cfg.out, data, meta, unseen, cfg.retarget if paper else "off"))
    table = _metrics_table(groups, paper=paper)
    report.mkdir(parents=True, exist_ok=True)
    write_text_atomic(report / "metrics.md", table)
    figures = []
    for png in sorted((run / "figures").glob("*.png")):
        shutil.copy2(png, report / png.name)
        figures.append((f"End-effector trajectory ({png.stem})", png.name))

    from dirigent.training.loop import SPLIT_FILE

    test = np.asarray(read_json(run / SPLIT_FILE)["test_indices"], dtype=np.int64)
    rng = np.random.default_rng(cfg.seed)
    is_unseen = meta.frame_participant[test] == unseen
    k = max(cfg.report_frames // 2, 1)
    picks = [
        rng.choice(test[~is_unseen], size=min(k, int((~is_unseen).sum())), replace=False),
        rng.choice(test[is_unseen], size=min(k, int(is_unseen.sum())), replace=False),
    ]
    _frames_figure(run, data, np.sort(np.concatenate(picks)), unseen, report / "frames.png")
    figures.insert(0, (f"The person (left) and {meta.robot} in the predicted pose (right)", "frames.png"))
    minutes = (time.time() - t0) / 60
    summary = (
        f"{meta.n_frames} simulated frames of {len(meta.participants)} people; "
        + (f"{cfg.init_from} fine-tuned{_method(train)} on " if cfg.init_from else "trained on ")
        + f"{len(seen_people)} of them (split {split}, preset {preset}, recipe {cfg.recipe}, "
        f"{metrics['checkpoint']['step']} steps of batch {plan['batch_size']}, budget {cfg.train_minutes:g} "
        f"min), evaluated with {metrics['steps']} denoising step(s). Machine: {cpu_label(plan['cpu'])}. "
        f"Whole demo: {minutes:.1f} min."
    ) + "".join(f" {v}" for v in demo_verdicts(groups, unseen))
    write_json_atomic(
        report / "metrics.json",
        {
            "groups": groups,
            "run_metrics": metrics,
            "demo": to_dict(cfg),
            "plan": plan,
            "robot": meta.robot,
            "minutes": round(minutes, 1),
        },
    )
    _index_html(report, table, {"summary": summary, "figures": figures, "robot": meta.robot, "paper": paper})
    print("\n" + table)
    print(summary)
    print(f"\nreport: {(report / 'index.html').resolve()}")
    return report


def _method(train: list[str]) -> str:
    """How the `dirigent train` line fine-tunes, for the report's summary."""
    parts = (["replaying its own bodies"] if "--replay" in train else []) + (
        [f"WiSE-FT {train[train.index('--wise-ft') + 1]}"] if "--wise-ft" in train else []
    )
    return f" ({', '.join(parts)})" if parts else ""


def run(args: argparse.Namespace) -> int:
    try:
        demo(dataclass_from_args(DemoConfig, args))
    except (ValueError, FileNotFoundError) as e:
        print(f"dirigent demo: {e}", file=sys.stderr)
        return 2
    return 0
