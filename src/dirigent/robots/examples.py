"""The humanoids of the `example-robot-data` package (BSD; real URDFs with meshes) by short name."""

from __future__ import annotations

import sys
from pathlib import Path

# name -> (URDF path under example-robot-data/robots, what it is)
EXAMPLES: dict[str, tuple[str, str]] = {
    "g1": ("g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf", "Unitree G1, 29 DoF with hands"),
    "talos": ("talos_data/robots/talos_full_v2.urdf", "PAL TALOS, grippers"),
    "baxter": ("baxter_description/urdf/baxter.urdf", "Rethink Baxter, Collada meshes"),
    "romeo": ("romeo_description/urdf/romeo.urdf", "Aldebaran Romeo"),
    "tiago_pro": ("tiago_pro_description/robots/tiago_pro.urdf", "PAL TIAGo Pro, two arms"),
}


def robots_dir() -> Path:
    """example-robot-data's robots/ folder (the package installs it under cmeel.prefix/share)."""
    for p in map(Path, sys.path):
        d = p / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    raise ValueError(
        "example-robot-data is not installed: `pip install example-robot-data==6.0.0` (131 MB), "
        "or give a URDF file"
    )


def example_urdf(ref: str) -> Path:
    """The URDF of `example-robot-data:NAME` (NAME from EXAMPLES, or a path under robots/)."""
    name = ref.split(":", 1)[1]
    rel = EXAMPLES[name][0] if name in EXAMPLES else name
    path = robots_dir() / rel
    if not path.is_file():
        raise ValueError(f"{ref}: no such robot ({path} not found); known: {sorted(EXAMPLES)}")
    return path
