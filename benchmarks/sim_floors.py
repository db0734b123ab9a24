"""Do `sim difficulty`'s floors move when the simulator's code changes? The floors of several seeds, and a
check of each against another record's seed spread.

    python benchmarks/sim_floors.py --seeds 0 1 2 --record --record-name before    # on the old code
    python benchmarks/sim_floors.py --seeds 0 1 2 --against docs/results/sim_floors/<before>.json --record

Each seed is one `dirigent sim record` (default 10 people x 1 x 60 s at 64 px: the floors are pose oracles
on the simulator's exact keypoints, so the pixels do not enter) and one `dirigent sim difficulty` of it. A
floor is the unseen person's (participant-09, the MLP oracle), every person left out in turn (the mean over
people) and the random 90:10 split's (3-NN), in mm per axis. --against passes where every new seed's floor
lies within the other record's range over its seeds, widened by half that range on each side (a range of three
seeds underestimates the spread).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

SPLITS = ("unseen_person", "each_person_left_out", "random")


def floors(result: dict[str, Any]) -> dict[str, dict[str, float]]:
    """mm per axis of the three floors of one difficulty report."""
    pick = {
        "unseen_person": result["unseen_person"]["floor"],
        "each_person_left_out": result["all_participants"]["floor"],
        "random": result["random"]["floor"],
    }
    return {k: {a: round(float(v[f"{a}_mm"]), 2) for a in "xyz"} for k, v in pick.items()}


def measure_seed(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    from dirigent.sim.difficulty import OracleConfig, load_labels, measure
    from dirigent.sim.recorder import RecordSettings, record

    out = Path(args.out) / f"seed{seed}"
    settings = RecordSettings(
        participants=args.participants,
        recordings=args.recordings,
        seconds=args.seconds,
        resolution=args.resolution,
        seed=seed,
    )
    t0 = time.perf_counter()
    summary = record(out, settings, progress_bar=False)  # resumes a finished or interrupted folder
    t1 = time.perf_counter()
    result = measure(load_labels(out), None, True, OracleConfig(steps=args.steps), progress_bar=False)
    return {
        "seed": seed,
        "frames": int(summary["frames"]),
        "record_s": round(t1 - t0, 1),
        "difficulty_s": round(time.perf_counter() - t1, 1),
        "floors_mm": floors(result),
    }


def check(new: list[dict[str, Any]], old: list[dict[str, Any]]) -> list[str]:
    """Failures: every (seed, split, axis) of `new` outside `old`'s seed range widened by half of it."""
    bad = []
    for split in SPLITS:
        for a in "xyz":
            vals = [r["floors_mm"][split][a] for r in old]
            lo, hi = min(vals), max(vals)
            pad = 0.5 * (hi - lo)
            for r in new:
                v = r["floors_mm"][split][a]
                if not lo - pad <= v <= hi + pad:
                    bad.append(f"seed {r['seed']} {split} {a}: {v} mm outside {lo - pad:.2f}..{hi + pad:.2f}")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--participants", type=int, default=10)
    ap.add_argument("--recordings", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000, help="oracle MLP steps (sim difficulty's default)")
    ap.add_argument("--out", type=Path, default=Path("outputs/sim_floors"), help="datasets go in OUT/seedK")
    ap.add_argument("--against", type=Path, default=None, help="a sim_floors record to check against")
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/sim_floors/")
    ap.add_argument("--record-name", default=None, help="tells apart records of one day and CPU")
    args = ap.parse_args(argv)

    rows = []
    for seed in args.seeds:
        r = measure_seed(args, seed)
        rows.append(r)
        cells = "; ".join(f"{k} " + " / ".join(f"{r['floors_mm'][k][a]:.1f}" for a in "xyz") for k in SPLITS)
        took = f"record {r['record_s']} s, difficulty {r['difficulty_s']} s"
        print(f"seed {seed}: {r['frames']} frames, {took}; {cells}")
    figures: dict[str, Any] = {
        "participants": args.participants,
        "recordings": args.recordings,
        "seconds": args.seconds,
        "resolution": args.resolution,
        "oracle_steps": args.steps,
        "seeds": rows,
    }
    status = 0
    if args.against is not None:
        old = json.loads(args.against.read_text())
        bad = check(rows, old["figures"]["seeds"])
        figures["against"] = {"record": str(args.against), "commit": old.get("git_commit"), "failures": bad}
        verdict = "; ".join(bad) or "every floor within"
        print(f"against {args.against} (commit {old.get('git_commit')}): {verdict}")
        status = 1 if bad else 0
    if args.record:
        from dirigent.utils.records import command_line, write_record

        print(f"record: {write_record('sim_floors', figures, command_line(argv), name=args.record_name)}")
    return status


if __name__ == "__main__":
    sys.exit(main())
