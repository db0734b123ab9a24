"""Robot spec files (YAML or JSON): the action vector, arms, hand motors and limits of a robot.

A spec names a URDF (relative to the spec file) and says how the flat action vector maps onto it:

```yaml
name: nicol
urdf: nicol.urdf
base_link: world                # FK results are expressed in this link's frame
camera_link: left_eye_cam       # optional (null: the robot has no eye camera)
actions: [r_joint1, ..., r_T0]  # URDF joint names or hand-motor names, in action order
arms:
  right: {joints: [r_joint1, ...], end_effector: r_laser, keypoints: [r_link2, ...], hand_motors: [r_T0]}
hand_motors:                    # urdf_joint = gain * motor + offset
  r_T0: {range: [-pi, pi], gain: 1/4, offset: pi/4, joints: [r_jointT0]}
limits: {r_joint1: [0, 2.5]}    # optional overrides of the URDF's limits
collision: collision.json       # optional self-collision capsules (robots/capsules.py)
```
Numbers may be written as simple expressions of `pi` ("pi/6", "-pi", "1/4").
"""

from __future__ import annotations

import ast
import json
import math
import operator
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True)
class HandMotor:
    """One hand motor; it drives `joints[i] = gains[i] * motor + offsets[i]`."""

    name: str
    joints: tuple[str, ...]
    gains: tuple[float, ...]
    offsets: tuple[float, ...]
    low: float
    high: float


@dataclass(frozen=True)
class ArmSpec:
    name: str
    joints: tuple[str, ...]
    end_effector: str
    keypoints: tuple[str, ...]
    hand_motors: tuple[str, ...]


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float


@dataclass(frozen=True)
class RobotSpec:
    name: str
    path: Path
    urdf_path: Path
    base_link: str
    camera_link: str | None
    actions: tuple[str, ...]
    arms: tuple[ArmSpec, ...]
    hand_motors: dict[str, HandMotor]
    limits: dict[str, tuple[float, float]]  # resolved, for every action
    collision_path: Path | None = None  # a self-collision capsule model (robots/capsules.py), if any
    sim: dict | None = None  # the simulator's setup (robots/ik.py RobotSetup), checked by `sim_setup`


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _number(value: Any, where: str) -> float:
    """A float from a number or an expression of numbers and `pi` with + - * /."""
    if isinstance(value, bool):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"{where}: expected a number, got {value!r}")

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError

    try:
        return ev(ast.parse(value.strip(), mode="eval").body)
    except (ValueError, SyntaxError, ZeroDivisionError):
        raise ValueError(f"{where}: cannot read {value!r} as a number (use e.g. 0.5, pi/6, -pi)") from None


def _pair(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"{where}: expected [low, high], got {value!r}")
    lo, hi = _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")
    if not lo < hi:
        raise ValueError(f"{where}: low {lo} must be below high {hi}")
    return lo, hi


def _names(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{where}: expected a list of names, got {value!r}")
    dup = sorted({v for v in value if list(value).count(v) > 1})
    if dup:
        raise ValueError(f"{where}: duplicated names {dup}")
    return tuple(value)


def read_urdf_joints(urdf_path: Path) -> tuple[list[str], dict[str, UrdfJoint]]:
    """Link names and joints of a URDF file (only what the spec checks need)."""
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{urdf_path}: invalid URDF XML: {e}") from None
    links = [el.get("name", "") for el in root.findall("link")]
    joints: dict[str, UrdfJoint] = {}
    for el in root.findall("joint"):
        lim = el.find("limit")
        lo = float(lim.get("lower", "-inf")) if lim is not None else -math.inf
        hi = float(lim.get("upper", "inf")) if lim is not None else math.inf
        if el.get("type") == "continuous":
            lo, hi = -math.inf, math.inf
        joints[el.get("name", "")] = UrdfJoint(
            el.get("name", ""),
            el.get("type", ""),
            el.find("parent").get("link"),
            el.find("child").get("link"),
            lo,
            hi,
        )
    return links, joints


def _path_joints(joints: dict[str, UrdfJoint], base: str, tip: str) -> list[str] | None:
    """Movable joints from `base` down to `tip`, in order; None if `tip` is not below `base`."""
    by_child = {j.child: j for j in joints.values()}
    out: list[str] = []
    link = tip
    while link != base:
        j = by_child.get(link)
        if j is None:
            return None
        if j.type != "fixed":
            out.append(j.name)
        link = j.parent
    return out[::-1]


def _read_mapping(path: Path) -> dict:
    if not path.exists():
        raise ValueError(f"{path}: robot spec file not found")
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: cannot parse the spec: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the spec must be a mapping, got {type(data).__name__}")
    return data


def load_spec(path: str | Path) -> RobotSpec:
    """Read and check a spec file against its URDF; errors name the file and the field."""
    path = Path(path).resolve()
    d = _read_mapping(path)
    p = str(path)

    def need(key: str) -> Any:
        if key not in d:
            raise ValueError(f"{p}: missing field '{key}'")
        return d[key]

    unknown = sorted(
        set(d)
        - {
            "name",
            "urdf",
            "base_link",
            "camera_link",
            "actions",
            "arms",
            "hand_motors",
            "limits",
            "collision",
            "sim",
            "description",
        }
    )
    if unknown:
        raise ValueError(f"{p}: unknown fields {unknown}")
    name = need("name")
    if not isinstance(name, str) or not name:
        raise ValueError(f"{p}: field 'name' must be a non-empty string")
    urdf_path = (path.parent / str(need("urdf"))).resolve()
    if not urdf_path.exists():
        raise ValueError(f"{p}: field 'urdf': file {urdf_path} not found")
    links, joints = read_urdf_joints(urdf_path)
    link_set = set(links)

    def link(value: Any, where: str) -> str:
        if not isinstance(value, str) or value not in link_set:
            raise ValueError(f"{p}: field '{where}': unknown link {value!r} in {urdf_path.name}")
        return value

    base = link(need("base_link"), "base_link")
    camera = d.get("camera_link")
    camera = None if camera is None else link(camera, "camera_link")
    actions = _names(need("actions"), f"{p}: field 'actions'")
    if not actions:
        raise ValueError(f"{p}: field 'actions' is empty")

    motors: dict[str, HandMotor] = {}
    driven: dict[str, str] = {}
    raw_motors = d.get("hand_motors") or {}
    if not isinstance(raw_motors, dict):
        raise ValueError(f"{p}: field 'hand_motors' must be a mapping of motor name -> definition")
    for mname, m in raw_motors.items():
        where = f"hand_motors.{mname}"
        if not isinstance(m, dict) or "joints" not in m:
            raise ValueError(f"{p}: field '{where}' must be a mapping with 'joints'")
        if mname in joints:
            raise ValueError(f"{p}: field '{where}': a motor may not share its name with a URDF joint")
        lo, hi = _pair(m.get("range", [-math.pi, math.pi]), f"{p}: field '{where}.range'")
        gain = _number(m.get("gain", 1.0), f"{p}: field '{where}.gain'")
        offset = _number(m.get("offset", 0.0), f"{p}: field '{where}.offset'")
        raw_joints = m["joints"]
        if isinstance(raw_joints, dict):  # per-joint [gain, offset]
            items = [(jn, _pair_any(v, f"{p}: field '{where}.joints.{jn}'")) for jn, v in raw_joints.items()]
        else:
            items = [(jn, (gain, offset)) for jn in _names(raw_joints, f"{p}: field '{where}.joints'")]
        for jn, _ in items:
            if jn not in joints or joints[jn].type == "fixed":
                raise ValueError(
                    f"{p}: field '{where}.joints': unknown or fixed joint {jn!r} in {urdf_path.name}"
                )
            if jn in driven:
                raise ValueError(
                    f"{p}: field '{where}.joints': joint {jn!r} is already driven by {driven[jn]!r}"
                )
            driven[jn] = mname
        motors[mname] = HandMotor(
            mname,
            tuple(j for j, _ in items),
            tuple(g for _, (g, _) in items),
            tuple(o for _, (_, o) in items),
            lo,
            hi,
        )

    for a in actions:
        if a in motors:
            continue
        if a not in joints or joints[a].type == "fixed":
            raise ValueError(
                f"{p}: field 'actions': {a!r} is neither a movable joint of {urdf_path.name} nor a hand motor"
            )
        if a in driven:
            raise ValueError(f"{p}: field 'actions': joint {a!r} is also driven by hand motor {driven[a]!r}")
    unused = sorted(set(motors) - set(actions))
    if unused:
        raise ValueError(f"{p}: field 'hand_motors': motors {unused} are not in 'actions'")

    raw_arms = need("arms")
    if not isinstance(raw_arms, dict) or not raw_arms:
        raise ValueError(f"{p}: field 'arms' must be a non-empty mapping of arm name -> definition")
    arms = []
    for aname, a in raw_arms.items():
        where = f"arms.{aname}"
        if not isinstance(a, dict):
            raise ValueError(f"{p}: field '{where}' must be a mapping")
        for key in ("joints", "end_effector", "keypoints"):
            if key not in a:
                raise ValueError(f"{p}: field '{where}': missing '{key}'")
        ajoints = _names(a["joints"], f"{p}: field '{where}.joints'")
        ee = link(a["end_effector"], f"{where}.end_effector")
        for jn in ajoints:
            if jn not in actions:
                raise ValueError(f"{p}: field '{where}.joints': {jn!r} is not in 'actions'")
        chain_joints = _path_joints(joints, base, ee)
        if chain_joints is None:
            raise ValueError(f"{p}: field '{where}.end_effector': {ee!r} is not below base link {base!r}")
        if list(ajoints) != chain_joints:
            raise ValueError(
                f"{p}: field '{where}.joints': must be the chain joints {base} -> {ee} in order: "
                f"{chain_joints}"
            )
        kps = _names(a["keypoints"], f"{p}: field '{where}.keypoints'")
        for k in kps:
            link(k, f"{where}.keypoints")
        hm = _names(a.get("hand_motors", []), f"{p}: field '{where}.hand_motors'")
        for m in hm:
            if m not in motors:
                raise ValueError(f"{p}: field '{where}.hand_motors': unknown hand motor {m!r}")
        arms.append(ArmSpec(aname, ajoints, ee, kps, hm))
    if len({len(a.keypoints) for a in arms}) != 1 or not arms[0].keypoints:
        raise ValueError(
            f"{p}: field 'arms.*.keypoints': every arm needs the same, non-zero number of keypoints"
        )

    overrides = d.get("limits") or {}
    if not isinstance(overrides, dict):
        raise ValueError(f"{p}: field 'limits' must be a mapping of action name -> [low, high]")
    limits: dict[str, tuple[float, float]] = {}
    for a in actions:
        if a in overrides:
            limits[a] = _pair(overrides[a], f"{p}: field 'limits.{a}'")
        elif a in motors:
            limits[a] = (motors[a].low, motors[a].high)
        else:
            lo, hi = joints[a].lower, joints[a].upper
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(
                    f"{p}: field 'limits': joint {a!r} has no finite URDF limits; give them here"
                )
            limits[a] = (lo, hi)
    bad = sorted(set(overrides) - set(actions))
    if bad:
        raise ValueError(f"{p}: field 'limits': {bad} are not in 'actions'")
    collision = d.get("collision")
    collision_path = None
    if collision is not None:
        collision_path = (path.parent / str(collision)).resolve()
        if not collision_path.is_file():
            raise ValueError(f"{p}: field 'collision': file {collision_path} not found")
    sim = _sim(d.get("sim"), p, {a.name for a in arms}, link_set, motors)
    return RobotSpec(
        name, path, urdf_path, base, camera, actions, tuple(arms), motors, limits, collision_path, sim
    )


def _sim(raw: Any, p: str, arms: set[str], links: set[str], motors: dict[str, HandMotor]) -> dict | None:
    """The `sim` section: boxes, shoulder_link, mirror, arm_points (per arm), hand_rest (per motor) and,
    optionally, person_distance ([near, far] m along x from the base: where the person stands)."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ValueError(f"{p}: field 'sim' must be a mapping")
    unknown = sorted(
        set(raw) - {"boxes", "shoulder_link", "mirror", "arm_points", "hand_rest", "person_distance"}
    )
    if unknown:
        raise ValueError(f"{p}: field 'sim': unknown fields {unknown}")
    out: dict[str, Any] = {}
    for key in ("boxes", "shoulder_link", "mirror", "arm_points"):
        v = raw.get(key)
        if not isinstance(v, dict) or set(v) != arms:
            raise ValueError(f"{p}: field 'sim.{key}' must map every arm {sorted(arms)}")
        out[key] = {}
        for arm, x in v.items():
            where = f"{p}: field 'sim.{key}.{arm}'"
            if key == "boxes":
                if not isinstance(x, list | tuple) or len(x) != 2:
                    raise ValueError(f"{where}: expected [[x, y, z], [x, y, z]] (low, high corner)")
                lo = tuple(_number(c, where) for c in x[0])
                hi = tuple(_number(c, where) for c in x[1])
                if len(lo) != 3 or len(hi) != 3 or not all(a < b for a, b in zip(lo, hi, strict=True)):
                    raise ValueError(f"{where}: the low corner must be below the high corner on x, y, z")
                out[key][arm] = (lo, hi)
            elif key == "mirror":
                if x not in ("l", "r"):
                    raise ValueError(f"{where}: the person's arm, l or r, got {x!r}")
                out[key][arm] = x
            else:
                names = (x,) if key == "shoulder_link" else _names(x, where)
                if key == "arm_points" and len(names) != 4:
                    raise ValueError(f"{where}: four links (shoulder, elbow, wrist, hand tip)")
                for n in names:
                    if n not in links:
                        raise ValueError(f"{where}: unknown link {n!r}")
                out[key][arm] = x if key == "shoulder_link" else tuple(names)
    rest = raw.get("hand_rest", {})
    if not isinstance(rest, dict) or set(rest) != set(motors):
        raise ValueError(f"{p}: field 'sim.hand_rest' must give every hand motor {sorted(motors)} a value")
    out["hand_rest"] = {m: _number(v, f"{p}: field 'sim.hand_rest.{m}'") for m, v in rest.items()}
    if "person_distance" in raw:
        where = f"{p}: field 'sim.person_distance'"
        near, far = _pair(raw["person_distance"], where)
        # In front of the robot and inside the simulated room (its floor ends 8 m out, the wall stands up
        # to 1.8 m behind the person).
        if not (near >= 0.3 and far <= 6.0):
            raise ValueError(f"{where}: [near, far] metres in front of the base, 0.3 to 6, got {[near, far]}")
        out["person_distance"] = (near, far)
    return out


def _pair_any(value: Any, where: str) -> tuple[float, float]:
    """[gain, offset] (any order of magnitude, no ordering rule)."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"{where}: expected [gain, offset], got {value!r}")
    return _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")
