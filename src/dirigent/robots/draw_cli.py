"""`dirigent robots draw NAME --out F.png`: stick drawings of a robot in random in-limit poses."""

from __future__ import annotations

import argparse

import torch

from .draw import draw_poses
from .robot import load_robot


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help="built-in robot name (nicol, nico) or a spec .yaml/.json path")
    parser.add_argument("--out", required=True, help="PNG file to write")
    parser.add_argument("--poses", type=int, default=4, help="number of random poses (one panel each)")
    parser.add_argument("--seed", type=int, default=0, help="random seed for the poses")


def run(args: argparse.Namespace) -> int:
    if args.poses < 1:
        raise SystemExit("--poses must be at least 1")
    robot = load_robot(args.name)
    qs = robot.sample(args.poses, torch.Generator().manual_seed(args.seed))
    draw_poses(robot, qs, args.out)
    print(f"wrote {args.out} ({args.poses} poses of {robot.name})")
    return 0
