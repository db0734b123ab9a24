"""`dirigent train`: train a DIRIGENt model or the baseline (also `python -m dirigent.training.cli`, e.g.
under torchrun).

dirigent train --data DIR --out RUN [--split random|person=<id>|task=<name>|fold=<k>] [--epochs 20]
               [--recipe paper|cpu] [--batch-size 6] [--lr 1e-4] [--seed 0] [--resume] [--max-steps N]
               [--time-budget MIN]
               [--save-every-steps 500]
               [--preset paper|fast|cpu|tiny] [--model.<field> VALUE ...]
dirigent train --model-kind baseline --data DIR --out RUN [--preset paper|tiny] [--baseline.<field> VALUE ...]
torchrun --nproc-per-node=2 -m dirigent.training.cli --data DIR --out RUN ...

Ctrl-C (SIGINT) or SIGTERM: the current step finishes, checkpoints/last is written, and the command exits with
130 / 143; `--resume` continues from there.

A run that stops without a signal (finished, --max-steps, --time-budget) then gets its familiarity calibration
(RUN/confidence, as `dirigent calibrate`), so `dirigent imitate` holds still on unfamiliar scenes with no
extra step: `--calibrate-frames 3000`, `--calibrate-empty 24` size it, `--no-calibrate` skips it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from dirigent.training.config import CONFIG_FILE, TrainConfig, load_train_config
from dirigent.training.recipes import apply_recipe
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args

# Model fields that may change when a run is resumed (they do not change the weights' meaning).
RESUMABLE_MODEL_FIELDS = ("precision", "channels_last")
MODEL_PREFIXES = ("model__", "baseline__")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Train a DIRIGENt model, or with --model-kind baseline the HoRoPose-style baseline (Adam, batch 6, "
        "20 epochs, lr 1e-4 by default, as in the paper). Writes "
        "RUN/train_config.json, RUN/split.json, RUN/checkpoints/{last,epoch-XXX}/ and RUN/tb/. Multi-GPU / "
        "multi-node: run the same command under torchrun."
    )
    add_dataclass_arguments(parser, TrainConfig)
    parser.add_argument(
        "--no-calibrate",
        dest="calibrate",
        action="store_const",
        const=False,
        default=argparse.SUPPRESS,
        help="do not fit the hold's familiarity calibration at the end (same as --calibrate false)",
    )


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig of this invocation: defaults (or the preset, or the saved run config on --resume),
    overridden by the flags that were given."""
    from dirigent.models import BaselineConfig, DirigentConfig

    out = getattr(args, "out", None)
    resume = bool(getattr(args, "resume", False))
    preset = getattr(args, "preset", None)
    kind = getattr(args, "model_kind", None)
    if resume and out is not None and (Path(out) / CONFIG_FILE).exists():
        base = load_train_config(out)

        def differs(key: str) -> bool:  # a model flag given again with the saved value is no change
            section, field_ = key.split("__", 1)
            saved = getattr(getattr(base, section, None), field_, None)
            given = getattr(args, key)
            norm = lambda v: list(v) if isinstance(v, (list, tuple)) else v  # noqa: E731
            return norm(given) != norm(saved)

        changed = sorted(
            k.replace("__", ".")
            for k in vars(args)
            if k.startswith(MODEL_PREFIXES)
            and k.split("__", 1)[1] not in RESUMABLE_MODEL_FIELDS
            and differs(k)
        )
        if kind is not None and kind != base.model_kind:
            changed.append(f"--model-kind {kind}")
        if changed or (preset is not None and preset != base.preset):
            raise ValueError(
                f"{Path(out) / CONFIG_FILE}: the model of a run cannot change on --resume "
                f"(given: {changed or ['--preset ' + str(preset)]}); start a new --out instead"
            )
    elif kind == "baseline":
        # BaselineConfig.preset names its presets when given an unknown one
        baseline = BaselineConfig.preset(preset) if preset else BaselineConfig()
        base = TrainConfig(model_kind=kind, baseline=baseline)
    else:
        # DirigentConfig.preset names the presets when given an unknown one
        base = TrainConfig(model=DirigentConfig.preset(preset) if preset else DirigentConfig())
    recipe = getattr(args, "recipe", None)
    if recipe is not None and not (resume and out is not None and (Path(out) / CONFIG_FILE).exists()):
        base = apply_recipe(base, recipe)  # the recipe's values, then the flags given
    return dataclass_from_args(TrainConfig, args, base=base)


def run(args: argparse.Namespace) -> int:
    from dirigent.data.errors import DatasetError
    from dirigent.training.loop import train
    from dirigent.training.stop import exit_code

    try:
        cfg = config_from_args(args)
        cfg.validate()
    except ValueError as e:
        print(f"dirigent train: {e}", file=sys.stderr)
        return 2
    try:
        result = train(cfg)
    except (FileExistsError, FileNotFoundError, DatasetError) as e:
        print(f"dirigent train: {e}", file=sys.stderr)
        return 2
    if int(os.environ.get("RANK", "0")) == 0:
        print(
            f"{result.run_dir}: {result.stopped} at epoch {result.state.epoch}, step {result.state.step}",
            file=sys.stderr,
        )
        if not result.signum:
            calibrate_after_training(cfg, result.run_dir)
    return exit_code(result.signum) if result.signum else 0


def calibrate_after_training(cfg: TrainConfig, run_dir: Path) -> bool:
    """Fit RUN/confidence for the run just trained (`cfg.calibrate`); a run it cannot be fitted for keeps
    training's exit code and says why, and `dirigent imitate` then refuses it live without --no-hold."""
    from dirigent.inference.calibrate import CONFIDENCE_DIR

    folder = Path(run_dir) / CONFIDENCE_DIR
    stale = f"; {folder} is from earlier weights" if folder.is_dir() else ""
    if not cfg.calibrate:
        print(f"dirigent train: --no-calibrate: the hold is not calibrated{stale}", file=sys.stderr)
        return False
    if cfg.model_kind != "dirigent" or cfg.model.condition != "rgb":
        return False  # the familiarity is of the DIRIGENt network's image features
    from dirigent.training.calibrate_cli import calibrate_run

    print(f"dirigent train: calibrating the hold -> {folder}", file=sys.stderr)
    try:
        calibrate_run(
            Path(run_dir), Path(cfg.data), cfg.calibrate_frames, cfg.calibrate_empty, cfg.seed, sys.stderr
        )
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(
            f"dirigent train: the hold could not be calibrated ({e}){stale}; `dirigent imitate` on a camera "
            f"or with --zmq needs it, or --no-hold",
            file=sys.stderr,
        )
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dirigent train")
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
