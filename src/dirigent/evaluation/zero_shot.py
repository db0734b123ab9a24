"""Per-person scores of a model on recordings it never trained on, against the mean pose.

`person_scores(run, data, reference)`: each person's mean end-effector distance per axis (both arms), and
the same for the mean pose (`reference`: the mean end-effector positions of the people a comparable model
trains on; the demo's nine training people by default), and their ratio. A model that ignores the image
scores 1.0x; the issue bars are written in these ratios ("0.85x the mean pose on depth").
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

AXES = "xyz"


def end_effectors(data: str | Path, people: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(positions [frames, arms, 3] in m, participant name per frame) of a dataset's labels."""
    import torch

    from dirigent.data.meta import dataset_robot, load_meta

    meta = load_meta(data)
    actions = torch.tensor(np.stack(meta.read_column("action")), dtype=torch.float32)
    pos = dataset_robot(meta).forward_kinematics(actions).position.numpy()
    who = np.asarray(meta.frame_participant)
    if people is not None:
        keep = np.isin(who, people)
        return pos[keep], who[keep]
    return pos, who


def mean_pose(data: str | Path, people: list[str] | None = None) -> np.ndarray:
    """The mean end-effector positions [arms, 3] over `people`'s frames (all when None)."""
    pos, _ = end_effectors(data, people)
    if len(pos) == 0:
        raise ValueError(f"{data}: no frames of {people}")
    return pos.mean(axis=0)


def person_scores(
    run: str | Path,
    data: str | Path,
    reference: np.ndarray,
    max_frames: int | None = None,
    precision: str | None = None,
) -> dict[str, dict[str, Any]]:
    """person -> {n_frames, model_m {x,y,z}, mean_pose_m {x,y,z}, ratio {x,y,z}} on every frame of `data`."""
    from dirigent.evaluation.evaluate import evaluate

    metrics = evaluate(
        run, data, split="all", max_frames=max_frames, figures=False, write=False, precision=precision
    )
    pos, who = end_effectors(data)
    out: dict[str, dict[str, Any]] = {}
    for person, m in sorted(metrics["per_participant"].items()):
        err = np.abs(pos[who == person] - reference).reshape(-1, 3).mean(axis=0)
        model = {a: float(m["axis_error_m"][a]) for a in AXES}
        ref = dict(zip(AXES, err.tolist(), strict=True))
        out[person] = {
            "n_frames": int(m["n_frames"]),
            "model_m": model,
            "mean_pose_m": ref,
            "ratio": {a: model[a] / ref[a] for a in AXES},
        }
    return out


def average(rows: dict[str, dict[str, Any]], people: list[str]) -> dict[str, Any]:
    """Unweighted mean of `people`'s scores (each person counts once, as in the issue's bars)."""
    chosen = [rows[p] for p in people]
    out: dict[str, Any] = {"n_people": len(chosen)}
    for key in ("model_m", "mean_pose_m", "ratio"):
        out[key] = {a: float(np.mean([r[key][a] for r in chosen])) for a in AXES}
    return out


def markdown_table(rows: dict[str, dict[str, Any]], note: dict[str, str] | None = None) -> str:
    """| person | frames | x, y, z (mm) | mean pose x, y, z (mm) | ratio x, y, z |; x is depth."""
    lines = [
        "| person | frames | x (depth) mm | y (lateral) mm | z (height) mm | mean pose x / y / z mm "
        "| x / mean | y / mean | z / mean |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for person, r in rows.items():
        m, ref, q = r["model_m"], r["mean_pose_m"], r["ratio"]
        label = f"{person} ({note[person]})" if note and person in note else person
        frames = r.get("n_frames", r.get("n_people", ""))
        lines.append(
            f"| {label} | {frames} | {1e3 * m['x']:.0f} | {1e3 * m['y']:.0f} | {1e3 * m['z']:.0f} "
            f"| {1e3 * ref['x']:.0f} / {1e3 * ref['y']:.0f} / {1e3 * ref['z']:.0f} "
            f"| {q['x']:.2f}x | {q['y']:.2f}x | {q['z']:.2f}x |"
        )
    return "\n".join(lines) + "\n"
