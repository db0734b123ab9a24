"""Build simulated participants from the Anny body model (optional extra `participants`: anny, torch, warp).

Recipe (research/rendering.md): Anny rest mesh for a phenotype, the 104-bone skinning weights grouped onto
seven rigid bodies, joint centres from the bone heads, materials from the dominant bone, height, the sleeve
length along the arm and the head region. The arms are bound in Anny's A-pose; the arm model's joint zero is
the arm hanging straight down, so MuJoCo's skinning re-poses the mesh.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .participants import (
    GROUPS,
    MATERIALS,
    SIDES,
    STANCE_DISTANCE,
    TORSO_KEYPOINTS,
    ImitationTraits,
    Participant,
    draw_traits,
)

SKIN_TONES = [
    (0.96, 0.80, 0.69),
    (0.92, 0.74, 0.60),
    (0.87, 0.67, 0.53),
    (0.80, 0.60, 0.45),
    (0.72, 0.52, 0.38),
    (0.63, 0.45, 0.32),
    (0.55, 0.38, 0.26),
    (0.45, 0.30, 0.20),
    (0.36, 0.24, 0.16),
    (0.28, 0.19, 0.13),
]
HAIR_COLORS = [
    (0.05, 0.04, 0.04),
    (0.18, 0.11, 0.07),
    (0.32, 0.20, 0.11),
    (0.75, 0.60, 0.35),
    (0.55, 0.25, 0.10),
    (0.55, 0.55, 0.55),
    (0.85, 0.85, 0.82),
]
TROUSER_COLORS = [
    (0.12, 0.16, 0.30),
    (0.08, 0.08, 0.09),
    (0.55, 0.48, 0.35),
    (0.35, 0.36, 0.38),
    (0.20, 0.28, 0.45),
    (0.30, 0.22, 0.15),
]
SHOE_COLORS = [(0.06, 0.06, 0.06), (0.9, 0.9, 0.9), (0.35, 0.22, 0.12), (0.15, 0.18, 0.30)]
HAIR_STYLES = ("short", "medium", "long", "bald")


@dataclasses.dataclass
class ParticipantSpec:
    """Everything chosen for one person before the mesh is built."""

    name: str
    phenotype: dict[str, float]
    skin: tuple[float, float, float]
    hair_color: tuple[float, float, float]
    hair_style: str
    shirt: tuple[float, float, float]
    trousers: tuple[float, float, float]
    shoes: tuple[float, float, float]
    sleeve: float
    """Sleeve length as a fraction of shoulder-to-wrist (0 = sleeveless, 1 = long sleeves)."""
    shorts: bool
    stance: dict[str, float]
    height_m: float | None
    """Body height to reach by adjusting the height slider (None: use the slider as given)."""
    traits: ImitationTraits


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    import colorsys

    return tuple(float(c) for c in colorsys.hsv_to_rgb(h % 1.0, s, v))  # type: ignore[return-value]


def random_specs(count: int, seed: int = 0, prefix: str = "participant") -> list[ParticipantSpec]:
    """`count` varied people: genders alternate, skin tones, heights and hair spread over the index."""
    rng = np.random.default_rng(seed)
    tones = rng.permutation(len(SKIN_TONES))
    heights = rng.permutation(np.linspace(0.2, 0.9, count)) if count > 1 else np.array([0.5])
    specs = []
    for i in range(count):
        u = rng.uniform
        gender = float([u(0.0, 0.15), u(0.85, 1.0), u(0.35, 0.65)][i % 3] if i % 5 != 4 else u(0.4, 0.6))
        phen = {
            "gender": gender,
            "age": float(u(0.5, 0.9)),
            "muscle": float(u(0.25, 0.8)),
            "weight": float(u(0.2, 0.85)),
            "height": float(heights[i]),
            "proportions": float(u(0.3, 0.7)),
        }
        style = (
            HAIR_STYLES[int(rng.integers(len(HAIR_STYLES)))]
            if gender > 0.5
            else ("long", "medium", "short", "long")[int(rng.integers(4))]
        )
        hair = (
            HAIR_COLORS[int(rng.integers(len(HAIR_COLORS) - 2))]
            if phen["age"] < 0.7
            else HAIR_COLORS[int(rng.integers(len(HAIR_COLORS)))]
        )
        traits = draw_traits(rng)
        specs.append(
            ParticipantSpec(
                name=f"{prefix}-{i:02d}" if prefix else f"{i:02d}",
                phenotype=phen,
                skin=SKIN_TONES[int(tones[i % len(tones)])],
                hair_color=hair,
                hair_style=style,
                shirt=_hsv(u(), u(0.25, 0.9), u(0.35, 0.95)),
                trousers=TROUSER_COLORS[int(rng.integers(len(TROUSER_COLORS)))],
                shoes=SHOE_COLORS[int(rng.integers(len(SHOE_COLORS)))],
                sleeve=float(rng.choice([0.0, 0.2, 0.3, 0.45, 0.7, 1.0])),
                shorts=bool(u() < 0.2),
                stance={
                    "distance": float(u(*STANCE_DISTANCE)),
                    "lateral": float(u(-0.12, 0.12)),
                    "yaw": float(u(-0.12, 0.12)),
                },
                height_m=float(np.clip(rng.normal(1.64 + 0.14 * gender, 0.06), 1.52, 1.95)),
                traits=traits,
            )
        )
    return specs


def load_anny():
    """The Anny model (first use on a machine builds a ~790 MB cache in ~90 s)."""
    try:
        import anny
    except ImportError as e:
        raise ImportError(
            "building participants needs Anny (in dirigent's dependencies: pip install -e . again) "
            f"(anny, warp-lang, roma, trimesh): {e}"
        ) from None
    return anny.Anny()


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _group_of(label: str) -> int:
    side = "l" if label.endswith(".L") else "r"
    if label.startswith("upperarm"):
        return GROUPS.index(f"upper_{side}")
    if label.startswith("lowerarm"):
        return GROUPS.index(f"fore_{side}")
    if label.startswith(("wrist", "finger", "metacarpal")):
        return GROUPS.index(f"hand_{side}")
    return 0


def build_participant(spec: ParticipantSpec, model: Any = None) -> Participant:
    """Run Anny for `spec` and turn the mesh into a `Participant` (needs the `participants` extra)."""
    import torch

    model = model if model is not None else load_anny()
    labels: list[str] = list(model.bone_labels)

    def rest_for(phen: dict[str, float]) -> dict:
        with torch.no_grad():
            return model.get_rest_model(model.get_phenotype_blendshape_coefficients(**phen))

    phen = dict(spec.phenotype)
    if spec.height_m is not None:
        # Anny's height slider spans children to giants: bisect it to the wanted body height.
        lo, hi = 0.0, 1.0
        for _ in range(12):
            phen["height"] = (lo + hi) / 2
            v = rest_for(phen)["rest_vertices"][0, :, 2]
            if float(v.max() - v.min()) < spec.height_m:
                lo = phen["height"]
            else:
                hi = phen["height"]
    rest = rest_for(phen)
    V = rest["rest_vertices"][0].double().numpy()
    H = rest["rest_bone_heads"][0].double().numpy()
    floor = V[:, 2].min()
    V = V - [0, 0, floor]
    H = H - [0, 0, floor]
    faces = model.get_triangular_faces().numpy().astype(np.int64)
    bidx = model.vertex_bone_indices.numpy()
    bw = model.vertex_bone_weights.double().numpy()
    head = {name: H[i] for i, name in enumerate(labels)}

    # Skinning weights summed per rigid group; keep the two strongest.
    group_of_bone = np.array([_group_of(b) for b in labels])
    gw = np.zeros((len(V), len(GROUPS)))
    np.add.at(
        gw, (np.repeat(np.arange(len(V)), bidx.shape[1]), group_of_bone[bidx].reshape(-1)), bw.reshape(-1)
    )
    top = np.argsort(-gw, axis=1)[:, :2]
    tw = np.take_along_axis(gw, top, axis=1)
    tw = tw / np.maximum(tw.sum(1, keepdims=True), 1e-9)
    tw = np.where(tw[:, 1:2] < 0.02, np.array([[1.0, 0.0]]), tw)
    dominant_bone = bidx[np.arange(len(V)), bw.argmax(1)]
    dom_label = np.array(labels)[dominant_bone]
    dom_group = top[:, 0]

    bind_pos = np.zeros((len(GROUPS), 3))
    bind_rot = np.tile(np.eye(3), (len(GROUPS), 1, 1))
    joints = np.zeros((2, 4, 3))
    down = np.array([0.0, 0.0, -1.0])
    arm_t = np.full(len(V), np.inf)  # position along the arm, as a fraction of shoulder-to-wrist
    for si, side in enumerate(SIDES):
        s = side.upper()
        S, E, W = head[f"upperarm01.{s}"], head[f"lowerarm01.{s}"], head[f"wrist.{s}"]
        lu, lf = np.linalg.norm(E - S), np.linalg.norm(W - E)
        Ru = _min_rotation(down, E - S)
        Rf = _min_rotation(E - S, W - E) @ Ru
        gi = {k: GROUPS.index(f"{k}_{side}") for k in ("upper", "fore", "hand")}
        bind_pos[gi["upper"]], bind_rot[gi["upper"]] = S, Ru
        bind_pos[gi["fore"]], bind_rot[gi["fore"]] = E, Rf
        bind_pos[gi["hand"]], bind_rot[gi["hand"]] = W, Rf
        E0 = S + lu * down
        W0 = E0 + lf * down
        hand_v = V[dom_group == gi["hand"]]
        palm_local = Rf.T @ (hand_v.mean(0) - W)
        joints[si] = [S, E0, W0, W0 + palm_local]
        for g, (a, b, t0, length) in ((gi["upper"], (S, E, 0.0, lu)), (gi["fore"], (E, W, lu, lf))):
            sel = dom_group == g
            d = (b - a) / length
            arm_t[sel] = (t0 + np.clip((V[sel] - a) @ d, 0, length)) / (lu + lf)

    # Materials per vertex.
    mat = np.full(len(V), MATERIALS.index("skin"), dtype=np.int64)
    waist = head["root"][2] + 0.06
    neck = head["neck01"][2] - 0.015
    ankle = 0.5 * (head["foot.L"][2] + head["foot.R"][2]) + 0.03
    knee = 0.5 * (head["lowerleg01.L"][2] + head["lowerleg01.R"][2])
    eye_c = 0.5 * (head["eye.L"] + head["eye.R"])
    is_torso = dom_group == 0
    is_headbone = np.isin(dom_label, ["head", "neck03", "neck02"]) | np.char.startswith(
        dom_label.astype(str), "eye"
    )
    shirt = (is_torso & ~is_headbone & (V[:, 2] >= waist) & (V[:, 2] < neck)) | (arm_t < spec.sleeve)
    legs = is_torso & (V[:, 2] < waist) & (V[:, 2] > (knee - 0.02 if spec.shorts else ankle))
    shoes = is_torso & (V[:, 2] <= ankle) & ~is_headbone
    mat[shirt] = MATERIALS.index("shirt")
    mat[legs] = MATERIALS.index("trousers")
    mat[shoes] = MATERIALS.index("shoes")
    if spec.hair_style != "bald":
        back = V[:, 1] - eye_c[1]  # > 0 behind the eyes
        front_line = eye_c[2] + 0.055
        back_line = {"short": eye_c[2] - 0.02, "medium": eye_c[2] - 0.06, "long": neck - 0.06}[
            spec.hair_style
        ]
        # The hairline drops from the forehead to the nape as the point moves backwards.
        f = np.clip((back - 0.03) / 0.08, 0, 1)
        line = front_line * (1 - f) + back_line * f
        hair = is_headbone & (V[:, 2] > line) & (back > 0.0) | is_headbone & (V[:, 2] > front_line + 0.015)
        if spec.hair_style == "long":
            hair |= (
                (is_torso | is_headbone) & (back > 0.05) & (V[:, 2] > neck - 0.08) & (np.abs(V[:, 0]) < 0.1)
            )
        mat[hair] = MATERIALS.index("hair")
    mat[np.char.startswith(dom_label.astype(str), "eye")] = MATERIALS.index("eyes")
    fm = mat[faces]
    face_mat = np.where(fm[:, 1] == fm[:, 2], fm[:, 1], fm[:, 0])

    # COCO keypoints fixed to the torso.
    hv = V[is_headbone]
    near_mid = hv[(np.abs(hv[:, 0]) < 0.012) & (np.abs(hv[:, 2] - (eye_c[2] - 0.035)) < 0.025)]
    nose = near_mid[np.argmin(near_mid[:, 1])] if len(near_mid) else eye_c + [0, -0.04, -0.04]
    band = hv[np.abs(hv[:, 2] - (eye_c[2] - 0.015)) < 0.02]
    ear_l, ear_r = band[np.argmax(band[:, 0])], band[np.argmin(band[:, 0])]
    kp = {
        "nose": nose,
        "left_eye": V[dom_label == "eye.L"].mean(0),
        "right_eye": V[dom_label == "eye.R"].mean(0),
        "left_ear": ear_l,
        "right_ear": ear_r,
        "left_hip": head["upperleg01.L"],
        "right_hip": head["upperleg01.R"],
        "left_knee": head["lowerleg01.L"],
        "right_knee": head["lowerleg01.R"],
        "left_ankle": head["foot.L"],
        "right_ankle": head["foot.R"],
    }
    colors = np.zeros((len(MATERIALS), 3))
    colors[MATERIALS.index("skin")] = spec.skin
    colors[MATERIALS.index("shirt")] = spec.shirt
    colors[MATERIALS.index("trousers")] = spec.trousers
    colors[MATERIALS.index("hair")] = spec.hair_color
    colors[MATERIALS.index("shoes")] = spec.shoes
    colors[MATERIALS.index("eyes")] = (0.12, 0.08, 0.06)
    body = {
        "phenotype": phen,
        "height": float(V[:, 2].max()),
        "sleeve": spec.sleeve,
        "hair_style": spec.hair_style,
        "shorts": spec.shorts,
        "skin": list(spec.skin),
    }
    return Participant(
        name=spec.name,
        vertices=V.astype(np.float32),
        faces=faces.astype(np.int32),
        face_material=face_mat.astype(np.uint8),
        bone_ids=top.astype(np.uint8),
        bone_weights=tw.astype(np.float32),
        bind_pos=bind_pos.astype(np.float32),
        bind_rot=bind_rot.astype(np.float32),
        joints=joints.astype(np.float32),
        torso_keypoints=np.stack([kp[k] for k in TORSO_KEYPOINTS]).astype(np.float32),
        colors=colors.astype(np.float32),
        stance=dict(spec.stance),
        traits=spec.traits,
        body=body,
    )
