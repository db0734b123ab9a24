"""Generate the project's own mesh-free URDFs for the built-in robots.

The kinematic parameters (joint origins, axes, limits) are facts read from the public CycleIK robot
descriptions; the geometry (boxes, cylinders, spheres) is the project's own. Run
`python -m dirigent.robots.urdf_build` to rewrite `assets/*.urdf`, `--check` to verify them.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

ASSETS = Path(__file__).resolve().parent / "assets"
PI = math.pi
PI2 = math.pi / 2
PI4 = math.pi / 4

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class J:
    """One URDF joint; `axis`/`limit` None means a fixed joint."""

    name: str
    parent: str
    child: str
    xyz: Vec
    rpy: Vec
    axis: Vec | None = None
    limit: tuple[float, float] | None = None


@dataclass(frozen=True)
class Shape:
    """A visual: kind is box (size = x, y, z), cylinder (radius, length) or sphere (radius,)."""

    kind: str
    size: tuple[float, ...]
    xyz: Vec = (0.0, 0.0, 0.0)
    rpy: Vec = (0.0, 0.0, 0.0)
    material: str = "shell"


@dataclass
class RobotTable:
    name: str
    joints: list[J]
    materials: dict[str, tuple[float, float, float, float]]
    shapes: dict[str, list[Shape]] = field(default_factory=dict)
    # Links whose child-joint offsets are drawn as cylinders, with the radius to use.
    segment_radius: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------------------- NICOL
# Both NICOL arms share the link geometry; only the mounting and joint 1's limits differ.
_NICOL_ARM = [  # (joint suffix, parent suffix, child suffix, xyz, rpy, axis, limit)
    ("joint2", "link2", "link3", (0.0, 0.069, 0.033), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.5, 1.8)),
    ("joint3", "link3", "link4", (0.03, -0.0115, 0.264), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-2.25, 1.5)),
    ("joint4", "link4", "link5", (0.195, -0.0575, 0.03), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (-2.9, 2.9)),
    ("joint5", "link5", "link6", (0.063, 0.045, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-PI2, PI2)),
    ("joint6", "link6", "forearm", (0.123, -0.045, 0.0), (PI2, 0.0, PI2), (0.0, 0.0, 1.0), (-PI, PI)),
    ("joint7", "forearm", "palm_axis", (0.0, 0.0, 0.184), (PI2, 0.0, 0.0), (0.0, 0.0, 1.0), (-PI4, PI4)),
    ("joint8", "palm_axis", "palm", (0.0, 0.0, 0.0), (0.0, PI2, 0.0), (0.0, 0.0, 1.0), (-PI4, PI4)),
]
# Per side: mount rpy, joint1 limits, and the palm-frame origins of tool0 and the finger bases
# (xyz, rpy); the left hand is the right one mirrored in the palm's z.
_NICOL_SIDE = {
    "r": dict(
        mount_y=-0.0605,
        mount_rpy=(PI2, 0.0, 0.0),
        j1=(0.0, 2.5),
        t0_axis=(0.0, 0.0, -1.0),
        tool0=((-0.0011171786, 0.0818708881, -0.0130285291), (0.0838954, -0.08902792, -2.92922802)),
        T0=((-0.0083412575, 0.0157859987, 0.0379541955), (-2.32630737, -0.08846098, -0.27946053)),
        I1=((-0.0043044918, 0.0812907302, 0.0367863551), (-0.08267713, 0.17715231, -2.93857995)),
        M1=((-0.0012008743, 0.0828960623, 0.0118294206), (0.00408466, 0.08719979, -2.92246721)),
        R1=((-0.0011171786, 0.0818708881, -0.0130285291), (0.0838954, -0.08902792, -2.92922802)),
        L1=((-0.0031705239, 0.0731417977, -0.0376310382), (0.17169385, -0.1774821, -2.95156384)),
    ),
    "l": dict(
        mount_y=0.0605,
        mount_rpy=(-PI2, PI, 0.0),
        j1=(-2.5, 0.0),
        t0_axis=(0.0, 0.0, 1.0),
        tool0=((-0.0011171786, 0.0818708881, 0.0130285291), (-0.0838954, 0.08902792, -2.92922802)),
        T0=((-0.0083412575, 0.0157859987, -0.0379541955), (0.81691375, -0.05987591, 2.83509995)),
        I1=((-0.0043044918, 0.0812907302, -0.0367863551), (0.08267713, -0.17715231, -2.93857995)),
        M1=((-0.0012008743, 0.0828960623, -0.0118294206), (-0.00408466, -0.08719979, -2.92246721)),
        R1=((-0.0011171786, 0.0818708881, 0.0130285291), (-0.0838954, 0.08902792, -2.92922802)),
        L1=((-0.0031705239, 0.0731417977, 0.0376310382), (-0.17169385, 0.1774821, -2.95156384)),
    ),
}
_Z = (0.0, 0.0, 1.0)
_FINGER = (0.0, PI2)
_PHALANX = (0.0, -0.0258749732, 0.0)
_THUMB_PHALANX = (0.0, -0.0215859928, 0.0)


def _nicol_side(s: str) -> list[J]:
    p = _NICOL_SIDE[s]
    out = [
        J(f"joint_{s}_omp_base", "base_link", f"{s}_link1", (-0.027, p["mount_y"], 0.373), p["mount_rpy"]),
        J(f"{s}_joint1", f"{s}_link1", f"{s}_link2", (0.0, 0.0, 0.126), (0.0, 0.0, -PI2), _Z, p["j1"]),
    ]
    out += [
        J(f"{s}_{j}", f"{s}_{a}", f"{s}_{b}", xyz, rpy, ax, lim) for j, a, b, xyz, rpy, ax, lim in _NICOL_ARM
    ]
    out += [
        J(f"joint_{s}_palm_to_{s}_tool0", f"{s}_palm", f"{s}_tool0", *p["tool0"]),
        J(f"joint_{s}_laser", f"{s}_palm", f"{s}_laser", (-0.00030337, 0.04498324, 0.0), (0.0, 0.0, PI)),
        J(f"{s}_jointT0", f"{s}_palm", f"{s}_thumb_base", *p["T0"], p["t0_axis"], _FINGER),
        J(
            f"{s}_jointT1",
            f"{s}_thumb_base",
            f"{s}_Tproximal",
            (0.0, -0.0111644427, 0.005490292),
            (1.57079633, -1.01753528, -1.57079633),
            _Z,
            _FINGER,
        ),
        J(f"{s}_jointT2", f"{s}_Tproximal", f"{s}_Tmiddle", _THUMB_PHALANX, (0.0, 0.0, 0.0), _Z, _FINGER),
        J(f"{s}_jointT3", f"{s}_Tmiddle", f"{s}_Ttip", _THUMB_PHALANX, (0.0, 0.0, 0.078), _Z, _FINGER),
    ]
    for f in "IMRL":
        out += [
            J(f"{s}_joint{f}1", f"{s}_palm", f"{s}_{f}proximal", *p[f"{f}1"], _Z, _FINGER),
            J(
                f"{s}_joint{f}2",
                f"{s}_{f}proximal",
                f"{s}_{f}middle",
                _PHALANX,
                (0.0, 0.0, -0.015),
                _Z,
                _FINGER,
            ),
            J(f"{s}_joint{f}3", f"{s}_{f}middle", f"{s}_{f}tip", _PHALANX, (0.0, 0.0, 0.0), _Z, _FINGER),
        ]
    return out


def _nicol_shapes() -> dict[str, list[Shape]]:
    shapes: dict[str, list[Shape]] = {
        "base_link": [
            Shape("box", (1.0, 2.0, 0.04), (0.5, 0.0, -0.02), material="table"),
            Shape("box", (0.16, 0.22, 0.36), (-0.04, 0.0, 0.2)),
        ],
        # The eyes sit behind the camera origins so that a renderer at left_eye_cam sees out.
        "face_link": [Shape("box", (0.15, 0.2, 0.16), (0.02, 0.0, 0.08))],
        "left_eye_link": [Shape("sphere", (0.016,), (-0.02, 0.0, 0.0), material="dark")],
        "right_eye_link": [Shape("sphere", (0.016,), (-0.02, 0.0, 0.0), material="dark")],
        "tilt_link": [Shape("cylinder", (0.03, 0.06), (0.0, 0.0, 0.03), material="dark")],
    }
    for s in "rl":
        shapes[f"{s}_palm"] = [Shape("box", (0.03, 0.08, 0.09), (0.0, 0.04, 0.0), material="hand")]
        for f in "TIMRL":
            shapes[f"{s}_{f}tip"] = [Shape("sphere", (0.008,), (0.0, -0.01, 0.0), material="hand")]
    return shapes


def _nicol() -> RobotTable:
    joints = [
        J("joint_base", "world", "base_link", (0.0, 0.0, 0.8), (0.0, 0.0, 0.0)),
        J("joint_neck", "base_link", "neck_link", (0.0, 0.0, 0.425), (0.0, 0.0, 0.0)),
        J(
            "joint_head_z",
            "neck_link",
            "tilt_link",
            (0.187, -0.001, 0.1415),
            (0.0, 0.0, 0.0),
            _Z,
            (-PI2, PI2),
        ),
        J(
            "joint_head_y",
            "tilt_link",
            "face_link",
            (0.007, 0.0, 0.0605),
            (0.0, 0.0, 0.0),
            (0.0, 1.0, 0.0),
            (-0.583, 1.282),
        ),
        J("joint_left_eye", "face_link", "left_eye_link", (0.111, 0.0465, 0.0985), (0.0, 0.0, 0.0)),
        J("joint_left_see3cam", "left_eye_link", "left_eye_cam", (0.0, 0.0, 0.0), (-PI2, 0.0, -PI2)),
        J("joint_right_eye", "face_link", "right_eye_link", (0.111, -0.0465, 0.0985), (0.0, 0.0, 0.0)),
        J("joint_right_see3", "right_eye_link", "right_eye_cam", (0.0, 0.0, 0.0), (-PI2, 0.0, -PI2)),
        *_nicol_side("r"),
        *_nicol_side("l"),
    ]
    radius = {"neck_link": 0.03}
    for s in "rl":
        radius.update({f"{s}_link{i}": 0.04 for i in range(1, 7)})
        radius.update({f"{s}_forearm": 0.035, f"{s}_thumb_base": 0.009})
        radius.update({f"{s}_{f}{seg}": 0.008 for f in "TIMRL" for seg in ("proximal", "middle")})
    return RobotTable(
        name="nicol",
        joints=joints,
        materials={
            "shell": (0.9, 0.9, 0.88, 1.0),
            "dark": (0.15, 0.15, 0.17, 1.0),
            "hand": (0.35, 0.35, 0.38, 1.0),
            "table": (0.55, 0.42, 0.3, 1.0),
        },
        shapes=_nicol_shapes(),
        segment_radius=radius,
    )


# ---------------------------------------------------------------------------------------- NICO
def _nico() -> RobotTable:
    joints = [
        J(
            "head_z",
            "torso:11",
            "neck:11",
            (0.001283, -0.000212, 0.756309),
            (0.0, 0.0, 0.0),
            _Z,
            (-3.124, 3.142),
        ),
        J(
            "head_y",
            "neck:11",
            "head:21",
            (0.0, 0.023001, 0.0745),
            (0.0, 0.0, 0.0),
            (0.0, 1.0, 0.0),
            (-1.553, 1.379),
        ),
        J(
            "r_shoulder_z",
            "torso:11",
            "right_shoulder:11",
            (0.026783, -0.049912, 0.748809),
            (0.0, 0.0, -0.20444),
            _Z,
            (-0.8, 0.8),
        ),
        J(
            "r_shoulder_y",
            "right_shoulder:11",
            "right_collarbone:11",
            (-0.021627, -0.02471212, 0.037),
            (0.0, 0.0, 0.20444),
            (0.0, -1.0, 0.0),
            (-3.142, 3.142),
        ),
        J(
            "r_arm_x",
            "right_collarbone:11",
            "right_upper_arm:11",
            (0.0245, -0.073664, -0.022853),
            (0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0),
            (-1.57, 0.314),
        ),
        J(
            "r_elbow_y",
            "right_upper_arm:11",
            "right_lower_arm:11",
            (-0.023001, -0.024001, -0.1732),
            (0.0, 0.0, 0.0),
            (0.0, 1.0, 0.0),
            (-1.745, 0.0),
        ),
        J(
            "r_wrist_z",
            "right_lower_arm:11",
            "right_wrist:11",
            (0.0, 0.0102, -0.12605),
            (0.0, 0.0, 0.028946),
            _Z,
            (-1.571, 1.571),
        ),
        J(
            "r_wrist_x",
            "right_wrist:11",
            "right_palm:11",
            (0.023416, 0.006052, -0.070337),
            (-0.433097, 0.0, 0.0),
            (1.0, 0.0, 0.0),
            (0.0, 0.872665),
        ),
        J(
            "r_grasp_point",
            "right_palm:11",
            "right_tcp",
            (-0.024266, 0.044322, -0.034591),
            (0.0, 1.7802358370342162, 1.57079633),
        ),
        J(
            "l_shoulder_z",
            "torso:11",
            "left_shoulder:11",
            (0.026783, 0.049488, 0.748809),
            (0.0, 0.0, 0.019617),
            _Z,
            (-0.8, 0.8),
        ),
        J(
            "l_shoulder_y",
            "left_shoulder:11",
            "left_collarbone:11",
            (-0.021627, 0.020528, 0.037),
            (0.0, -0.00445, -0.019538),
            (0.0, 1.0, 0.0),
            (-3.142, 3.142),
        ),
        J(
            "l_arm_x",
            "left_collarbone:11",
            "left_upper_arm:11",
            (0.0245, 0.073663, -0.022853),
            (0.000683, -0.051282, -3.5e-05),
            (1.0, 0.0, 0.0),
            (-0.314, 1.57),
        ),
        J(
            "l_elbow_y",
            "left_upper_arm:11",
            "left_lower_arm:11",
            (-0.034583, 0.023066, -0.169859),
            (0.0, 0.055976, 0.0),
            (0.0, -1.0, 0.0),
            (0.0, 1.745),
        ),
        J(
            "l_wrist_z",
            "left_lower_arm:11",
            "left_wrist:11",
            (0.0, -0.010201, -0.12555),
            (3.141593, 0.0, 0.028703),
            (0.0, 0.0, -1.0),
            (-1.571, 1.571),
        ),
        J(
            "l_wrist_x",
            "left_wrist:11",
            "left_palm:11",
            (0.023416, 0.006052, 0.070837),
            (0.460941, 0.0, 0.0),
            (1.0, 0.0, 0.0),
            (-0.872665, 0.0),
        ),
        J(
            "l_grasp_point",
            "left_palm:11",
            "left_tcp",
            (-0.024266, 0.044322, 0.03459),
            (0.0, -1.25663706, -1.57079633),
        ),
    ]
    shapes = {
        "torso:11": [
            Shape("box", (0.09, 0.14, 0.24), (0.01, 0.0, 0.63)),
            Shape("box", (0.08, 0.13, 0.5), (0.01, 0.0, 0.26), material="dark"),
        ],
        "head:21": [Shape("sphere", (0.075,), (0.01, 0.0, 0.07))],
        "right_palm:11": [Shape("box", (0.05, 0.02, 0.05), (-0.018, 0.006, -0.02), material="hand")],
        "left_palm:11": [Shape("box", (0.05, 0.02, 0.05), (-0.018, 0.006, 0.02), material="hand")],
    }
    radius = {
        f"{side}_{seg}:11": 0.02
        for side in ("right", "left")
        for seg in ("shoulder", "collarbone", "upper_arm", "lower_arm", "wrist")
    }
    radius["neck:11"] = 0.02
    return RobotTable(
        name="nico",
        joints=joints,
        materials={
            "shell": (0.95, 0.95, 0.95, 1.0),
            "dark": (0.2, 0.2, 0.22, 1.0),
            "hand": (0.4, 0.4, 0.42, 1.0),
        },
        shapes=shapes,
        segment_radius=radius,
    )


TABLES = {"nicol": _nicol, "nico": _nico}


# ------------------------------------------------------------------------------------- writing
def _f(v: float, digits: int | None = None) -> str:
    v = float(v) if digits is None else round(float(v), digits)
    return "0" if v == 0 else repr(v)


def _v(vs, digits: int | None = None) -> str:
    return " ".join(_f(v, digits) for v in vs)


def _segment(xyz: Vec, radius: float) -> Shape | None:
    """A cylinder from the link origin to a child joint origin (None for very short offsets)."""
    length = math.sqrt(sum(c * c for c in xyz))
    if length < 0.005:
        return None
    pitch = math.atan2(math.hypot(xyz[0], xyz[1]), xyz[2])
    yaw = math.atan2(xyz[1], xyz[0])
    mid = tuple(c / 2 for c in xyz)
    return Shape("cylinder", (radius, length), mid, (0.0, pitch, yaw))


def _visual_xml(s: Shape) -> list[str]:
    if s.kind == "box":
        geo = f'<box size="{_v(s.size, 6)}"/>'
    elif s.kind == "cylinder":
        geo = f'<cylinder radius="{_f(s.size[0], 6)}" length="{_f(s.size[1], 6)}"/>'
    elif s.kind == "sphere":
        geo = f'<sphere radius="{_f(s.size[0], 6)}"/>'
    else:
        raise ValueError(f"unknown shape kind {s.kind!r}")
    return [
        "    <visual>",
        f'      <origin xyz="{_v(s.xyz, 6)}" rpy="{_v(s.rpy, 6)}"/>',
        f"      <geometry>{geo}</geometry>",
        f'      <material name="{s.material}"/>',
        "    </visual>",
    ]


def build_urdf(name: str) -> str:
    """Return the URDF text of built-in robot `name`."""
    if name not in TABLES:
        raise ValueError(f"unknown built-in robot {name!r}; known: {sorted(TABLES)}")
    t = TABLES[name]()
    children = {j.child for j in t.joints}
    roots = [j.parent for j in t.joints if j.parent not in children]
    links = [roots[0]] + [j.child for j in t.joints]
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- {t.name}: generated by dirigent.robots.urdf_build; do not edit. Mesh-free, simple shapes. -->",
        f'<robot name="{t.name}">',
        # MuJoCo's URDF import: keep the visual shapes as geoms and every link (cameras too) as a body.
        '  <mujoco><compiler discardvisual="false" fusestatic="false"/></mujoco>',
    ]
    for m, rgba in t.materials.items():
        lines.append(f'  <material name="{m}"><color rgba="{_v(rgba)}"/></material>')
    for link in links:
        shapes = list(t.shapes.get(link, []))
        if link in t.segment_radius:
            segs = (_segment(j.xyz, t.segment_radius[link]) for j in t.joints if j.parent == link)
            shapes = [s for s in segs if s is not None] + shapes
        lines.append(f'  <link name="{link}">')
        if link != roots[0]:
            # Small inertia so that physics importers (MuJoCo) accept bodies without geometry.
            lines.append(
                '    <inertial><mass value="0.01"/>'
                '<inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>'
            )
        for s in shapes:
            lines += _visual_xml(s)
        lines.append("  </link>")
    for j in t.joints:
        kind = "fixed" if j.axis is None else "revolute"
        lines += [
            f'  <joint name="{j.name}" type="{kind}">',
            f'    <parent link="{j.parent}"/>',
            f'    <child link="{j.child}"/>',
            f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>',
        ]
        if j.axis is not None:
            lo, hi = j.limit if j.limit is not None else (-PI, PI)
            lines.append(f'    <axis xyz="{_v(j.axis)}"/>')
            lines.append(f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="10" velocity="2"/>')
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare with the files in assets/")
    ap.add_argument("--out", type=Path, default=ASSETS, help="folder to write NAME.urdf into")
    args = ap.parse_args(argv)
    bad = 0
    for name in TABLES:
        text = build_urdf(name)
        path = args.out / f"{name}.urdf"
        if args.check:
            if not path.exists() or path.read_text() != text:
                print(f"{path}: differs from the generator's output")
                bad += 1
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
