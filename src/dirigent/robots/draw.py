"""Matplotlib 3D stick drawings of a robot: the kinematic tree as lines, keypoints as dots."""

from __future__ import annotations

import torch

from .robot import Robot


def _segments(robot: Robot) -> list[tuple[str, str]]:
    """(parent link, child link) for every joint of the URDF."""
    chain = robot._chain
    out = []

    def walk(frame) -> None:
        for child in frame.children:
            out.append((frame.name, child.name))
            walk(child)

    walk(chain._root)
    return out


def draw_robot(
    ax,
    robot: Robot,
    q_single: torch.Tensor,
    color: str = "tab:blue",
    label: str | None = None,
    keypoint_color: str | None = None,
    alpha: float = 1.0,
) -> None:
    """Draw `robot` at one configuration q_single [n_actions] on a 3D axis (base frame, metres)."""
    q = torch.as_tensor(q_single, dtype=torch.float32).reshape(1, robot.n_actions).cpu()
    with torch.no_grad():
        poses = robot.link_poses(q)
        fk = robot.forward_kinematics(q)
    pos = {k: v[0, :3, 3].numpy() for k, v in poses.items()}
    first = True
    for a, b in _segments(robot):
        pa, pb = pos[a], pos[b]
        ax.plot(
            [pa[0], pb[0]],
            [pa[1], pb[1]],
            [pa[2], pb[2]],
            color=color,
            lw=1.5,
            alpha=alpha,
            label=label if first else None,
        )
        first = False
    kp = fk.keypoints[0].reshape(-1, 3).numpy()
    ax.scatter(
        kp[:, 0], kp[:, 1], kp[:, 2], color=keypoint_color or color, s=12, alpha=alpha, depthshade=False
    )
    ee = fk.position[0].numpy()
    ax.scatter(ee[:, 0], ee[:, 1], ee[:, 2], color=keypoint_color or color, s=40, marker="*", alpha=alpha)


def set_equal_axes(ax, points) -> None:
    """Equal scale on x, y, z around the given points [N, 3]."""
    import numpy as np

    pts = np.asarray(points).reshape(-1, 3)
    centre = (pts.max(0) + pts.min(0)) / 2
    half = max(float((pts.max(0) - pts.min(0)).max()) / 2, 0.05)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def draw_poses(
    robot: Robot, qs: torch.Tensor, out: str, titles: list[str] | None = None, dpi: int = 100
) -> None:
    """One 3D panel per configuration in qs [N, n_actions], written as a PNG to `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dirigent.utils.io import atomic_path

    n = qs.shape[0]
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(4 * cols, 4 * rows))
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        draw_robot(ax, robot, qs[i])
        with torch.no_grad():
            pts = torch.stack([p[0, :3, 3] for p in robot.link_poses(qs[i : i + 1]).values()])
        # The table slab is far larger than the arms; frame the robot, not the furniture.
        set_equal_axes(ax, pts.numpy())
        ax.view_init(elev=18, azim=35)  # from the front right; the robots face +x
        ax.set_title(titles[i] if titles else f"{robot.name} pose {i}", fontsize=9)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    plt.close(fig)
