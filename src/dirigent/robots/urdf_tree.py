"""A URDF as an editable kinematic tree: float64 forward kinematics of every link, joints locked into
fixed ones, a new root, extra links, and the mesh files it names (package:// resolved).

The importer (`robots/importer.py`) prepares someone else's URDF with it; nothing here guesses.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

MOVABLE = ("revolute", "continuous", "prismatic")


def origin_matrix(el: ET.Element | None) -> np.ndarray:
    """4x4 of an <origin xyz rpy> element (URDF rpy: fixed axes X, then Y, then Z)."""
    T = np.eye(4)
    if el is None:
        return T
    T[:3, :3] = Rotation.from_euler("xyz", _floats(el.get("rpy"), 3)).as_matrix()
    T[:3, 3] = _floats(el.get("xyz"), 3)
    return T


def set_origin(parent: ET.Element, T: np.ndarray) -> None:
    """Write T as `parent`'s <origin> (full float precision)."""
    el = parent.find("origin")
    if el is None:
        el = ET.SubElement(parent, "origin")
    rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
    el.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    el.set("rpy", " ".join(repr(float(v)) for v in rpy))


def _floats(text: str | None, n: int) -> list[float]:
    vals = [float(v) for v in text.split()] if text else [0.0] * n
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return vals


def motion(kind: str, axis: np.ndarray, q: float) -> np.ndarray:
    """4x4 motion of a joint of type `kind` about / along `axis` by q."""
    T = np.eye(4)
    if kind in ("revolute", "continuous"):
        T[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis) * q).as_matrix()
    elif kind == "prismatic":
        T[:3, 3] = axis / np.linalg.norm(axis) * q
    return T


def words(name: str) -> list[str]:
    """`name` split at _ - . and camelCase, lower case: "LShoulderPitch" -> l, shoulder, pitch."""
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", name)
    return [w for w in re.split(r"[_\-.\s]+", spaced.lower()) if w]


@dataclass
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None  # (master joint, multiplier, offset)
    element: ET.Element


class UrdfTree:
    """The links and joints of a URDF file, editable in place; `write` saves it."""

    def __init__(self, path: str | Path):
        self.path = Path(path).resolve()
        try:
            self.root_el = ET.parse(self.path).getroot()
        except (ET.ParseError, OSError) as e:
            raise ValueError(f"{self.path}: cannot read the URDF: {e}") from None
        if self.root_el.tag != "robot":
            raise ValueError(f"{self.path}: not a URDF (root element <{self.root_el.tag}>, expected <robot>)")
        self.name = self.root_el.get("name", self.path.stem)
        self._index()

    def _index(self) -> None:
        self.links: dict[str, ET.Element] = {el.get("name"): el for el in self.root_el.findall("link")}
        self.joints: dict[str, Joint] = {}
        for el in self.root_el.findall("joint"):
            name, kind = el.get("name"), el.get("type")
            parent, child = el.find("parent"), el.find("child")
            if parent is None or child is None:
                raise ValueError(f"{self.path}: joint {name!r} lacks <parent> or <child>")
            lim, mim, ax = el.find("limit"), el.find("mimic"), el.find("axis")
            lo = float(lim.get("lower", "-inf")) if lim is not None else -math.inf
            hi = float(lim.get("upper", "inf")) if lim is not None else math.inf
            if kind == "continuous":
                lo, hi = -math.inf, math.inf
            mimic = None
            if mim is not None:
                mimic = (mim.get("joint"), float(mim.get("multiplier", 1)), float(mim.get("offset", 0)))
            self.joints[name] = Joint(
                name,
                kind,
                parent.get("link"),
                child.get("link"),
                origin_matrix(el.find("origin")),
                np.array(_floats(ax.get("xyz") if ax is not None else "1 0 0", 3)),
                lo,
                hi,
                mimic,
                el,
            )
        self.by_child = {j.child: j for j in self.joints.values()}
        roots = [x for x in self.links if x not in self.by_child]
        if len(roots) != 1:
            raise ValueError(f"{self.path}: expected one root link, found {roots}")
        self.root = roots[0]
        self.children: dict[str, list[Joint]] = {x: [] for x in self.links}
        for j in self.joints.values():
            if j.parent not in self.links or j.child not in self.links:
                raise ValueError(f"{self.path}: joint {j.name!r} names an unknown link")
            self.children[j.parent].append(j)

    # ------------------------------------------------------------------ structure
    def movable(self) -> list[Joint]:
        return [j for j in self.joints.values() if j.type in MOVABLE]

    def chain(self, link: str, top: str | None = None) -> list[Joint]:
        """Joints from `top` (default: the root) down to `link`, in order."""
        out: list[Joint] = []
        while link != (top or self.root):
            j = self.by_child.get(link)
            if j is None:
                raise ValueError(f"{self.path}: link {link!r} is not below {top or self.root!r}")
            out.append(j)
            link = j.parent
        return out[::-1]

    def ancestors(self, link: str) -> list[str]:
        """`link`, its parent, ..., the root."""
        out = [link]
        while out[-1] in self.by_child:
            out.append(self.by_child[out[-1]].parent)
        return out

    def subtree(self, link: str) -> list[str]:
        out, todo = [], [link]
        while todo:
            x = todo.pop()
            out.append(x)
            todo.extend(j.child for j in self.children[x])
        return out

    def depth(self, link: str) -> int:
        return len(self.ancestors(link)) - 1

    # ------------------------------------------------------------------ kinematics
    def joint_values(self, q: dict[str, float]) -> dict[str, float]:
        """Every movable joint's value: q's, mimic joints from their masters, the rest 0."""
        out = {j.name: float(q.get(j.name, 0.0)) for j in self.movable()}
        for j in self.movable():
            if j.mimic is not None and j.name not in q:
                master, mult, off = j.mimic
                out[j.name] = mult * out.get(master, 0.0) + off
        return out

    def link_poses(self, q: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """4x4 of every link in the root frame (float64) at joint values q (mimic joints follow)."""
        values = self.joint_values(q or {})
        poses = {self.root: np.eye(4)}
        todo = [self.root]
        while todo:
            x = todo.pop()
            for j in self.children[x]:
                poses[j.child] = poses[x] @ j.origin @ motion(j.type, j.axis, values.get(j.name, 0.0))
                todo.append(j.child)
        return poses

    # ------------------------------------------------------------------ edits
    def lock(self, name: str, value: float) -> None:
        """Make joint `name` fixed at `value` (its motion baked into the origin)."""
        j = self.joints[name]
        T = j.origin @ motion(j.type, j.axis, value)
        el = j.element
        el.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for sub in el.findall(tag):
                el.remove(sub)
        set_origin(el, T)
        self._index()

    def drop_mimic_tags(self) -> None:
        """Remove <mimic> (the spec's hand motors couple those joints instead)."""
        for j in self.joints.values():
            for sub in j.element.findall("mimic"):
                j.element.remove(sub)

    def add_link(self, name: str, parent: str, T: np.ndarray, joint: str | None = None) -> None:
        """A new empty link fixed to `parent` at T (parent frame)."""
        if name in self.links:
            raise ValueError(f"{self.path}: link {name!r} exists already")
        ET.SubElement(self.root_el, "link", {"name": name})
        el = ET.SubElement(self.root_el, "joint", {"name": joint or f"{name}_joint", "type": "fixed"})
        ET.SubElement(el, "parent", {"link": parent})
        ET.SubElement(el, "child", {"link": name})
        set_origin(el, T)
        self._index()

    def add_root(self, name: str, T_root_in_new: np.ndarray) -> None:
        """A new root link; the old root sits at T (new root frame)."""
        if name in self.links:
            raise ValueError(f"{self.path}: link {name!r} exists already")
        old = self.root
        self.root_el.insert(0, ET.Element("link", {"name": name}))
        el = ET.SubElement(self.root_el, "joint", {"name": f"{name}_joint", "type": "fixed"})
        ET.SubElement(el, "parent", {"link": name})
        ET.SubElement(el, "child", {"link": old})
        set_origin(el, T_root_in_new)
        self._index()

    def strip(self, tags: tuple[str, ...] = ("transmission", "gazebo")) -> None:
        """Drop simulator/controller elements nothing here reads."""
        for tag in tags:
            for el in self.root_el.findall(tag):
                self.root_el.remove(el)

    def write(self, path: str | Path) -> None:
        ET.indent(self.root_el)
        Path(path).write_text(ET.tostring(self.root_el, encoding="unicode") + "\n")

    # ------------------------------------------------------------------ meshes
    def mesh_elements(self) -> list[tuple[str, str, ET.Element]]:
        """(link, 'visual' | 'collision', <mesh>) for every mesh the URDF names."""
        out = []
        for lname, link in self.links.items():
            for kind in ("visual", "collision"):
                for part in link.findall(kind):
                    for mesh in part.iter("mesh"):
                        out.append((lname, kind, mesh))
        return out

    def resolve(self, filename: str, package_dirs: dict[str, Path] | None = None) -> Path:
        """The file a mesh `filename` names: package://PKG/..., file://..., absolute or URDF-relative."""
        if filename.startswith("file://"):
            p = Path(filename[len("file://") :])
        elif filename.startswith("package://"):
            pkg, _, rest = filename[len("package://") :].lstrip("/").partition("/")
            base = (package_dirs or {}).get(pkg) or find_package(self.path.parent, pkg)
            if base is None:
                raise ValueError(
                    f"{self.path}: mesh {filename!r}: cannot find package {pkg!r} above the URDF; "
                    f"give it with --package-dir {pkg}=PATH"
                )
            p = base / rest
        else:
            p = self.path.parent / filename
        if not p.is_file():
            raise ValueError(f"{self.path}: mesh {filename!r}: file {p} not found")
        return p


def find_package(start: Path, pkg: str) -> Path | None:
    """The folder of ROS package `pkg`: a parent of `start` named so or holding its package.xml."""
    for d in [start, *start.parents]:
        if d.name == pkg:
            return d
        xml = d / "package.xml"
        if xml.is_file():
            m = re.search(r"<name>\s*([^<\s]+)\s*</name>", xml.read_text(errors="replace"))
            if m and m.group(1) == pkg:
                return d
    return None
