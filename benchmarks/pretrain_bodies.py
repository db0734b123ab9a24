"""Pretraining on simulated people only, for `dirigent demo --init-from`: many bodies of another phenotype
seed (none of the ten default people, none of the seeds the new-person tests use), recorded with the demo's
protocol under their own recording seed, and one `dirigent train` run on all of them.

    .venv/bin/pip install -e ".[participants]"      # Anny, for `dirigent sim build-participants`
    .venv/bin/python benchmarks/pretrain_bodies.py --out outputs/pretrain --bodies 150 --body-seed 11
    dirigent demo --out outputs/demo_ft --init-from outputs/pretrain/run

Flags after `--` go to `dirigent train` as they are (e.g. `-- --model.aux-depth 3`).

Writes OUT/bodies (`dirigent sim build-participants`; or give `--bodies-dir`), OUT/data (`dirigent sim
record`) and OUT/run (`dirigent train`, split `random`). Every step resumes where it stopped. The demo's
unseen person, participant-09, and its robot motion are in none of it: the bodies come from another seed
and the recordings from another recording seed (the demo records with seed 0, whose robot motion plans
for participant index 0-9 are the demo's own).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("DIRIGENT_PROGRESS", "1")

TEST_SEEDS = (0, 7, 8, 9)
"""Phenotype seeds the new-person figures use (0: the shipped ten): pretraining on them would leak."""


def commands(args: argparse.Namespace) -> list[list[str]]:
    """The `dirigent` command lines this pretraining runs, in order."""
    bodies = Path(args.bodies_dir or args.out / "bodies")
    have = len(list(bodies.glob("*.npz")))
    cmds = []
    if args.bodies_dir is None and have < args.bodies:
        cmds.append(["sim", "build-participants", "--out", str(bodies), "--count", str(args.bodies),
                     "--seed", str(args.body_seed), "--prefix", f"body-s{args.body_seed}"])  # fmt: skip
    n = args.bodies if args.bodies_dir is None else have
    cmds.append(["sim", "record", "--out", str(args.out / "data"), "--participants", str(n),
                 "--participants-dir", str(bodies), "--recordings", str(args.recordings),
                 "--seconds", str(args.seconds), "--resolution", "128",
                 "--seed", str(args.seed)])  # fmt: skip
    cmds.append(["train", "--data", str(args.out / "data"), "--split", "random", "--preset", args.preset,
                 "--recipe", args.recipe, "--batch-size", str(args.batch_size), "--epochs", "100",
                 "--max-steps", str(args.steps), "--schedule-steps", str(args.steps),
                 "--time-budget", str(args.minutes), "--seed", str(args.seed),
                 "--out", str(args.out / "run"), *args.train_args])  # fmt: skip
    return cmds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/pretrain"))
    ap.add_argument("--bodies", type=int, default=150, help="simulated people to build and record")
    ap.add_argument("--body-seed", type=int, default=11, help=f"their phenotype seed (not {TEST_SEEDS})")
    ap.add_argument("--bodies-dir", type=Path, default=None, help="use these participant files, build none")
    ap.add_argument("--recordings", type=int, default=1, help="per person")
    ap.add_argument("--seconds", type=float, default=20.0, help="per recording")
    ap.add_argument("--seed", type=int, default=5, help="recording and training seed (not the demo's 0)")
    ap.add_argument("--preset", default="small", help="model preset; the demo fine-tunes this network")
    ap.add_argument("--recipe", default="cpu")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--steps", type=int, default=9000, help="optimizer steps (the schedule's length)")
    ap.add_argument("--minutes", type=float, default=30.0, help="training time budget")
    ap.add_argument("train_args", nargs="*", help="after --: more `dirigent train` flags")
    args = ap.parse_args(argv)
    if args.bodies_dir is None and args.body_seed in TEST_SEEDS:
        ap.error(f"--body-seed {args.body_seed} builds people the README tests on; pick another seed")
    if args.seed == 0:
        ap.error("--seed 0 replays the demo's robot motion plans (its unseen person's too); pick another")
    if args.bodies_dir is not None and not list(args.bodies_dir.glob("*.npz")):
        ap.error(f"--bodies-dir {args.bodies_dir}: no participant .npz files there")

    from dirigent.cli import main as cli

    for cmd in commands(args):
        print("dirigent " + " ".join(cmd), file=sys.stderr, flush=True)
        rc = cli(cmd)
        if rc:
            return rc
    print(f"pretrained: {args.out / 'run'}; fine-tune with `dirigent demo --init-from {args.out / 'run'}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
