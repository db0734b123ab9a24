"""`dirigent pretrain`: a NICOL model for people it has never seen, from many simulated bodies.

    dirigent pretrain --robot nicol --bodies 150 --out outputs/pretrain [--minutes M] [--preset small]

Stages, each resumable (a rerun continues where it stopped):
  1. bodies:    N simulated people (the Anny body model) of a phenotype seed that is neither the
                shipped ten people's nor one the new-person tests use;
  2. record:    each person imitating NICOL with the demo's protocol (15 Hz, 128 px), under a recording seed
                that is not the demo's (seed 0 plans the demo's robot motion, its unseen person's included);
  3. train:     one `dirigent train` run on all of them (split `random`);
  4. calibrate: the hold's familiarity statistics (`dirigent calibrate`), so `imitate` holds by default;
  5. score:     zero-shot on the ten default people (the demo's recording) and on new people of another
                phenotype seed, against the mean pose of the demo's nine training people;
  6. package:   OUT/model, a small run folder with the model card (README.md, Hugging Face front matter,
                the weights' sha256) and replay/ (20 of the bodies, for a fine-tune's rehearsal): what ships
                as `nicol-sim` (copy it to src/dirigent/pretrained/);
                OUT/summary.json holds the card's figures (a results record for the docs).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dirigent.pretrained import weights_sha256
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args, to_dict
from dirigent.utils.io import read_json, write_json_atomic

TEST_SEEDS = (0, 7, 8, 9)
"""Phenotype seeds the project's new-person figures and tests use (0: the shipped ten): pretraining on them
would leak."""
UNSEEN = "participant-09"
"""The demo's unseen person: the mean pose reference is that of the nine others."""
DEMO_SEED = 0
"""The demo's recording seed: its robot motion plans (the unseen person's too) must stay unseen."""


@dataclass
class PretrainConfig:
    out: Path = Path("outputs/pretrain")
    """Folder: bodies/, data/, run/, eval/ and model/ are written inside it."""
    robot: str = "nicol"
    """Robot: nicol (DIRI-style recordings from its eye camera), or a robot folder / spec from
    `dirigent robots import` (the same protocol with that robot's `sim:` setup)."""
    bodies: int = 150
    """Simulated people to build and record."""
    body_seed: int = 11
    """Their phenotype seed (not 0, 7, 8, 9: the shipped people and the new-person tests)."""
    recordings: int = 1
    """Recordings per person."""
    seconds: float = 20.0
    """Length of each recording (s), at the demo's 15 frames/s."""
    resolution: int = 128
    """Stored frame size (px), as the demo's."""
    seed: int = 5
    """Recording and training seed (not the demo's 0)."""
    preset: str = "small"
    """Model preset (the demo fine-tunes this network; small: 14 ms a frame on a 2-core Zen 3)."""
    recipe: str = "cpu"
    """Training recipe (dirigent/training/recipes.py)."""
    batch_size: int = 16
    """Training batch size."""
    steps: int = 9000
    """Optimizer steps (the cosine schedule's length)."""
    minutes: float | None = None
    """Training time budget in minutes (default: none, train the steps); a rerun resumes what is left."""
    eval_body_seed: int = 13
    """Phenotype seed of the new people the model card scores (never trained on)."""
    eval_bodies: int = 4
    """How many of them."""
    eval_seconds: float = 20.0
    """Length of each scoring recording (2 per person; the ten default people's as the demo's: 20 s)."""
    eval_seed: int = 3
    """Recording seed of the new people's recordings."""
    name: str = "nicol-sim"
    """The model's name in its card."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, PretrainConfig)


def _cli(argv: list[str]) -> None:
    from dirigent.cli import run_or_exit

    run_or_exit(argv, "pretrain")


def check(cfg: PretrainConfig) -> None:
    """Refuse settings that would leak the people or robot motion the project evaluates on."""
    if cfg.robot == "nico":
        raise ValueError("--robot nico: NICO's simulated data are EMIL's tasks, not people imitating it")
    if cfg.robot != "nicol":
        from dirigent.robots import load_robot
        from dirigent.robots.ik import robot_setup

        robot_setup(load_robot(cfg.robot))  # names what is missing (no such robot, no `sim:` section)
        if cfg.name == "nicol-sim":
            raise ValueError(f"--robot {cfg.robot}: give the model its own --name (nicol-sim is NICOL's)")
    for flag, seed in (("--body-seed", cfg.body_seed), ("--eval-body-seed", cfg.eval_body_seed)):
        if seed in TEST_SEEDS:
            raise ValueError(f"{flag} {seed} builds people the project tests on ({TEST_SEEDS}); pick another")
    if cfg.body_seed == cfg.eval_body_seed:
        raise ValueError("--eval-body-seed must differ from --body-seed: the scored people must be new")
    if DEMO_SEED in (cfg.seed, cfg.eval_seed):
        raise ValueError(f"seed {DEMO_SEED} replays the demo's robot motion plans; pick another")
    if cfg.eval_seed == cfg.seed:
        raise ValueError(
            "--eval-seed must differ from --seed: the new people would replay the training motion"
        )
    if cfg.bodies < 1 or cfg.eval_bodies < 1:
        raise ValueError("--bodies and --eval-bodies must be >= 1")


def build_bodies(folder: Path, count: int, seed: int, prefix: str) -> list[Path]:
    """The `count` people of phenotype `seed` (as `dirigent sim build-participants` makes them); those
    already in `folder` are kept, so an interrupted build continues."""
    from dirigent.sim.anny_build import random_specs
    from dirigent.utils.progress import progress

    record = folder / "bodies.json"  # a body depends on the count too (heights spread over it)
    want = {"count": count, "seed": seed, "prefix": prefix}
    if record.exists() and read_json(record) != want:
        raise ValueError(f"{record}: built with {read_json(record)}, not {want}; use another --out")
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(record, want)
    specs = random_specs(count, seed, prefix)
    paths = [folder / f"{s.name}.npz" for s in specs]
    todo = [(s, p) for s, p in zip(specs, paths, strict=True) if not p.exists()]
    if todo:
        from dirigent.sim.anny_build import build_participant, load_anny
        from dirigent.sim.participants import save_participant

        print(f"pretrain: building {len(todo)} of {count} people (seed {seed}) in {folder}", file=sys.stderr)
        model = load_anny()
        for spec, path in progress(todo, desc=f"bodies seed {seed}", unit="person"):
            save_participant(build_participant(spec, model), path)
    return paths


def record_argv(
    out: Path,
    count: int,
    recordings: int,
    seconds: float,
    res: int,
    seed: int,
    bodies: Path | None = None,
    robot: str = "nicol",
) -> list[str]:
    """The `dirigent sim record` line of the demo's protocol (15 Hz; the shipped people unless `bodies`)."""
    argv = ["sim", "record", "--out", str(out), "--participants", str(count),
            "--recordings", str(recordings), "--seconds", f"{seconds:g}", "--resolution", str(res),
            "--camera-fps", "15", "--seed", str(seed)]  # fmt: skip
    argv += ["--robot", str(robot)] if robot != "nicol" else []
    return argv + (["--participants-dir", str(bodies)] if bodies else [])


def record(
    out: Path, bodies: Path, count: int, recordings: int, seconds: float, res: int, seed: int, robot: str
) -> None:
    """`dirigent sim record` with the demo's protocol (it resumes finished recordings)."""
    _cli(record_argv(out, count, recordings, seconds, res, seed, bodies, robot))


def train(cfg: PretrainConfig, data: Path, run: Path) -> None:
    from dirigent.training.budget import train_within_budget, training_state

    state = training_state(run) or {}
    step = int(state.get("step") or 0)
    if step >= cfg.steps:
        return  # trained: a rerun goes on to the next stage
    if state.get("finished"):
        raise ValueError(f"{run}: finished at step {step}; --steps {cfg.steps} needs a new --out")

    argv = ["--data", str(data), "--split", "random", "--preset", cfg.preset, "--recipe", cfg.recipe,
            "--batch-size", str(cfg.batch_size), "--epochs", "100", "--max-steps", str(cfg.steps),
            "--schedule-steps", str(cfg.steps), "--seed", str(cfg.seed)]  # fmt: skip
    train_within_budget(argv, run, cfg.minutes, _cli)


def demo_recording(out: Path, seconds: float, resolution: int, robot: str = "nicol") -> Path:
    """The ten default people as `make demo` records them (seed 0, 2 recordings at 15 Hz; with seconds=20 and
    resolution=128 exactly the demo's frames)."""
    from dirigent.demo import DemoConfig

    d = DemoConfig()
    _cli(record_argv(out, d.participants, d.recordings, seconds, resolution, d.seed, robot=robot))
    return out


def score(cfg: PretrainConfig, run: Path) -> dict[str, Any]:
    """Zero-shot scores: the ten default people (participant-09 is the demo's unseen one) and the new people,
    each against the mean pose of the demo's nine training people. Cached in OUT/eval/zero_shot.json."""
    from dirigent.data import load_meta
    from dirigent.evaluation.zero_shot import average, mean_pose, person_scores

    ev = cfg.out / "eval"
    path = ev / "zero_shot.json"
    key = {"run": str(run), "weights_sha256": weights_sha256(run)}
    key.update({k: getattr(cfg, k) for k in ("eval_body_seed", "eval_bodies", "eval_seconds", "eval_seed")})
    key["resolution"] = cfg.resolution
    if path.exists() and read_json(path).get("key") == key:
        return read_json(path)
    default = demo_recording(ev / "default", cfg.eval_seconds, cfg.resolution, cfg.robot)
    people = load_meta(default).participants
    reference = mean_pose(default, [p for p in people if p != UNSEEN])
    bodies = ev / f"bodies-s{cfg.eval_body_seed}"
    build_bodies(bodies, cfg.eval_bodies, cfg.eval_body_seed, f"new-s{cfg.eval_body_seed}")
    new = ev / "new"
    record(new, bodies, cfg.eval_bodies, 2, cfg.eval_seconds, cfg.resolution, cfg.eval_seed, cfg.robot)
    rows_default = person_scores(run, default, reference)
    rows_new = person_scores(run, new, reference)
    result = {
        "key": key,
        "run": str(run),
        "reference": "mean end-effector pose of the demo's nine training people (participant-00..08)",
        "default_people": rows_default,
        "new_people": rows_new,
        "new_people_seed": cfg.eval_body_seed,
        "new_people_recording_seed": cfg.eval_seed,
        "new_people_average": average(rows_new, sorted(rows_new)),
    }
    write_json_atomic(path, result)
    return result


REGRESSION_SECONDS = 3.0
"""Length of the regression recording of one new body (tests/test_pretrained.py)."""


def regression(cfg: PretrainConfig, run: Path) -> dict[str, Any]:
    """The figure the shipped weights' regression test reproduces: the first new body, recorded briefly,
    scored in fp32 (mean end-effector distance per axis, m)."""
    from dirigent.data import load_meta
    from dirigent.evaluation.zero_shot import mean_pose, person_scores

    ev = cfg.out / "eval"
    one = ev / "regression-body"
    first = sorted((ev / f"bodies-s{cfg.eval_body_seed}").glob("*.npz"))[0]
    one.mkdir(parents=True, exist_ok=True)
    shutil.copy2(first, one / first.name)
    argv = record_argv(
        ev / "regression", 1, 1, REGRESSION_SECONDS, cfg.resolution, cfg.eval_seed, one, cfg.robot
    )
    _cli(argv)
    people = load_meta(ev / "default").participants
    reference = mean_pose(ev / "default", [p for p in people if p != UNSEEN])
    (person,) = person_scores(run, ev / "regression", reference, precision="fp32").values()
    shown = ["dirigent", *argv]
    shown[shown.index("--out") + 1], shown[shown.index("--participants-dir") + 1] = "DATA", "BODIES"
    if "--robot" in shown:  # a robot folder of this machine: the model's own copy where it is used
        shown[shown.index("--robot") + 1] = "ROBOT"
    return {"body": first.name, "command": " ".join(shown), "n_frames": person["n_frames"],
            "model_m": {a: round(v, 6) for a, v in person["model_m"].items()}}  # fmt: skip


def replay_flags(cfg: PretrainConfig) -> list[str]:
    """The pretraining `sim record` flags a fine-tune's replay records its bodies with (without --out,
    --participants and --participants-dir, which the replay sets)."""
    argv = record_argv(Path("OUT"), cfg.bodies, cfg.recordings, cfg.seconds, cfg.resolution, cfg.seed,
                       None, cfg.robot)[2:]  # fmt: skip
    drop = {"--out", "--participants"}
    return [a for i, a in enumerate(argv) if a not in drop and (i == 0 or argv[i - 1] not in drop)]


def package(
    cfg: PretrainConfig, run: Path, scores: dict[str, Any], info: dict[str, Any], bodies: list[Path]
) -> Path:
    """OUT/model: train_config.json, checkpoints/last/pretrained_model, confidence/, the model card and
    replay/ (the first REPLAY_BODIES bodies, for a fine-tune's rehearsal)."""
    from dirigent.pretrained.card import write_card
    from dirigent.pretrained.replay import REPLAY_BODIES, write_replay
    from dirigent.training.checkpoint import PRETRAINED, resolve_checkpoint

    dest = cfg.out / "model"
    tmp = cfg.out / ".model.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "checkpoints" / "last").mkdir(parents=True)
    shutil.copytree(resolve_checkpoint(run, "last") / PRETRAINED, tmp / "checkpoints" / "last" / PRETRAINED)
    saved = read_json(run / "train_config.json")  # no paths of the machine that trained it
    saved.update(data=None, out=cfg.name, init_from=None)
    write_json_atomic(tmp / "train_config.json", saved)
    if (run / "confidence").is_dir():
        shutil.copytree(run / "confidence", tmp / "confidence")
    write_card(tmp, cfg.name, scores, info)
    write_replay(tmp, bodies[:REPLAY_BODIES], replay_flags(cfg))
    old = cfg.out / ".model.old"
    shutil.rmtree(old, ignore_errors=True)
    if dest.exists():
        dest.rename(old)
    tmp.rename(dest)
    shutil.rmtree(old, ignore_errors=True)
    return dest


def pretrain(cfg: PretrainConfig) -> Path:
    """Run every stage (see the module docstring); returns OUT/model."""
    from dirigent.training.budget import training_state
    from dirigent.utils.device import cpu_info

    check(cfg)
    t0 = time.time()
    bodies, data, run = cfg.out / "bodies", cfg.out / "data", cfg.out / "run"
    body_files = build_bodies(bodies, cfg.bodies, cfg.body_seed, f"body-s{cfg.body_seed}")
    record(data, bodies, cfg.bodies, cfg.recordings, cfg.seconds, cfg.resolution, cfg.seed, cfg.robot)
    train(cfg, data, run)
    if not (run / "confidence" / "calibration.json").exists():
        _cli(["calibrate", "--run", str(run)])
    info_path = run / "pretrain_info.json"  # who trained it, when, on what: kept from the training's call
    sha = weights_sha256(run)
    if not info_path.exists() or read_json(info_path).get("weights_sha256") != sha:
        state = training_state(run) or {}
        write_json_atomic(info_path, {
            "weights_sha256": sha,
            "config": to_dict(cfg),
            "command": "dirigent pretrain " + " ".join(_flags(cfg)),
            "cpu": cpu_info(),
            "date": time.strftime("%Y-%m-%d"),
            "steps": state.get("step"),
            "train_minutes": round(float(state.get("train_seconds", 0.0)) / 60, 1),
            "frames": _frames(data),
        })  # fmt: skip
    scores = score(cfg, run)
    info = {**read_json(info_path), "regression": regression(cfg, run)}
    dest = package(cfg, run, scores, info, body_files)
    # what the docs' results record holds: python -m dirigent.utils.records pretrained OUT/summary.json ...
    write_json_atomic(cfg.out / "summary.json", {"info": info, "scores": scores})
    print(f"pretrain: {dest} ({(time.time() - t0) / 60:.1f} min this call); model card {dest / 'README.md'}")
    return dest


def _frames(data: Path) -> int:
    from dirigent.data import load_meta

    return int(load_meta(data).n_frames)


def _flags(cfg: PretrainConfig) -> list[str]:
    """The non-default flags of `cfg` (the command line that reproduces it)."""
    default, out = PretrainConfig(), []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if value != getattr(default, f.name) or f.name in ("robot", "bodies", "out"):
            out += [f"--{f.name.replace('_', '-')}", str(value)]
    return out


def run(args: argparse.Namespace) -> int:
    try:
        pretrain(dataclass_from_args(PretrainConfig, args))
    except (ValueError, FileNotFoundError, ImportError) as e:
        print(f"dirigent pretrain: {e}", file=sys.stderr)
        return 2
    return 0
