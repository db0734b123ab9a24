"""The eye-camera view: a MuJoCo scene with one skinned participant in a room, rendered offscreen.

World frame = the robot's base frame (x forward from the robot, z up, floor at z = 0). The person stands at
+x facing the robot; the camera sits at the robot's eye-camera position and looks at the person.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dirigent.data.keypoints import COCO17
from dirigent.utils.gl import fix_offscreen_context

from . import choose_gl_backend
from .human import N_ARM, ArmModel, joint_axes, sway_rotations
from .participants import GROUPS, MATERIALS, SIDES, TORSO_KEYPOINTS, Participant

choose_gl_backend()
import mujoco  # noqa: E402  (the GL backend must be chosen first)

fix_offscreen_context()

SKIN_GROUP = 1
PLANE_GRID = 0.5
"""Metres between the grid lines MuJoCo draws a plane with (its lighting is per vertex of that grid). At 0.1
the floor and wall were 30k quads, a third of a 128 px frame's draw; at 0.5 a frame differs by at most 1 level
of 255 (benchmarks/render_profile.py, Zen 3: 2.3 ms less a frame)."""


@dataclasses.dataclass
class SceneStyle:
    """What changes from one recording to the next: room, light, camera aim."""

    wall_rgb: tuple[float, float, float] = (0.78, 0.76, 0.72)
    wall_rgb2: tuple[float, float, float] = (0.70, 0.68, 0.64)
    wall_texture: str = "flat"
    """flat, checker or gradient."""
    wall_distance: float = 1.2
    """Metres behind the person."""
    floor_rgb: tuple[float, float, float] = (0.45, 0.42, 0.40)
    floor_rgb2: tuple[float, float, float] = (0.38, 0.35, 0.33)
    light_dir: tuple[float, float, float] = (-0.4, 0.2, -1.0)
    light_diffuse: float = 0.6
    ambient: float = 0.35
    headlight: float = 0.25
    look_height: float = 0.74
    """Height of the point on the person the camera aims at, as a fraction of the body height."""
    cam_jitter_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cam_jitter_rot: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Small extra rotation (rad) of the camera about its x, y, z axes."""
    fovy: float = 54.0
    """Vertical field of view in degrees."""
    sensor_noise: float = 0.0
    """Std of the camera's per-pixel noise, in 8-bit levels (0 = none)."""
    noise_seed: int = 0
    """Seed of the sensor noise (frames are noisy in the order they are rendered)."""


SCENES = ("random", "lab")


def lab_style(rng: np.random.Generator) -> SceneStyle:
    """The one fixed recording room of `--scene lab` (as a real lab would be); only the noise differs."""
    return SceneStyle(
        wall_rgb=(0.74, 0.73, 0.70),
        wall_rgb2=(0.66, 0.65, 0.62),
        wall_texture="flat",
        wall_distance=1.3,
        floor_rgb=(0.42, 0.40, 0.38),
        floor_rgb2=(0.36, 0.34, 0.32),
        light_dir=(-0.3, 0.2, -1.0),
        light_diffuse=0.6,
        ambient=0.35,
        headlight=0.25,
        look_height=0.74,
        fovy=54.0,
        sensor_noise=2.0,
        noise_seed=int(rng.integers(2**31)),
    )


def scene_style(scene: str, rng: np.random.Generator) -> SceneStyle:
    """The style of one recording for a scene kind ("random" rooms or the fixed "lab")."""
    if scene == "random":
        return random_style(rng)
    if scene == "lab":
        return lab_style(rng)
    raise ValueError(f"unknown scene {scene!r}; known: {list(SCENES)}")


def random_style(rng: np.random.Generator) -> SceneStyle:
    """A random room, light and small camera offset."""
    u = rng.uniform
    base = np.array([u(0.45, 0.9), u(0.45, 0.9), u(0.45, 0.9)])
    base = 0.6 * base + 0.4 * base.mean()  # muted wall colours
    tex = str(rng.choice(["flat", "flat", "checker", "gradient"]))
    floor = np.full(3, u(0.25, 0.6)) * np.array([u(0.9, 1.1), u(0.85, 1.0), u(0.75, 0.95)])
    return SceneStyle(
        wall_rgb=tuple(float(x) for x in base),
        wall_rgb2=tuple(float(x) for x in base * u(0.8, 0.95)),
        wall_texture=tex,
        wall_distance=float(u(0.8, 1.8)),
        floor_rgb=tuple(float(x) for x in floor),
        floor_rgb2=tuple(float(x) for x in floor * 0.85),
        light_dir=(float(u(-0.8, 0.3)), float(u(-0.7, 0.7)), -1.0),
        light_diffuse=float(u(0.4, 0.75)),
        ambient=float(u(0.25, 0.45)),
        headlight=float(u(0.1, 0.35)),
        look_height=float(u(0.71, 0.77)),
        cam_jitter_pos=tuple(float(x) for x in rng.normal(0, 0.01, 3)),
        cam_jitter_rot=tuple(float(x) for x in rng.normal(0, 0.015, 3)),
        fovy=float(u(52.0, 56.0)),
        sensor_noise=float(u(1.0, 4.0)),
        noise_seed=int(rng.integers(2**31)),
    )


def _rotz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _small_rotation(r: tuple[float, float, float]) -> np.ndarray:
    from .human import rotations

    R = np.eye(3)
    for i, a in enumerate(r):
        axis = np.eye(3)[i]
        R = R @ rotations(np.array([a]), axis)[0]
    return R


def person_transform(person: Participant) -> tuple[np.ndarray, np.ndarray]:
    """(rotation [3,3], translation [3]) from the person frame to the robot base frame."""
    st = person.stance
    # The person frame faces -y; turning it by -90 degrees about z makes it face -x, i.e. the robot.
    R = _rotz(-np.pi / 2 + st.get("yaw", 0.0))
    return R, np.array([st["distance"], st.get("lateral", 0.0), 0.0])


def look_at_camera(camera_pose: np.ndarray, target: np.ndarray, style: SceneStyle) -> np.ndarray:
    """Optical frame [4,4] (x right, y down, z forward) at the eye-camera position, aimed at `target`."""
    pose = np.asarray(camera_pose, dtype=np.float64)
    pos = pose[:3, 3] + np.asarray(style.cam_jitter_pos)
    forward = pose[:3, 2]
    if forward[0] < 0.5:
        raise ValueError(
            f"camera pose looks along {forward.round(3).tolist()}: expected the optical z axis "
            "(forward) to point to +x, where the participant stands"
        )
    z = target - pos
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1) @ _small_rotation(style.cam_jitter_rot)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = R, pos
    return out


def _fmt(a) -> str:
    return " ".join(f"{float(v):.5g}" for v in np.asarray(a).reshape(-1))


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=np.float64).reshape(-1))
    return q


def scene_xml(
    person: Participant, style: SceneStyle, cam: np.ndarray, shadow_size: int = 512, resolution: int = 256
) -> str:
    """The MJCF of the room, the skinned person and the camera `cam` (optical frame [4,4])."""
    R, t = person_transform(person)
    root_quat = _quat(R)
    st = person.stance
    wall_x = st["distance"] + style.wall_distance
    repeat = 6 if style.wall_texture == "checker" else 1
    shadows = "true" if shadow_size > 0 else "false"
    diffuse = _fmt([style.light_diffuse] * 3)
    # MuJoCo cameras look along -z with y up: flip the optical y and z axes.
    cx, cy = cam[:3, 0], -cam[:3, 1]
    j = {side: person.joints[i] for i, side in enumerate(SIDES)}
    parts = [
        f"""<mujoco model="diri-{person.name}">
<compiler angle="radian"/>
<visual><quality shadowsize="{max(shadow_size, 64)}" offsamples="0"/>
<headlight ambient="{style.ambient:.3f} {style.ambient:.3f} {style.ambient:.3f}"
 diffuse="{style.headlight:.3f} {style.headlight:.3f} {style.headlight:.3f}" specular="0.05 0.05 0.05"/>
<map znear="0.05" zfar="20"/><global offwidth="{max(resolution, 64)}" offheight="{max(resolution, 64)}"/>
</visual>
<asset>
<texture name="wall" type="2d" builtin="{style.wall_texture}"
 rgb1="{_fmt(style.wall_rgb)}" rgb2="{_fmt(style.wall_rgb2)}" width="256" height="256"/>
<material name="wall" texture="wall" texrepeat="{repeat} 3" specular="0.05"/>
<texture name="floor" type="2d" builtin="checker" rgb1="{_fmt(style.floor_rgb)}"
 rgb2="{_fmt(style.floor_rgb2)}" width="256" height="256"/>
<material name="floor" texture="floor" texrepeat="8 8" specular="0.1"/>"""
    ]
    spec = {
        "skin": (0.25, 0.4),
        "shirt": (0.05, 0.1),
        "trousers": (0.05, 0.1),
        "hair": (0.15, 0.3),
        "shoes": (0.2, 0.4),
        "eyes": (0.5, 0.8),
    }
    for i, m in enumerate(MATERIALS):
        sp, sh = spec[m]
        parts.append(
            f'<material name="p_{m}" rgba="{_fmt(person.colors[i])} 1" specular="{sp}" shininess="{sh}"/>'
        )
    parts.append("</asset>")
    parts.append(f"""<worldbody>
<light name="key" directional="true" castshadow="{shadows}" dir="{_fmt(style.light_dir)}" pos="0 0 4"
 diffuse="{diffuse}" specular="0.1 0.1 0.1"/>
<geom name="floor" type="plane" size="8 8 {PLANE_GRID}" material="floor"/>
<geom name="wall" type="plane" size="4 3 {PLANE_GRID}" pos="{wall_x:.4f} 0 3" zaxis="-1 0 0" material="wall"/>
<camera name="eye" pos="{_fmt(cam[:3, 3])}" xyaxes="{_fmt(cx)} {_fmt(cy)}" fovy="{style.fovy:.3f}"/>
<body name="torso" pos="{_fmt(t)}" quat="{_fmt(root_quat)}">
<inertial pos="0 0 1" mass="60" diaginertia="5 5 1"/>
<joint name="sway_fwd" type="hinge" axis="1 0 0" limited="false"/>
<joint name="sway_side" type="hinge" axis="0 1 0" limited="false"/>""")
    for side in SIDES:
        ax = joint_axes(side)
        S, E0, W0, _ = j[side]
        names = ["flex", "abd", "rot", "elbow", "wflex", "wdev"]
        hinge = [
            f'<joint name="{side}_{names[k]}" type="hinge" axis="{_fmt(ax[k])}" limited="false"/>'
            for k in range(N_ARM)
        ]
        inertial = '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
        parts.append(
            f'<body name="upper_{side}" pos="{_fmt(S)}">{inertial}{"".join(hinge[0:3])}'
            f'<body name="fore_{side}" pos="{_fmt(E0 - S)}">{inertial}{hinge[3]}'
            f'<body name="hand_{side}" pos="{_fmt(W0 - E0)}">{inertial}{"".join(hinge[4:6])}'
            f"</body></body></body>"
        )
    parts.append("</body></worldbody><deformable>")
    parts.extend(_skins(person))
    parts.append("</deformable></mujoco>")
    return "\n".join(parts)


def _skins(person: Participant) -> list[str]:
    out = []
    for mi, m in enumerate(MATERIALS):
        faces = person.faces[person.face_material == mi]
        if len(faces) == 0:
            continue
        used, inverse = np.unique(faces.reshape(-1), return_inverse=True)
        local_faces = inverse.reshape(-1, 3)
        bones = []
        for gi, g in enumerate(GROUPS):
            vid, w = [], []
            for k in range(2):
                sel = (person.bone_ids[used, k] == gi) & (person.bone_weights[used, k] > 0)
                vid.append(np.flatnonzero(sel))
                w.append(person.bone_weights[used, k][sel])
            vids, ws = np.concatenate(vid), np.concatenate(w)
            if len(vids) == 0:
                continue
            bones.append(
                f'<bone body="{g}" bindpos="{_fmt(person.bind_pos[gi])}" '
                f'bindquat="{_fmt(_quat(person.bind_rot[gi]))}" vertid="{" ".join(map(str, vids))}" '
                f'vertweight="{_fmt(ws)}"/>'
            )
        out.append(
            f'<skin name="skin_{m}" material="p_{m}" group="{SKIN_GROUP}" '
            f'vertex="{_fmt(person.vertices[used])}" face="{" ".join(map(str, local_faces.reshape(-1)))}">'
            + "".join(bones)
            + "</skin>"
        )
    return out


class SceneRenderer:
    """Renders one participant for one recording's style; `render(q)` takes both arms' joint values."""

    def __init__(
        self,
        person: Participant,
        style: SceneStyle,
        camera_pose: np.ndarray,
        resolution: int = 256,
        shadow_size: int = 0,
    ):
        """shadow_size: shadow map size in pixels, 0 for no shadows (the default: 3x faster on a CPU)."""
        self.person = person
        self.style = style
        self.resolution = resolution
        R, t = person_transform(person)
        self.R, self.t = R, t
        target = R @ np.array([0.0, 0.0, style.look_height * person.height]) + t
        self.cam = look_at_camera(camera_pose, target, style)
        self.model = mujoco.MjModel.from_xml_string(
            scene_xml(person, style, self.cam, shadow_size, resolution)
        )
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, resolution, resolution)
        self.arms = ArmModel(person)
        self._qadr = {
            side: [
                self.model.joint(f"{side}_{n}").qposadr[0]
                for n in ("flex", "abd", "rot", "elbow", "wflex", "wdev")
            ]
            for side in SIDES
        }
        self._sway = [self.model.joint(n).qposadr[0] for n in ("sway_fwd", "sway_side")]
        self._noise = np.random.default_rng(style.noise_seed)
        self._hidden = mujoco.MjvOption()
        self._hidden.skingroup[SKIN_GROUP] = 0
        self._pixels = np.empty((resolution, resolution, 3), dtype=np.uint8)

    def set_pose(self, q: dict[str, np.ndarray]) -> None:
        for side in SIDES:
            self.data.qpos[self._qadr[side]] = q[side]
        self.data.qpos[self._sway] = q.get("sway", (0.0, 0.0))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def render(self, q: dict[str, np.ndarray], person_visible: bool = True) -> np.ndarray:
        """HxWx3 uint8 frame for arm joint values q = {"l": [6], "r": [6]} (and optionally "sway": [2])."""
        self.set_pose(q)
        if person_visible:
            self.renderer.update_scene(self.data, camera="eye")
        else:
            self.renderer.update_scene(self.data, camera="eye", scene_option=self._hidden)
        img = self.renderer.render(out=self._pixels)
        if self.style.sensor_noise > 0:
            # In place, in the order (and so to the bits) of clip(rint(img + noise.astype(float32))).
            noise = self._noise.normal(0.0, self.style.sensor_noise, img.shape).astype(np.float32)
            noise += img
            np.rint(noise, out=noise)
            np.clip(noise, 0, 255, out=noise)
            return noise.astype(np.uint8)
        return img.copy()

    def keypoints(self, q: dict[str, np.ndarray]) -> np.ndarray:
        """[N, 17, 3] COCO-17 (u, v in [0, 1], visibility 2 in view / 0 outside) for q = {side: [N, 6]}."""
        return project(self._keypoints_world(q), self.cam, self.style.fovy)

    def keypoints_with_depth(self, q: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """`keypoints(q)` and each keypoint's depth [N, 17] along the camera's optical axis (metres)."""
        world = self._keypoints_world(q)
        return project(world, self.cam, self.style.fovy), camera_depth(world, self.cam)

    def _keypoints_world(self, q: dict[str, np.ndarray]) -> np.ndarray:
        """[N, 17, 3] COCO-17 keypoints in world coordinates for q = {side: [N, 6], "sway": [N, 2]}."""
        n = len(np.atleast_2d(q["l"]))
        pts = np.zeros((n, len(COCO17), 3))
        for k, name in enumerate(TORSO_KEYPOINTS):
            pts[:, COCO17.index(name)] = self.person.torso_keypoints[k]
        for side, word in (("l", "left"), ("r", "right")):
            joints, _ = self.arms.fk(np.atleast_2d(q[side]), side)
            for k, part in enumerate(("shoulder", "elbow", "wrist")):
                pts[:, COCO17.index(f"{word}_{part}")] = joints[:, k]
        if "sway" in q:
            pts = np.einsum("nij,nkj->nki", sway_rotations(np.atleast_2d(q["sway"])), pts)
        return pts @ self.R.T + self.t

    def close(self) -> None:
        self.renderer.close()


def camera_frame(points: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """[..., 3] world points -> [..., 3] in the optical frame `cam` (x right, y down, z along the view)."""
    return (points - cam[:3, 3]) @ cam[:3, :3]


def camera_depth(points: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """[..., 3] world points -> [...] depth along the optical axis of `cam` (metres, > 0 in front)."""
    return camera_frame(points, cam)[..., 2]


def project(points: np.ndarray, cam: np.ndarray, fovy_deg: float) -> np.ndarray:
    """[..., 3] world points -> [..., 3] (u, v, visibility) for a square image from optical frame `cam`."""
    rel = camera_frame(points, cam)
    z = rel[..., 2]
    f = 1.0 / (2.0 * np.tan(np.radians(fovy_deg) / 2.0))
    safe = np.where(z > 1e-6, z, 1e-6)
    u = 0.5 + f * rel[..., 0] / safe
    v = 0.5 + f * rel[..., 1] / safe
    vis = (z > 1e-6) & (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
    return np.stack([np.clip(u, -1, 2), np.clip(v, -1, 2), np.where(vis, 2.0, 0.0)], axis=-1)
