"""The `dirigent` command line.

Each subcommand lives next to the code it drives, in a module that defines
`configure(parser: argparse.ArgumentParser) -> None` and `run(args: argparse.Namespace) -> int | None`.
Modules are imported only when their command runs, so `dirigent --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# command path -> (module, one-line help). Nested commands are written "group sub".
COMMANDS: dict[str, tuple[str, str]] = {
    "robots show": ("dirigent.robots.cli", "Print a robot's action vector, limits and end effectors."),
    "robots draw": ("dirigent.robots.draw_cli", "Draw a robot in a few poses to a PNG."),
    "robots import": ("dirigent.robots.import_cli", "A robot folder (spec, URDF, meshes) from a URDF."),
    "data import": ("dirigent.data.import_cli", "Import a real recording (frames + joint log CSV)."),
    "data check": ("dirigent.data.check_cli", "Validate a dataset and print a summary."),
    "data detect-poses": ("dirigent.data.detect_poses", "Add a real pose detector's keypoints (BlazePose)."),
    "data upgrade": ("dirigent.data.upgrade", "Bring a dataset to the current layout (frames embedded)."),
    "data merge": ("dirigent.data.merge_cli", "Join `sim record --shard K/N` shards into one dataset."),
    "sim record": ("dirigent.sim.record_cli", "Record simulated DIRI-style demonstrations."),
    "sim preview": ("dirigent.sim.preview_cli", "Contact sheet: simulated people beside the robot pose."),
    "sim difficulty": (
        "dirigent.sim.difficulty_cli",
        "How hard a simulated dataset is: mean-pose and pose-oracle floors.",
    ),
    "sim build-participants": ("dirigent.sim.participants_cli", "Build new simulated people (needs extra)."),
    "train": ("dirigent.training.cli", "Train a DIRIGENt model."),
    "eval": ("dirigent.evaluation.cli", "Evaluate a trained run with the paper's metrics."),
    "predict": ("dirigent.inference.cli", "Predict joint values for images."),
    "imitate": ("dirigent.inference.imitate_cli", "Imitate a video, camera or frame folder: safe commands."),
    "calibrate": ("dirigent.training.calibrate_cli", "Fit when `imitate` holds still (unfamiliar scenes)."),
    "export": ("dirigent.inference.export", "Export a trained model to ONNX (and OpenVINO IR)."),
    "pretrain": ("dirigent.pretrain", "Pretrain on many simulated people: run folder + model card."),
    "demo": ("dirigent.demo", "The end-to-end demo: record, train, evaluate, report."),
    "study": ("dirigent.study", "The paper's Table 1: every row trained, evaluated, beside the paper."),
}


def _lazy_group(subparsers: argparse._SubParsersAction, cache: dict, name: str, help_: str):
    if name not in cache:
        p = subparsers.add_parser(name, help=help_)
        cache[name] = (p, p.add_subparsers(dest=f"{name}_command", metavar="COMMAND"))
    return cache[name][1]


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """Build the parser; only the module of the command named in `argv` is imported."""
    parser = argparse.ArgumentParser(prog="dirigent", description=__doc__.splitlines()[0])
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups: dict = {}
    words = [w for w in argv if not w.startswith("-")]
    for path, (module, help_) in COMMANDS.items():
        parts = path.split()
        if len(parts) == 1:
            sp = top.add_parser(parts[0], help=help_, description=help_)
        else:
            sub = _lazy_group(top, groups, parts[0], f"{parts[0]} commands")
            sp = sub.add_parser(parts[1], help=help_, description=help_)
        sp.set_defaults(_module=module)
        if words[: len(parts)] == parts:
            importlib.import_module(module).configure(sp)
    return parser


def run_or_exit(argv: list[str], caller: str) -> None:
    """Run one `dirigent` command inside a pipeline (`caller`): echo it; a failure stops the pipeline."""
    print("\n$ dirigent " + " ".join(argv), flush=True)
    code = main(argv)
    if code:
        raise SystemExit(f"dirigent {caller}: `dirigent {' '.join(argv)}` failed with exit code {code}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    module = getattr(args, "_module", None)
    if module is None:
        parser.print_help()
        return 2
    code = importlib.import_module(module).run(args)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
