"""`RobotRenderer`: a robot's URDF shapes rendered offscreen with MuJoCo, posed by the project's own FK.

Every link with visual shapes becomes a mocap body whose pose is set from `robot.link_poses(q)`, so the
picture is exactly what the FK (and so the training loss and the safety checks) compute, hands included.
`render(q, ghost=q2)` draws q solid and q2 as a translucent ghost. The default camera faces the robot from
where the demonstrator stands, so the picture reads like a mirror of the person.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dirigent.utils.gl import choose_gl_backend, fix_offscreen_context

choose_gl_backend()
import mujoco  # noqa: E402  (after the GL backend is chosen)

fix_offscreen_context()

GHOST_ALPHA = 0.28
# The default camera per robot (eye, aim; base frame, m): in front, where a demonstrator would stand.
VIEWS = {"nicol": ((2.3, -0.35, 1.5), (0.25, 0.0, 1.12)), "nico": ((1.05, -0.55, 0.95), (0.12, -0.1, 0.6))}


def _floats(text: str | None, default: str) -> list[float]:
    return [float(v) for v in (text or default).split()]


def _visuals(urdf: str, folder: Path | None = None) -> dict[str, list[dict[str, Any]]]:
    """link -> [{type, size, pos, quat (w, x, y, z), rgba[, file, scale]}] from the URDF's visual elements.

    Mesh files are relative to `folder` (the URDF's); a robot folder made by `robots import` has only
    STL / OBJ, which MuJoCo reads.
    """
    root = ET.fromstring(urdf)
    colors = {
        m.get("name"): _floats(m.find("color").get("rgba"), "0.7 0.7 0.7 1")
        for m in root.iter("material")
        if m.find("color") is not None
    }
    out: dict[str, list[dict[str, Any]]] = {}
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            origin = vis.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
            rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
            x, y, z, w = Rotation.from_euler("xyz", rpy).as_quat()  # URDF rpy: fixed axes X, Y, Z
            geom = vis.find("geometry")
            shape = geom[0] if geom is not None and len(geom) else None
            if shape is None:
                continue
            if shape.tag == "box":
                kind, size = "box", [s / 2 for s in _floats(shape.get("size"), "0.1 0.1 0.1")]
            elif shape.tag == "cylinder":
                kind, size = "cylinder", [float(shape.get("radius")), float(shape.get("length")) / 2]
            elif shape.tag == "sphere":
                kind, size = "sphere", [float(shape.get("radius"))]
            elif shape.tag == "mesh" and folder is not None:
                path = folder / shape.get("filename", "")
                if path.suffix.lower() not in (".stl", ".obj") or not path.is_file():
                    raise ValueError(
                        f"{folder}: mesh {shape.get('filename')!r} is not an STL / OBJ file here "
                        "(`dirigent robots import` copies and converts a URDF's meshes)"
                    )
                kind, size = "mesh", []
            else:
                continue
            mat = vis.find("material")
            rgba = colors.get(mat.get("name") if mat is not None else None, [0.7, 0.7, 0.7, 1.0])
            if mat is not None and mat.find("color") is not None:
                rgba = _floats(mat.find("color").get("rgba"), "0.7 0.7 0.7 1")
            g = {"type": kind, "size": size, "pos": xyz, "quat": [w, x, y, z], "rgba": rgba}
            if kind == "mesh":
                g["file"] = str(path.resolve())
                g["scale"] = _floats(shape.get("scale"), "1 1 1")
            out.setdefault(link.get("name"), []).append(g)
    return out


def _mjcf(
    visuals: dict[str, list[dict[str, Any]]],
    size: int,
    ghost: bool,
    eye,
    target,
    extra: str = "",
    fovy: float = 40,
) -> str:
    meshes: dict[tuple[str, tuple[float, ...]], str] = {}
    for gs in visuals.values():
        for g in gs:
            if g["type"] == "mesh":
                meshes.setdefault((g["file"], tuple(g["scale"])), f"mesh{len(meshes)}")

    def geoms(link: str, alpha: float | None) -> str:
        parts = []
        for g in visuals[link]:
            rgba = list(g["rgba"][:3]) + [g["rgba"][3] if alpha is None else alpha]
            shape = (
                f'type="mesh" mesh="{meshes[(g["file"], tuple(g["scale"]))]}"'
                if g["type"] == "mesh"
                else f'type="{g["type"]}" size="{" ".join(map(str, g["size"]))}"'
            )
            parts.append(
                f'<geom {shape} pos="{" ".join(map(str, g["pos"]))}" quat="{" ".join(map(str, g["quat"]))}" '
                f'rgba="{" ".join(map(str, rgba))}" contype="0" conaffinity="0" mass="0"/>'
            )
        return "".join(parts)

    mesh_assets = "".join(
        f'<mesh name="{name}" file="{file}" scale="{" ".join(map(str, scale))}"/>'
        for (file, scale), name in meshes.items()
    )

    bodies = "".join(f'<body name="{link}" mocap="true">{geoms(link, None)}</body>' for link in visuals)
    if ghost:
        bodies += "".join(
            f'<body name="{link}__ghost" mocap="true">{geoms(link, GHOST_ALPHA)}</body>' for link in visuals
        )
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    right = np.cross(fwd, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    up /= np.linalg.norm(up)
    axes = " ".join(f"{v:.6f}" for v in (*right, *up))
    return f"""<mujoco>
  <visual><global offwidth="{size}" offheight="{size}"/><headlight ambient="0.45 0.45 0.45"/>
    <quality shadowsize="0" numslices="12" numstacks="6" numquads="1" offsamples="0"/></visual>
  <asset><texture type="skybox" builtin="gradient" rgb1="0.93 0.94 0.96" rgb2="0.72 0.75 0.8" width="64"
     height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.86 0.86 0.84" rgb2="0.78 0.78 0.76"
     width="256" height="256"/><material name="grid" texture="grid" texrepeat="8 8"/>{mesh_assets}</asset>
  <worldbody>
    <light pos="2 -1 3" dir="-0.5 0.3 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <geom type="plane" size="4 4 0.1" material="grid" contype="0" conaffinity="0"/>
    <camera name="front" pos="{" ".join(map(str, eye))}" xyaxes="{axes}" fovy="{fovy}"/>
    {bodies}
    {extra}
  </worldbody>
</mujoco>"""


def default_view(robot: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(eye, aim) in front of any robot: aimed between its shoulders and hands, far enough for both arms."""
    with torch.no_grad():
        fk = robot.forward_kinematics(robot.mid_configuration().double())
    kp = fk.keypoints[0].numpy().reshape(-1, 3)
    shoulders = fk.keypoints[0, :, 0].numpy()
    reach = float(np.linalg.norm(kp - shoulders.mean(0), axis=1).max())
    target = shoulders.mean(0) - (0.0, 0.0, 0.15 * reach)
    d = 3.2 * max(reach, 0.3)
    eye = target + np.array([1.0, -0.15, 0.2]) * d
    return tuple(map(float, eye)), tuple(map(float, target))


class RobotRenderer:
    """See the module docstring. `eye`/`target`: camera position and aim in the robot's base frame."""

    def __init__(
        self,
        robot: Any,
        size: int = 256,
        ghost: bool = True,
        eye: tuple[float, float, float] | None = None,
        target: tuple[float, float, float] | None = None,
        extra_xml: str = "",
        fovy: float = 40.0,
    ) -> None:
        """`extra_xml`: more MJCF worldbody elements (a table, objects as mocap bodies: see `set_body`)."""
        self.robot = robot
        self.size = int(size)
        view = VIEWS.get(robot.name) or default_view(robot)
        eye, target = eye or view[0], target or view[1]
        visuals = _visuals(robot.urdf_path.read_text(), robot.urdf_path.parent)
        self.links = [link for link in visuals if link in robot.link_names]
        visuals = {link: visuals[link] for link in self.links}
        self.model = mujoco.MjModel.from_xml_string(
            _mjcf(visuals, self.size, ghost, eye, target, extra_xml, fovy)
        )
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, self.size, self.size)
        self.ghost = ghost
        self._mocap = {
            (link, g): int(self.model.body(link + ("__ghost" if g else "")).mocapid[0])
            for link in self.links
            for g in ((False, True) if ghost else (False,))
        }

    def _pose(self, q: np.ndarray, ghost: bool) -> None:
        qt = torch.from_numpy(np.asarray(q, dtype=np.float32).reshape(1, -1))
        with torch.no_grad():
            poses = self.robot.link_poses(qt, self.links)
        quat = np.zeros(4)
        for link in self.links:
            T = poses[link][0].double().numpy()
            i = self._mocap[(link, ghost)]
            self.data.mocap_pos[i] = T[:3, 3]
            mujoco.mju_mat2Quat(quat, T[:3, :3].reshape(-1))
            self.data.mocap_quat[i] = quat

    def set_body(self, name: str, pos: np.ndarray, quat: np.ndarray | None = None) -> None:
        """Place a mocap body of `extra_xml` (position in the base frame, quaternion w, x, y, z)."""
        i = int(self.model.body(name).mocapid[0])
        self.data.mocap_pos[i] = pos
        if quat is not None:
            self.data.mocap_quat[i] = quat

    def render(self, q: np.ndarray, ghost: np.ndarray | None = None) -> np.ndarray:
        """uint8 [size, size, 3] of the robot at q (and a translucent ghost at `ghost`, if given)."""
        self._pose(q, False)
        if self.ghost:
            far = ghost is None
            self._pose(q if far else ghost, True)
            if far:  # no ghost this time: park it out of view
                for link in self.links:
                    self.data.mocap_pos[self._mocap[(link, True)]] = (0.0, 0.0, -50.0)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera and light poses (mj_kinematics leaves them)
        self.renderer.update_scene(self.data, camera="front")
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()
