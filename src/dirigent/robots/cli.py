"""`dirigent robots show NAME`: print a robot's action vector, limits, arms and end effectors."""

from __future__ import annotations

import argparse

import torch

from .robot import load_robot


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help="built-in robot name (nicol, nico) or a spec .yaml/.json path")


def describe(name: str) -> str:
    """The text that `robots show` prints."""
    robot = load_robot(name)
    low, high = robot.limits
    lines = [
        f"robot {robot.name}: {robot.n_actions} actions, urdf {robot.urdf_path}",
        f"base link {robot.base_link}; camera link {robot.camera_link or '-'}",
        f"{'#':>3}  {'action':<14} {'low':>9} {'high':>9}  kind",
    ]
    for i, a in enumerate(robot.action_names):
        m = robot.spec.hand_motors.get(a)
        kind = "joint" if m is None else f"hand motor -> {', '.join(m.joints)}"
        lines.append(f"{i:>3}  {a:<14} {low[i].item():>9.4f} {high[i].item():>9.4f}  {kind}")
    with torch.no_grad():
        fk = robot.forward_kinematics(robot.mid_configuration())
    lines.append("arms (end-effector position at the mid-limit configuration, metres, base frame):")
    for k, arm in enumerate(robot.spec.arms):
        x, y, z = fk.position[0, k].tolist()
        lines.append(
            f"  {arm.name:<6} end effector {arm.end_effector:<10} ({x:+.4f}, {y:+.4f}, {z:+.4f})  "
            f"joints {len(arm.joints)}, hand motors {len(arm.hand_motors)}, keypoints {len(arm.keypoints)}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    print(describe(args.name))
    return 0
