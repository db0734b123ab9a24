"""Simulated participants: a skinned body mesh, clothing colours, where they stand and how they imitate.

A participant is stored as one `.npz` (see `save_participant`): the Anny rest mesh bound to seven rigid
bodies (torso and, per arm, upper arm, forearm, hand), the arm joint centres, the fixed COCO keypoints of
the torso, colours and a JSON block with the body description, stance and imitation traits. Loading needs
only numpy. Person frame: x = the person's left, -y = where the person faces, z up, feet at z = 0.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from dirigent.data.keypoints import COCO17_TORSO

FORMAT_VERSION = 1
ASSETS = Path(__file__).resolve().parent / "assets"
MATERIALS = ("skin", "shirt", "trousers", "hair", "shoes", "eyes")
GROUPS = ("torso", "upper_l", "fore_l", "hand_l", "upper_r", "fore_r", "hand_r")
SIDES = ("l", "r")
# COCO-17 keypoints fixed to the torso body; the arm ones come from the arm model.
TORSO_KEYPOINTS = COCO17_TORSO
STANCE_DISTANCE = (1.9, 2.2)
"""Where participants are built to stand (m from the robot's base along x): in front of NICOL. A robot's
`sim.person_distance` moves them there (`place`)."""


@dataclasses.dataclass
class ImitationTraits:
    """How one person imitates (the paper's P_P, P_M, P_A), fixed per person (see `draw_traits`)."""

    perception_noise: float = 0.02
    """Std (m) of the slowly varying error in the perceived robot hand position."""
    depth_noise_factor: float = 1.8
    """Extra factor on the perception noise along the viewing axis (depth is hard to judge)."""
    lag: float = 0.3
    """Mean perception delay (s): what the person sees is this old."""
    lag_jitter: float = 0.04
    """Std (s) of the slow variation of the delay."""
    anticipation: float = 0.2
    """How far ahead (s) the person extrapolates the robot's motion; the effective lag is lag - this."""
    velocity_smoothing: float = 0.35
    """Time constant (s) of the person's velocity estimate (sets the overshoot at the robot's reversals)."""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Personal factor on the hand's displacement from the box centre per axis (forward, lateral, up)."""
    offset_l: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Personal offset (m) of the left hand target (forward, lateral-outward, up)."""
    offset_r: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Personal offset (m) of the right hand target (forward, lateral-outward, up)."""
    elbow_abduction: float = 0.25
    """Preferred shoulder abduction (rad), the posture the arm IK is pulled towards."""
    humeral_rotation: float = 0.0
    """Preferred humeral rotation (rad)."""
    wrist: tuple[float, float] = (0.1, 0.0)
    """Habitual wrist flexion and deviation (rad)."""
    swivel_offset: float = 0.0
    """Personal offset (rad) of the elbow swivel copied from the robot (elbows held out or in)."""
    arm_noise: float = 0.08
    """Std (rad) of the slow error in the copied elbow swivel and hand direction."""
    sway: float = 0.008
    """Std (rad) of the body's slow lean about the feet (forward and sideways)."""
    sway_compensation: float = 0.8
    """How much of the lean the person corrects in the hand position (1 = all)."""
    motor_noise: float = 0.01
    """Std (m) of the slowly varying motor error of the hand."""
    tremor: float = 0.002
    """Std (m) of frame-to-frame hand tremor."""


TRAITS_VERSION = 2


def draw_traits(rng: np.random.Generator) -> ImitationTraits:
    """A random person's imitation traits (simulator v2 ranges; see docs/simulator.md)."""
    u = rng.uniform
    lag = float(u(0.25, 0.4))
    return ImitationTraits(
        perception_noise=float(u(0.01, 0.025)),
        depth_noise_factor=float(u(1.3, 2.0)),
        lag=lag,
        lag_jitter=float(u(0.02, 0.06)),
        anticipation=lag - float(u(0.05, 0.15)),
        velocity_smoothing=float(u(0.25, 0.45)),
        scale=tuple(float(x) for x in u(0.92, 1.08, 3)),  # type: ignore[arg-type]
        offset_l=tuple(float(x) for x in rng.normal(0, 0.015, 3)),  # type: ignore[arg-type]
        offset_r=tuple(float(x) for x in rng.normal(0, 0.015, 3)),  # type: ignore[arg-type]
        elbow_abduction=float(u(0.05, 0.6)),
        humeral_rotation=float(u(-0.5, 0.5)),
        wrist=(float(u(-0.2, 0.4)), float(u(-0.15, 0.15))),
        swivel_offset=float(rng.normal(0, 0.12)),
        arm_noise=float(u(0.04, 0.1)),
        motor_noise=float(u(0.004, 0.012)),
        tremor=float(u(0.0005, 0.003)),
        sway=float(u(0.004, 0.012)),
        sway_compensation=float(u(0.7, 0.9)),
    )


@dataclasses.dataclass
class Participant:
    """One simulated person (arrays in the person frame, metres)."""

    name: str
    vertices: np.ndarray
    """[V, 3] float32 rest (bind) pose of the mesh."""
    faces: np.ndarray
    """[F, 3] int32 triangles."""
    face_material: np.ndarray
    """[F] uint8 index into MATERIALS."""
    bone_ids: np.ndarray
    """[V, 2] uint8 index into GROUPS of the two bodies that move each vertex."""
    bone_weights: np.ndarray
    """[V, 2] float32 skinning weights (rows sum to 1)."""
    bind_pos: np.ndarray
    """[7, 3] body positions in the bind pose (GROUPS order)."""
    bind_rot: np.ndarray
    """[7, 3, 3] body orientations in the bind pose."""
    joints: np.ndarray
    """[2, 4, 3] per side (l, r): shoulder, elbow, wrist, palm centre with the arm hanging (joint zero)."""
    torso_keypoints: np.ndarray
    """[11, 3] TORSO_KEYPOINTS positions."""
    colors: np.ndarray
    """[6, 3] float32 RGB in [0, 1] per MATERIALS entry."""
    stance: dict[str, float]
    """distance (m from the robot base along x), lateral (m along y), yaw (rad, 0 = facing the robot)."""
    traits: ImitationTraits
    body: dict[str, Any]
    """Description: phenotype sliders, height, sleeve, hair, skin tone (for reports and checks)."""
    traits_version: int = TRAITS_VERSION
    """Which simulator's trait ranges `traits` were drawn from (files without it: 1)."""

    @property
    def height(self) -> float:
        return float(self.vertices[:, 2].max())

    def arm_lengths(self, side: str) -> tuple[float, float, float]:
        """(upper arm, forearm, wrist-to-palm centre) lengths of `side`."""
        j = self.joints[SIDES.index(side)]
        return tuple(float(np.linalg.norm(j[i + 1] - j[i])) for i in range(3))  # type: ignore[return-value]

    def reach(self, side: str) -> float:
        return float(sum(self.arm_lengths(side)))


def place(person: Participant, distance: tuple[float, float]) -> Participant:
    """`person` standing in front of a robot whose people stand `distance` = (near, far) m away: their own
    distance, drawn on STANCE_DISTANCE, mapped linearly onto it. NICOL's range leaves them as they are (the
    same object, so NICOL's recordings stay bit-identical)."""
    if tuple(distance) == STANCE_DISTANCE:
        return person
    (a, b), (near, far) = STANCE_DISTANCE, distance
    st = dict(person.stance)
    st["distance"] = float(near + (st["distance"] - a) * (far - near) / (b - a))
    return dataclasses.replace(person, stance=st)


def save_participant(p: Participant, path: str | Path) -> Path:
    """Write `p` as a compressed .npz (vertices as float16 mm-level precision, faces as uint16)."""
    from dirigent.utils.io import atomic_path

    path = Path(path)
    meta = {
        "format": FORMAT_VERSION,
        "name": p.name,
        "stance": p.stance,
        "traits": dataclasses.asdict(p.traits),
        "body": p.body,
        "traits_version": p.traits_version,
    }
    if len(p.vertices) >= 65536:
        raise ValueError(f"{path}: {len(p.vertices)} vertices do not fit the uint16 face format")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(
            fh,
            meta=np.array(json.dumps(meta, sort_keys=True)),
            vertices=p.vertices.astype(np.float16),
            faces=p.faces.astype(np.uint16),
            face_material=p.face_material.astype(np.uint8),
            bone_ids=p.bone_ids.astype(np.uint8),
            bone_weights=np.round(p.bone_weights[:, 0] * 255).astype(np.uint8),
            bind_pos=p.bind_pos.astype(np.float32),
            bind_rot=p.bind_rot.astype(np.float32),
            joints=p.joints.astype(np.float32),
            torso_keypoints=p.torso_keypoints.astype(np.float32),
            colors=p.colors.astype(np.float32),
        )
    path.chmod(0o644)  # mkstemp creates 0600; asset files are meant to be shared
    return path


def load_participant(path: str | Path) -> Participant:
    """Read a participant .npz written by `save_participant`; errors name the file and field."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: participant file not found")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a participant .npz: {e}") from None
    with z:
        need = (
            "meta",
            "vertices",
            "faces",
            "face_material",
            "bone_ids",
            "bone_weights",
            "bind_pos",
            "bind_rot",
            "joints",
            "torso_keypoints",
            "colors",
        )
        missing = [k for k in need if k not in z.files]
        if missing:
            raise ValueError(f"{path}: participant file lacks field(s) {missing}")
        meta = json.loads(str(z["meta"]))
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"{path}: participant format {meta.get('format')!r}, expected {FORMAT_VERSION}")
        w0 = z["bone_weights"].astype(np.float32) / 255.0
        traits = dict(meta["traits"])
        for k in ("scale", "offset_l", "offset_r", "wrist"):
            traits[k] = tuple(traits[k])
        p = Participant(
            name=meta["name"],
            vertices=z["vertices"].astype(np.float32),
            faces=z["faces"].astype(np.int32),
            face_material=z["face_material"],
            bone_ids=z["bone_ids"],
            bone_weights=np.stack([w0, 1.0 - w0], axis=1),
            bind_pos=z["bind_pos"],
            bind_rot=z["bind_rot"],
            joints=z["joints"],
            torso_keypoints=z["torso_keypoints"],
            colors=z["colors"],
            stance={k: float(v) for k, v in meta["stance"].items()},
            traits=ImitationTraits(**traits),
            body=meta["body"],
            traits_version=int(meta.get("traits_version", 1)),
        )
    checks = [
        ("vertices", p.vertices.shape[1:] == (3,)),
        ("faces", p.faces.shape[1:] == (3,)),
        ("faces", len(p.faces) == 0 or int(p.faces.max()) < len(p.vertices)),
        ("face_material", len(p.face_material) == len(p.faces)),
        ("bone_ids", p.bone_ids.shape == (len(p.vertices), 2)),
        ("bone_ids", int(p.bone_ids.max()) < len(GROUPS)),
        ("bind_rot", p.bind_rot.shape == (len(GROUPS), 3, 3)),
        ("joints", p.joints.shape == (2, 4, 3)),
        ("torso_keypoints", p.torso_keypoints.shape == (len(TORSO_KEYPOINTS), 3)),
        ("colors", p.colors.shape == (len(MATERIALS), 3)),
    ]
    for field, ok in checks:
        if not ok:
            raise ValueError(f"{path}: field {field!r} has an unexpected shape or value range")
    return p


def default_participant_paths() -> list[Path]:
    """The participant files shipped with the package, in order."""
    paths = sorted(ASSETS.glob("participant-*.npz"))
    if not paths:
        raise FileNotFoundError(
            f"{ASSETS}: no participant-*.npz files; run `dirigent sim build-participants`"
        )
    return paths


def load_participants(source: str | Path | None = None, count: int | None = None) -> list[Participant]:
    """`count` participants from a folder of .npz files (default: the shipped ones), cycling if needed."""
    if source is None:
        paths = default_participant_paths()
    else:
        src = Path(source)
        paths = sorted(src.glob("*.npz")) if src.is_dir() else [src]
        if not paths:
            raise FileNotFoundError(f"{src}: no participant .npz files")
    count = len(paths) if count is None else count
    if count < 1:
        raise ValueError(f"participants must be >= 1, got {count}")
    loaded = [load_participant(p) for p in paths[: min(count, len(paths))]]
    out = list(loaded)
    # More people than files: reuse bodies with a new name and stance so recordings stay distinct.
    for i in range(len(loaded), count):
        base = loaded[i % len(loaded)]
        rng = np.random.default_rng(1000 + i)
        stance = dict(
            base.stance,
            lateral=float(rng.uniform(-0.12, 0.12)),
            distance=float(rng.uniform(*STANCE_DISTANCE)),
        )
        colors = base.colors.copy()  # a change of clothes
        for m in ("shirt", "trousers"):
            colors[MATERIALS.index(m)] = np.clip(
                colors[MATERIALS.index(m)][::-1] * rng.uniform(0.6, 1.4, 3), 0, 1
            )
        out.append(dataclasses.replace(base, name=f"{base.name}-copy{i}", stance=stance, colors=colors))
    return out


def redraw_traits(path: str | Path, seed: int) -> Participant:
    """Give the participant file at `path` new `draw_traits` traits (seeded), keeping its body."""
    p = load_participant(path)
    traits = draw_traits(np.random.default_rng([TRAITS_VERSION, seed]))
    p = dataclasses.replace(p, traits=traits, traits_version=TRAITS_VERSION)
    save_participant(p, path)
    return p


def check_traits(people: list[Participant]) -> None:
    """Refuse people whose imitation traits come from an older simulator (their error ranges differ)."""
    old = [p.name for p in people if p.traits_version < TRAITS_VERSION]
    if old:
        raise ValueError(
            f"participant(s) {old} carry imitation traits of simulator v1; give them v{TRAITS_VERSION} "
            "traits with `python -m dirigent.sim.participants FILE.npz ...` (keeps the bodies), or rebuild"
        )


if __name__ == "__main__":
    # python -m dirigent.sim.participants FILE.npz ...: new traits, seeded by the file's position in the list
    # (how the shipped participant-00..09 got theirs, in that order).
    import sys

    if len(sys.argv) < 2:
        raise SystemExit("usage: python -m dirigent.sim.participants FILE.npz [FILE.npz ...]")
    for i, path in enumerate(sys.argv[1:]):
        redraw_traits(path, i)
        print(f"{path}: traits v{TRAITS_VERSION}")
