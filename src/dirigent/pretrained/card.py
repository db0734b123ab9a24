"""The model card of a shipped model: README.md with Hugging Face front matter, written from the records.

The front matter carries what tools read (library, tags, licence, base data, metrics as a model-index, the
weights' sha256 that `dirigent.pretrained.verify` checks on load); the body says what the model was trained
on, by which command, on which CPU and when, and shows its zero-shot tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dirigent.utils.io import write_text_atomic

PAPER_FOLD10_M = {"x": 0.041, "y": 0.060, "z": 0.043}
"""The paper's DIRI fold 10 (an unseen person), in our axes (x depth, y lateral, z height; Table 1)."""


def _metrics(rows: dict[str, Any], prefix: str) -> list[dict[str, Any]]:
    out = []
    for axis, word in (("x", "depth"), ("y", "lateral"), ("z", "height")):
        out.append({"type": f"{prefix}_{word}_error_m", "value": round(rows["model_m"][axis], 4)})
        out.append({"type": f"{prefix}_{word}_vs_mean_pose", "value": round(rows["ratio"][axis], 3)})
    return out


def _robot(info: dict[str, Any]) -> Any:
    """The robot the model was pretrained for (a built-in name or the spec `dirigent pretrain` was given)."""
    from dirigent.robots import load_robot

    return load_robot(str(info["config"].get("robot", "nicol")))


def _shown(name: str) -> str:
    from dirigent.robots import BUILTIN

    return name.upper() if name in BUILTIN else name


def _robot_lines(robot: Any) -> tuple[str, str]:
    """(what goes in and out, a short name) of the card's first paragraph."""
    name = _shown(robot.name)
    hands = {arm: len(robot.hand_motor_indices(arm)) for arm in robot.arms}
    arms = {arm: len(robot.arm_joint_indices(arm)) for arm in robot.arms}
    if len(set(arms.values())) == 1 and len(set(hands.values())) == 1:
        a, h = next(iter(arms.values())), next(iter(hands.values()))
        parts = f"{len(robot.arms)} arms x ({a} arm joints + {h} hand motors)"
    else:
        parts = ", ".join(f"{arm}: {arms[arm]} arm joints + {hands[arm]} hand motors" for arm in robot.arms)
    return f"{name}'s {robot.n_actions} joint values ({parts})", name


def front_matter(name: str, scores: dict[str, Any], info: dict[str, Any], sha: str) -> dict[str, Any]:
    unseen = scores["default_people"]["participant-09"]
    robot = _robot(info).name
    task = {
        "type": "robotics",
        "name": f"imitating a person's arm pose ({_shown(robot)})",
    }
    return {
        "library_name": "dirigent",
        "license": "apache-2.0",
        "pipeline_tag": "robotics",
        "tags": ["robotics", "imitation", "diffusion", "humanoid", robot, "human-to-robot", "simulation"],
        "datasets": [
            f"dirigent-sim: {info['config']['bodies']} simulated people (phenotype seed "
            f"{info['config']['body_seed']}), recording seed {info['config']['seed']}"
        ],
        "weights_sha256": sha,
        "regression": info["regression"],
        "model-index": [
            {
                "name": name,
                "results": [
                    {
                        "task": task,
                        "dataset": {
                            "type": "dirigent-sim",
                            "name": "make demo's unseen person (participant-09)",
                        },
                        "metrics": _metrics(unseen, "participant_09"),
                    },
                    {
                        "task": task,
                        "dataset": {
                            "type": "dirigent-sim",
                            "name": f"new people of phenotype seed {scores['new_people_seed']}",
                        },
                        "metrics": _metrics(scores["new_people_average"], "new_people"),
                    },
                ],
            }
        ],
    }


def write_card(folder: Path, name: str, scores: dict[str, Any], info: dict[str, Any]) -> Path:
    """Write folder/README.md for the model in `folder` (checkpoints/last/pretrained_model)."""
    from dirigent.evaluation.zero_shot import markdown_table
    from dirigent.models.checkpoint import WEIGHTS_NAME, sha256
    from dirigent.pretrained import POLICY
    from dirigent.robots import BUILTIN
    from dirigent.utils.device import cpu_label

    sha = sha256(folder / POLICY / WEIGHTS_NAME)
    cfg = info["config"]
    reg = info["regression"]
    head = yaml.safe_dump(front_matter(name, scores, info, sha), sort_keys=False, width=120)
    default = scores["default_people"]
    note = {p: "make demo's unseen person" for p in default if p == "participant-09"}
    new = dict(scores["new_people"])
    new["average"] = scores["new_people_average"]
    paper = PAPER_FOLD10_M
    robot = _robot(info)
    values, shown = _robot_lines(robot)
    builtin = robot.name in BUILTIN
    eye = f"{shown}'s eye camera (`{robot.spec.camera_link}`)" if robot.spec.camera_link else "the camera"
    demo_flags = "" if builtin else "--robot ROBOT "
    robot_note = (
        ""
        if builtin
        else (
            f"\n\nThe robot travels with the weights (`{POLICY}/robot/`: spec, URDF and meshes, their\n"
            "sha256 in config.json). ROBOT below is that folder, or the same robot elsewhere (a fresh\n"
            "`dirigent robots import` of the same URDF with the same choices); `dirigent demo` picks this\n"
            "model for it by itself."
        )
    )
    text = f"""---
{head.strip()}
---

# {name}: DIRIGENt for {shown}, pretrained on {cfg["bodies"]} simulated people

One RGB frame of a person seen by {eye} in,
{values} out, so that {shown} takes the person's arm pose. A `{cfg["preset"]}` DIRIGENt network
(dirigent/models) trained on simulated people only: none of the ten people `make demo` records, none of
the phenotype seeds the project's tests use, and none of the demo's robot motion.{robot_note}

    from dirigent.inference import Imitator
    imitator = Imitator.from_pretrained("{name}")
    q = imitator("frame.jpg")          # np.float32 [{robot.n_actions}], inside {shown}'s joint limits

    dirigent imitate --run {name} --video person.mp4 --out outputs/imitate
    dirigent eval --run {name} --data DATASET --split all
    dirigent demo {demo_flags}--init-from {name}   # fine-tune on the demo's nine people

## Training

- Data: {cfg["bodies"]} people built with `dirigent sim build-participants` (Anny body model, phenotype seed
  {cfg["body_seed"]}), {cfg["recordings"]} recording(s) of {cfg["seconds"]:g} s each at 15 frames/s,
  {cfg["resolution"]} px, recording seed {cfg["seed"]}: {info["frames"]} frames.
- Command: `{info["command"]}`
- Training: preset `{cfg["preset"]}`, recipe `{cfg["recipe"]}`, batch {cfg["batch_size"]},
  {info["steps"]} steps in {info["train_minutes"]} min on {cpu_label(info["cpu"])}; {info["date"]}.
- Weights: `{POLICY}/{WEIGHTS_NAME}`, sha256 `{sha}` (checked on every load).

## Zero-shot: the ten default people

The demo's recording of its ten people (`make demo`'s protocol: seed 0, 2 x {cfg["eval_seconds"]:g} s
each), every frame, one denoising step. Mean end-effector distance per axis in {shown}'s frame (x: depth
from the camera, y: lateral, z: height), both arms; "mean pose" is a model that always answers the mean
pose of the demo's nine training people (participant-00..08): 1.00x means the image told the model
nothing.

{markdown_table(default, note)}
## Zero-shot: new people

{len(scores["new_people"])} people of phenotype seed {scores["new_people_seed"]} (never trained on), recorded
with seed {scores["new_people_recording_seed"]}, 2 x {cfg["eval_seconds"]:g} s each; the same reference.

{markdown_table(new)}
The paper's unseen person (DIRI fold 10, real people, Table 1): {1e3 * paper["x"]:.0f} /
{1e3 * paper["y"]:.0f} / {1e3 * paper["z"]:.0f} mm (x / y / z).

## Regression check

`tests/test_pretrained.py` records {reg["body"]} (tests/fixtures/bodies/) with `{reg["command"]}` and
scores the shipped weights on it (fp32): {1e3 * reg["model_m"]["x"]:.1f} / {1e3 * reg["model_m"]["y"]:.1f}
/ {1e3 * reg["model_m"]["z"]:.1f} mm (x / y / z), as the front matter's `regression` records.

## Limits

Simulated people and rooms only: on real camera frames, fine-tune on a few real recordings first
(`dirigent data import`, then `dirigent train --init-from {name}`). The hold (`confidence/`) was fitted on
the simulated training frames.
"""
    path = folder / "README.md"
    write_text_atomic(path, text)
    return path
