"""`dirigent data merge OUT IN...`: join the shard folders of `dirigent sim record --shard K/N` into one
dataset, the one the unsharded recording would have written."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, metavar="OUT", help="the merged dataset (a new folder)")
    parser.add_argument(
        "inputs", type=Path, nargs="+", metavar="IN", help="the N shard folders (all of them, any order)"
    )
    parser.add_argument(
        "--no-check",
        action="store_true",
        help="skip `dirigent data check --quick` on the merge before it is moved to OUT",
    )


def run(args: argparse.Namespace) -> int:
    from dirigent.data.merge import merge_shards

    try:
        summary = merge_shards(args.out, args.inputs, check=not args.no_check)
    except (ValueError, FileNotFoundError) as e:
        print(f"dirigent data merge: {e}", file=sys.stderr)
        return 2
    print(
        f"{summary['out']}: merged {summary['shards']} shards into {summary['total_episodes']} episodes, "
        f"{summary['total_frames']} frames, {summary['total_participants']} participants"
    )
    return 0
