"""`evaluate(run_dir, ...)`: a run's checkpoint on its held-out split with the paper's metrics.

Writes RUN/metrics.json + metrics.md for the run's own split, default steps and `last`; another split,
step count or checkpoint writes a suffixed pair such as metrics_steps50.json instead (and metrics.json only if
there is none yet), so evaluations do not overwrite each other. Also RUN/figures/trajectory*.png and
RUN/report.html (every evaluation of the run).
"""

from __future__ import annotations

import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirigent.evaluation.figures import trajectory_figure
from dirigent.evaluation.metrics import EvalCollector
from dirigent.evaluation.report import metrics_markdown, write_report_html
from dirigent.utils.io import read_json, write_json_atomic, write_text_atomic
from dirigent.utils.progress import progress


@dataclass
class EvalConfig:
    run: Path | None = None
    """Run folder written by `dirigent train`, or a shipped model's name (nicol-sim)."""
    data: Path | None = None
    """Dataset folder (default: the one the run was trained on)."""
    split: str | None = None
    """Held-out split (default: the run's own, with exactly its saved held-out frames); `all` evaluates
    every frame (e.g. of another dataset, --data)."""
    steps: int | None = None
    """Denoising steps: 1 (the paper's default) or e.g. 50 (default: the model's inference_steps; the
    baseline ignores it)."""
    checkpoint: str = "last"
    """Checkpoint name under RUN/checkpoints (last, best, epoch-XXX) or a checkpoint folder."""
    batch_size: int = 32
    """Frames per forward pass."""
    max_frames: int | None = None
    """Evaluate at most this many held-out frames (evenly spaced; default all)."""
    device: str = "auto"
    """auto (cuda if available), cpu or cuda."""
    precision: str | None = None
    """Override the model's precision: auto, bf16 or fp32."""
    num_workers: int = 0
    """DataLoader worker processes."""
    cache: bool = True
    """Decode the frames once into the dataset's uint8 cache (DIR/cache/) and memory-map it."""
    seed: int = 0
    """Seed of the diffusion noise (the metrics are reproducible)."""
    figures: bool = True
    """Draw the trajectory figure and write report.html."""
    out: Path | None = None
    """Folder for metrics*.json, figures and report.html (default: the run folder; for a shipped model
    outputs/eval/NAME)."""


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", text).strip("-")


def output_suffix(split: str, run_split: str, steps: int, default_steps: int, checkpoint: str) -> str:
    """'' for the run's own split, default steps and `last`; else e.g. '_split-person-p2_steps50'."""
    parts = []
    if split != run_split:
        parts.append(f"split-{_slug(split)}")
    if steps != default_steps:
        parts.append(f"steps{steps}")
    if checkpoint != "last":
        parts.append(_slug(Path(checkpoint).name))
    return "".join(f"_{p}" for p in parts)


def _held_out(
    run_dir: Path, meta: Any, split: str, run_cfg: Any, max_frames: int | None
) -> tuple[np.ndarray, dict[str, Any]]:
    """Held-out indices for `split` (the run's saved ones for its own split, else recomputed), at most
    `max_frames` of them, evenly spaced."""
    from dirigent.data import make_split
    from dirigent.training.loop import SPLIT_FILE, evenly_spaced, index_hash

    info: dict[str, Any] = {"spec": split, "seed": run_cfg.seed}
    record_path = run_dir / SPLIT_FILE
    train = None
    same_data = run_cfg.data is not None and Path(run_cfg.data).resolve() == Path(meta.root).resolve()
    if split == "all":
        test = np.arange(meta.n_frames, dtype=np.int64)
        if same_data:
            train, _ = make_split(meta, run_cfg.split, run_cfg.seed)
        else:
            info["note"] = "dataset other than the run's: overlap with training not checked"
        info.update(source="all frames", test_sha256=index_hash(test))
    elif split == run_cfg.split and record_path.exists() and same_data:
        record = read_json(record_path)
        if int(record["dataset"]["n_frames"]) != meta.n_frames:
            raise ValueError(
                f"{record_path}: the run's split is over {record['dataset']['n_frames']} frames, "
                f"{meta.root} has {meta.n_frames}: evaluate on the dataset the run was trained on"
            )
        test = np.asarray(record["test_indices"], dtype=np.int64)
        if index_hash(test) != record["test_sha256"]:
            raise ValueError(f"{record_path}: test_indices do not match test_sha256 (file edited or damaged)")
        info.update(source=str(record_path), test_sha256=record["test_sha256"])
    else:
        _, test = make_split(meta, split, run_cfg.seed)
        if same_data:
            train, _ = make_split(meta, run_cfg.split, run_cfg.seed)
        else:  # another dataset: the run's split may name people or tasks it lacks
            info["note"] = "dataset other than the run's: overlap with training not checked"
        info.update(source="make_split", test_sha256=index_hash(test))
    if max_frames:
        test = evenly_spaced(test, max_frames)
    overlap = int(np.isin(test, train).sum()) if train is not None else 0
    if overlap:
        print(
            f"warning: {overlap} of the {len(test)} evaluated frames of split {split!r} were training "
            f"frames of the run (trained with split {run_cfg.split!r})",
            file=sys.stderr,
        )
    info["overlap_with_training"] = overlap
    return test, info


def evaluate(
    run_dir: str | Path,
    data_dir: str | Path | None = None,
    split: str | None = None,
    steps: int | None = None,
    checkpoint: str = "last",
    batch_size: int = 32,
    max_frames: int | None = None,
    device: str = "auto",
    precision: str | None = None,
    num_workers: int = 0,
    cache: bool = True,
    seed: int = 0,
    figures: bool = True,
    write: bool = True,
    out: str | Path | None = None,
    test_indices: np.ndarray | None = None,
) -> dict[str, Any]:
    """Evaluate a run (see the module docstring); returns the metrics dict that metrics*.json holds.
    `test_indices` evaluates exactly these frames of `data_dir` (labelled `split`)."""
    from torch.utils.data import DataLoader

    from dirigent.data import DiriDataset, load_meta
    from dirigent.models import BaselinePolicy, load_pretrained
    from dirigent.pretrained import name_of, resolve_run
    from dirigent.training.checkpoint import PRETRAINED, STATE, STATE_FILE, resolve_checkpoint
    from dirigent.training.config import dataset_kwargs, load_train_config
    from dirigent.utils.config import to_dict
    from dirigent.utils.device import default_device

    run_dir = resolve_run(run_dir)
    shipped = name_of(run_dir)
    out_dir = Path(out) if out is not None else Path("outputs/eval", shipped) if shipped else run_dir
    run_cfg = load_train_config(run_dir)
    data_dir = Path(data_dir) if data_dir is not None else None if shipped else run_cfg.data
    if data_dir is None:
        why = "a shipped model needs --data" if shipped else "train_config.json names none"
        raise ValueError(f"{run_dir}: no --data given and {why}")
    split = split or ("all" if shipped else run_cfg.split)  # a shipped model trained on none of D
    ckpt = resolve_checkpoint(run_dir, checkpoint)
    dev = default_device() if device == "auto" else torch.device(device)
    policy = load_pretrained(ckpt / PRETRAINED, device=dev, precision=precision)  # DIRIGENt or the baseline
    policy.robot.to(dev)
    cfg = policy.cfg
    default_steps = int(getattr(cfg, "inference_steps", 1))  # the baseline has no denoising steps
    steps = int(steps or default_steps)
    state_path = ckpt / STATE / STATE_FILE
    ck_state = read_json(state_path).get("training_state", {}) if state_path.exists() else {}
    checkpoint_info = {
        "name": checkpoint if not Path(checkpoint).is_dir() else ckpt.name,
        "path": str(ckpt),
        "epoch": ck_state.get("epoch"),
        "step": ck_state.get("step"),
        "finished": ck_state.get("finished"),
    }

    meta = load_meta(data_dir)
    if test_indices is None:
        test_idx, split_info = _held_out(run_dir, meta, split, run_cfg, max_frames)
    else:  # another run's held-out frames (the demo scores the model it fine-tunes on its own split)
        from dirigent.training.loop import index_hash

        test_idx = np.asarray(test_indices, dtype=np.int64)
        split_info = {"spec": split, "source": "given indices", "test_sha256": index_hash(test_idx)}
    if len(test_idx) == 0:
        raise ValueError(f"split {split!r} holds out no frames of {data_dir}")
    ds = DiriDataset(data_dir, test_idx, meta=meta, **dataset_kwargs(cfg, cache=cache))
    loader = DataLoader(
        ds, batch_size=batch_size, shuffle=False, num_workers=num_workers, pin_memory=dev.type == "cuda"
    )
    gen = torch.Generator(device=dev).manual_seed(seed)
    robot = policy.robot
    arm_joints = sorted(i for arm in robot.arms for i in robot.arm_joint_indices(arm))
    collector = EvalCollector(arm_names=list(robot.arms), arm_joint_indices=arm_joints)
    t0 = time.perf_counter()
    with torch.no_grad():
        for batch in progress(
            loader, desc=f"eval {split} ({steps} step{'s' if steps > 1 else ''})", unit="batch"
        ):
            batch = {k: v.to(dev) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            pred = policy.predict(batch, steps=steps, generator=gen).float()
            true = batch["action"].float()
            fk_pred, fk_true = policy.robot.forward_kinematics(pred), policy.robot.forward_kinematics(true)
            collector.add(  # joint errors in the robot's limits, whatever the model's normalisation
                policy.robot.normalize(pred),
                policy.robot.normalize(true),
                fk_pred.position,
                fk_true.position,
                batch["participant"],
                batch["episode_index"],
                batch["frame_index"],
                batch["index"],
                pred_quat=fk_pred.quaternion,
                true_quat=fk_true.quaternion,
            )
    seconds = time.perf_counter() - t0
    metrics = collector.metrics()
    metrics.update(
        run=str(run_dir),
        data=str(data_dir),
        split=split,
        split_info=split_info,
        steps=steps,
        checkpoint=checkpoint_info,
        model_kind="baseline" if isinstance(policy, BaselinePolicy) else "dirigent",
        model=to_dict(cfg),
        robot=policy.robot.name,
        seed=seed,
        device=str(dev),
        bf16=policy.bf16_enabled(),
        seconds=round(seconds, 3),
        frames_per_s=round(len(collector) / seconds, 2),
    )
    if not write:
        return metrics
    suffix = output_suffix(split, run_cfg.split, steps, default_steps, checkpoint)
    metrics["figures"] = []
    if figures:
        fig_rel = f"figures/trajectory{suffix}.png"
        drawn = trajectory_figure(
            collector.arrays(),
            collector.arm_names,
            out_dir / fig_rel,
            title=f"{run_dir.name} ({split}, {steps} step{'s' if steps > 1 else ''}): "
            "end-effector label vs prediction, normalised",
        )
        metrics["figures"].append(fig_rel)
        metrics["trajectory"] = {k: v for k, v in drawn.items() if k != "path"}
    names = [suffix]
    if suffix and not (out_dir / "metrics.json").exists():
        names.append("")  # a run always has a metrics.json; the run's default evaluation replaces it
    for s in names:
        write_json_atomic(out_dir / f"metrics{s}.json", metrics)
        write_text_atomic(out_dir / f"metrics{s}.md", metrics_markdown(metrics))
    if figures:
        write_report_html(out_dir)
    return metrics
