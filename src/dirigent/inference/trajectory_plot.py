"""`trajectory.png` of `dirigent imitate`: each action's raw prediction and safe command over time."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def _panels(robot: Any, names: list[str]) -> list[tuple[str, list[str]]]:
    """(title, action names) per panel: each arm's joints and its hand motors; all actions otherwise."""
    panels = []
    for arm in getattr(getattr(robot, "spec", None), "arms", ()) or ():
        panels.append((f"{arm.name} arm joints (rad)", [n for n in arm.joints if n in names]))
        if arm.hand_motors:
            panels.append((f"{arm.name} hand motors", [n for n in arm.hand_motors if n in names]))
    covered = {n for _, group in panels for n in group}
    rest = [n for n in names if n not in covered]
    if rest:
        panels.append(("other actions", rest))
    return [(title, group) for title, group in panels if group]


def plot_trajectory(jsonl: Path, names: list[str], path: Path, robot: Any = None) -> None:
    """Raw prediction (thin) and safe command (thick) of each action in `commands.jsonl` over time, a panel
    per arm and hand."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = []
    with open(jsonl) as fh:
        for line in fh:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut short by a hard stop
                continue
    if not records:
        return
    t = np.array([r["time_s"] for r in records])
    panels = _panels(robot, names)
    cols = 2 if len(panels) % 2 == 0 and len(panels) > 1 else 1
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 3 * rows), sharex=True, squeeze=False)
    for ax, (title, group) in zip(axes.T.flat, panels, strict=False):
        for k, name in enumerate(group):
            color = plt.cm.tab10(k % 10)
            ax.plot(t, [r["raw"][name] for r in records], color=color, lw=0.8, alpha=0.45)
            cmd = [np.nan if r.get("command") is None else r["command"][name] for r in records]
            ax.plot(t, cmd, color=color, lw=1.6, label=name)
        held = np.array([r.get("state", "following") != "following" for r in records])
        if held.any() and len(t) > 1:
            ax.fill_between(t, 0, 1, where=held, transform=ax.get_xaxis_transform(), color="0.85", lw=0)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7, ncol=4, loc="upper right")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    for ax in list(axes.T.flat)[len(panels) :]:
        ax.axis("off")
    fig.suptitle("Imitation: raw prediction (thin) and safe command (thick); grey: holding")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
