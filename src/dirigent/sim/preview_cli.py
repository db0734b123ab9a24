"""`dirigent sim preview`: a contact sheet of simulated people beside the robot pose they imitate."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from dirigent.data.keypoints import KEYPOINTS_KEY
from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args


@dataclasses.dataclass
class PreviewConfig:
    out: Path = Path("sim_preview.png")
    """PNG to write."""
    robot: str = "nicol"
    """nicol: people beside the NICOL pose they imitate; nico: the EMIL tasks from the external camera."""
    data: Path | None = None
    """Dataset folder to preview (otherwise a few seconds are simulated per participant)."""
    participants: int = 4
    """People to show when simulating (rows)."""
    frames: int = 3
    """Frames per row."""
    seconds: float = 24.0
    """Length of the simulated recording per person the frames are taken from."""
    seed: int = 0
    """Random seed when simulating."""
    resolution: int = 256
    """Image size when simulating."""
    keypoints: bool = True
    """Overlay the stored COCO-17 keypoints."""


def configure(parser: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(parser, PreviewConfig)


Row = tuple[str, list[np.ndarray], np.ndarray, np.ndarray | None]  # label, images, actions [k, n], keypoints


def rows_from_dataset(root: Path, frames: int) -> list[Row]:
    """One row per episode: `frames` evenly spaced frames with their actions and keypoints."""
    from dirigent.data.images import decode_image
    from dirigent.data.meta import load_meta

    meta = load_meta(root)
    actions_all = meta.read_column("action")
    kp_all = meta.read_column(KEYPOINTS_KEY) if KEYPOINTS_KEY in meta.info["features"] else None
    rows: list[Row] = []
    for ep in meta.episodes:
        start, n = ep["dataset_from_index"], ep["length"]
        pick = np.linspace(0, n - 1, frames).round().astype(int)
        encoded = meta.episode_images(ep["episode_index"])
        images = [decode_image(encoded[i], None, f"{root}: episode {ep['episode_index']}") for i in pick]
        actions = np.asarray(actions_all[start + pick], dtype=np.float32)
        kp = None
        if kp_all is not None:
            kp = np.asarray(kp_all[start + pick], np.float32).reshape(len(pick), -1, 3)
        rows.append((f"{ep['recording']}", images, actions, kp))
    return rows


def rows_from_simulation(cfg: PreviewConfig, robot) -> list[Row]:
    """Simulate a short recording per participant and render only the frames shown."""
    from .demonstration import make_plan, solve_demonstrations
    from .participants import load_participants
    from .recording import StageTimer, StreamConfig, recording_seed, robot_reference, simulate

    people = load_participants(None, cfg.participants)
    plans = [make_plan(robot, recording_seed(cfg.seed, i, 0), None, cfg.seconds) for i in range(len(people))]
    demos = solve_demonstrations(robot, plans)
    ref = robot_reference(robot)
    cam = robot.camera_pose().double().numpy()
    rows: list[Row] = []
    for i, person in enumerate(people):
        rec, renderer = simulate(
            robot,
            person,
            demos[i],
            f"{person.name}/preview",
            recording_seed(cfg.seed, i, 0) + 1,
            StreamConfig(),
            ref,
            cam,
            cfg.resolution,
            StageTimer(),
        )
        pick = (
            np.linspace(len(rec.frame_times) * 0.1, len(rec.frame_times) - 1, cfg.frames).round().astype(int)
        )
        images = [renderer.render(rec.imitation.pose(k)) for k in pick]
        renderer.close()
        actions = np.stack(
            [rec.joint_values[np.argmin(np.abs(rec.joint_times - rec.frame_times[k]))] for k in pick]
        )
        rows.append((rec.name, images, actions, rec.keypoints[pick]))
    return rows


def contact_sheet(rows: list[Row], robot, out: Path, keypoints: bool = True) -> Path:
    """Each cell: the camera frame, and beside it the robot pose drawn from behind the robot (as its camera
    sees the person), so the mirrored imitation shows on the same side in both."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dirigent.robots.draw import draw_robot
    from dirigent.utils.io import atomic_path

    from .demonstration import arm_points, robot_setup

    setup = robot_setup(robot)
    lo = np.min([b[0] for b in setup.boxes.values()], axis=0)
    hi = np.max([b[1] for b in setup.boxes.values()], axis=0)
    k = max(len(r[1]) for r in rows)
    fig = plt.figure(figsize=(4.2 * k, 2.2 * len(rows)))
    for ri, (label, images, actions, kp) in enumerate(rows):
        for ci, img in enumerate(images):
            ax = fig.add_subplot(len(rows), 2 * k, ri * 2 * k + 2 * ci + 1)
            ax.imshow(img)
            if keypoints and kp is not None:
                pts = kp[ci]
                vis = pts[:, 2] > 0
                ax.scatter(pts[vis, 0] * img.shape[1], pts[vis, 1] * img.shape[0], s=4, c="yellow")
                for chain, colour in (((5, 7, 9), "tab:orange"), ((6, 8, 10), "tab:cyan")):  # the arms
                    if vis[list(chain)].all():
                        xy = pts[list(chain), :2] * [img.shape[1], img.shape[0]]
                        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.0)
            ax.set_axis_off()
            if ci == 0:
                ax.set_title(label, fontsize=7, loc="left")
            ax3 = fig.add_subplot(len(rows), 2 * k, ri * 2 * k + 2 * ci + 2, projection="3d")
            draw_robot(ax3, robot, actions[ci])
            # What the person copies: each arm's shoulder - elbow - wrist - hand tip, coloured like the
            # person's arm that mirrors it (the robot's right arm is copied by the person's left).
            seen = arm_points(robot, actions[ci][None].astype(np.float64))
            for arm, colour in (("right", "tab:orange"), ("left", "tab:cyan")):
                if arm in seen:
                    ax3.plot(*seen[arm][0].T, color=colour, lw=2.0)
            for box_lo, box_hi in setup.boxes.values():
                _draw_box(ax3, np.array(box_lo), np.array(box_hi))
            ax3.set_xlim(-0.2, hi[0] + 0.1)
            ax3.set_ylim(lo[1] - 0.1, hi[1] + 0.1)
            ax3.set_zlim(0.7, 1.7)
            ax3.view_init(elev=12, azim=180)
            ax3.set_box_aspect(None, zoom=1.5)
            ax3.set_axis_off()
    fig.tight_layout(pad=0.3)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return out


def _draw_box(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    import itertools

    for a, b in itertools.combinations(itertools.product(*zip(lo, hi, strict=True)), 2):
        if sum(x != y for x, y in zip(a, b, strict=True)) == 1:
            ax.plot(*zip(a, b, strict=True), color="0.7", lw=0.5)


def run(args: argparse.Namespace) -> int:
    cfg = dataclass_from_args(PreviewConfig, args)
    from dirigent.robots import load_robot

    if cfg.robot == "nico":
        from .emil import preview_sheet

        print(f"wrote {preview_sheet(cfg.out, cfg.resolution, cfg.seed)}")
        return 0
    if cfg.robot != "nicol":
        print(f"dirigent sim preview: --robot must be nicol or nico, got {cfg.robot!r}", file=sys.stderr)
        return 2
    robot = load_robot("nicol")
    try:
        rows = rows_from_dataset(cfg.data, cfg.frames) if cfg.data else rows_from_simulation(cfg, robot)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"dirigent sim preview: {e}", file=sys.stderr)
        return 2
    if not rows:
        print("dirigent sim preview: nothing to show", file=sys.stderr)
        return 2
    contact_sheet(rows, robot, Path(cfg.out), cfg.keypoints)
    print(f"wrote {cfg.out} ({len(rows)} rows)")
    return 0
