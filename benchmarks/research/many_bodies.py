# Research diagnostic: docs/research/depth.md (What a new body's depth needs: more bodies).
"""The demo's recording with more bodies: the ten default people first, then `--bodies` more built from
another phenotype seed, all recorded with the demo's protocol, so that the default people's recordings (and so
the demo's unseen participant-09) are the demo's frame for frame and only the number of training bodies
changes.

    .venv/bin/pip install -e ".[participants]"      # Anny, for `dirigent sim build-participants`
    .venv/bin/python benchmarks/research/many_bodies.py --out outputs/many70 --bodies 60 --body-seed 11

Writes OUT/participants (links to the shipped people, named so that they sort first, and the new bodies),
OUT/data (`dirigent sim record`, resumable) and OUT/oracle_per_arm.json: the pose oracles of
`benchmarks/research/oracle_per_arm.py` trained on every body but `--participant`, scored on that person.
Train on
OUT/data with `--split person=participant-09+random` to compare with the demo's nine training bodies.
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
from pathlib import Path

os.environ.setdefault("DIRIGENT_PROGRESS", "1")


def link_people(folder: Path, bodies: Path) -> int:
    """Fill `folder` with links: the shipped people as a-participant-XX.npz (first in sorted order, which is
    the recording order and so the recording seed), then b-<body>.npz; returns how many."""
    from dirigent.sim.participants import default_participant_paths

    folder.mkdir(parents=True, exist_ok=True)
    links = [(p, folder / f"a-{p.name}") for p in default_participant_paths()]
    links += [(p, folder / f"b-{p.name}") for p in sorted(bodies.glob("*.npz"))]
    for target, link in links:
        if link.is_symlink() or link.exists():
            if link.resolve() != target.resolve():
                raise FileExistsError(f"{link}: exists and is not a link to {target}; use a new --out")
            continue
        link.symlink_to(target.resolve())
    return len(links)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/many70"))
    ap.add_argument("--bodies", type=int, default=60, help="people added to the ten defaults")
    ap.add_argument("--body-seed", type=int, default=11, help="phenotype seed of the added people (not 0)")
    ap.add_argument("--recordings", type=int, default=2, help="per person (the demo's: 2)")
    ap.add_argument("--seconds", type=float, default=20.0, help="per recording (the demo's: 20)")
    ap.add_argument("--seed", type=int, default=0, help="recording seed (the demo's: 0)")
    ap.add_argument("--participant", default="participant-09", help="the person the oracles leave out")
    args = ap.parse_args(argv)
    if args.body_seed == 0:
        ap.error("--body-seed 0 builds the shipped people again; pick another seed")

    from dirigent.cli import main as cli

    built = args.out / "bodies"
    if len(list(built.glob("*.npz"))) < args.bodies:
        rc = cli(["sim", "build-participants", "--out", str(built), "--count", str(args.bodies),
                  "--seed", str(args.body_seed), "--prefix", f"body-s{args.body_seed}"])  # fmt: skip
        if rc:
            return rc
    people = args.out / "participants"
    n = link_people(people, built)
    rc = cli(["sim", "record", "--out", str(args.out / "data"), "--participants", str(n),
              "--participants-dir", str(people), "--recordings", str(args.recordings),
              "--seconds", str(args.seconds), "--resolution", "128", "--seed", str(args.seed)])  # fmt: skip
    if rc:
        return rc
    oracle = runpy.run_path(str(Path(__file__).with_name("oracle_per_arm.py")))["main"]
    data = str(args.out / "data")
    return oracle(["--data", data, "--participant", args.participant, "--out", str(args.out)])


if __name__ == "__main__":
    sys.exit(main())
