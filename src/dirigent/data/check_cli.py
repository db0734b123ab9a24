"""`dirigent data check DIR`: validate a dataset and print a summary; exit code 1 on problems."""

from __future__ import annotations

import argparse
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("root", type=Path, metavar="DIR", help="dataset folder")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="decode only a sample of images (first, last and 3 random per episode)",
    )


def run(args: argparse.Namespace) -> int:
    from dirigent.data.check import check_dataset

    report = check_dataset(args.root, quick=args.quick)
    print(report.summary())
    return 0 if report.ok else 1
