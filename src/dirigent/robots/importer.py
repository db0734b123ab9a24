"""`import_urdf`: a robot folder (robot.yaml + robot.urdf + meshes/) from someone else's humanoid URDF.

What it decides, each printed and each overridable:
- the two hands: per side the shallowest link named hand / palm / gripper (`--hand right=LINK`);
- the torso: the two hands' nearest common ancestor; the arm joints are the movable joints torso -> hand,
  the hand joints the movable joints below the hand (a mimic group becomes one motor);
- every other movable joint (legs, waist, head) is locked at 0, or the nearest limit (`--lock J=V`);
- a root `dirigent_base` at floor level under the old root (x forward, y left, z up: `--root-rpy` turns it);
- the eye camera `dirigent_camera`, level and looking forward, at a camera link (rgb / optical / camera /
  d435 ...) outside the arms, or at `--camera LINK` plus `--camera-offset`;
- per arm, keypoints at the arm joints' links and the hand.
Meshes are copied (Collada converted to STL once). Nothing is written until every choice is made.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from .capsules import build_model, link_points, save
from .meshes import bring, face_count
from .urdf_tree import UrdfTree, words
from .workspace import BOX_MIN_DEPTH, sim_setup

SIDES = ("right", "left")
HAND_WORDS = {"hand", "palm", "gripper"}
CAMERA_WORDS = {
    "camera",
    "cam",
    "eye",
    "rgb",
    "rgbd",
    "optical",
    "d435",
    "d455",
    "realsense",
    "zed",
    "kinect",
}
BASE, CAMERA = "dirigent_base", "dirigent_camera"
# ROS body frame (x forward) -> optical frame (z forward, x right, y down).
OPTICAL = Rotation.from_euler("xyz", [-math.pi / 2, 0.0, -math.pi / 2]).as_matrix()


@dataclass
class ImportOptions:
    name: str | None = None
    hands: dict[str, str] = field(default_factory=dict)  # side -> link
    camera: str | None = None
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    locks: dict[str, float] = field(default_factory=dict)
    root_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    package_dirs: dict[str, Path] = field(default_factory=dict)
    max_faces: int | None = 60_000  # visual faces in all (None: keep them; fewer broke Baxter's pedestal)
    box_depth: float = BOX_MIN_DEPTH  # the sim boxes' least depth (m; 0: NICOL's boxes scaled alone)


@dataclass
class ImportResult:
    spec_path: Path
    decisions: list[str]
    checks: list[str]
    info: dict


def side_of(name: str) -> str | None:
    for w in words(name):
        if w in ("left", "l"):
            return "left"
        if w in ("right", "r"):
            return "right"
    return None


def _hands(tree: UrdfTree, opts: ImportOptions) -> dict[str, str]:
    out = {}
    for side in SIDES:
        if side in opts.hands:
            if opts.hands[side] not in tree.links:
                raise ValueError(f"--hand {side}={opts.hands[side]}: no such link in {tree.path.name}")
            out[side] = opts.hands[side]
            continue
        cands = [x for x in tree.links if side_of(x) == side and HAND_WORDS & set(words(x))]
        cands = [x for x in cands if not CAMERA_WORDS & set(words(x))]
        if not cands:
            raise ValueError(
                f"{tree.path}: no {side} hand link found (a link named {side} + hand/palm/gripper); "
                f"give it with --hand {side}=LINK"
            )
        top = min(tree.depth(x) for x in cands)
        best = [x for x in cands if tree.depth(x) == top]
        if len(best) > 1:
            raise ValueError(f"{tree.path}: {side} hand is one of {best}; choose with --hand {side}=LINK")
        out[side] = best[0]
    return out


def _torso(tree: UrdfTree, hands: dict[str, str]) -> str:
    left = tree.ancestors(hands["left"])
    common = [x for x in tree.ancestors(hands["right"]) if x in left]
    if not common or hands["left"] in common or hands["right"] in common:
        raise ValueError(f"{tree.path}: the hands {hands} are not on two branches of one tree")
    return common[0]


def _motors(tree: UrdfTree, hand: str, where: str) -> dict[str, dict[str, tuple[float, float]]]:
    """motor name -> {joint: (gain, offset)}: each non-mimic joint below the hand with its mimics."""
    joints = [tree.joints[j] for j in _movable_below(tree, hand)]
    names = {j.name for j in joints}
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for j in joints:
        if j.mimic is None:
            motor = re.sub(r"_?joint$", "", j.name) or j.name
            if motor in tree.joints or motor in tree.links or motor in out:
                motor = f"{motor}_motor"
            out[motor] = {j.name: (1.0, 0.0)}
    master_motor = {next(iter(v)): k for k, v in out.items()}
    for j in joints:
        if j.mimic is not None:
            master, mult, off = j.mimic
            if master not in names or master not in master_motor:
                raise ValueError(
                    f"{where}: hand joint {j.name!r} mimics {master!r}, which is not a hand joint"
                )
            out[master_motor[master]][j.name] = (mult, off)
    return out


def _movable_below(tree: UrdfTree, link: str) -> list[str]:
    below = set(tree.subtree(link))
    return [j.name for j in tree.movable() if j.child in below]


def _motor_range(tree: UrdfTree, coupling: dict[str, tuple[float, float]], motor: str) -> tuple[float, float]:
    """The motor values for which every driven joint stays inside its limits."""
    lo, hi = -math.inf, math.inf
    for jn, (g, o) in coupling.items():
        j = tree.joints[jn]
        a, b = (j.lower - o) / g, (j.upper - o) / g
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
        raise ValueError(f"{tree.path}: hand motor {motor!r} has no finite range that keeps {list(coupling)}")
    return lo, hi


def _lock_value(tree: UrdfTree, name: str, opts: ImportOptions) -> float:
    j = tree.joints[name]
    v = opts.locks.get(name, 0.0)
    if name in opts.locks and not j.lower - 1e-9 <= v <= j.upper + 1e-9:
        raise ValueError(f"--lock {name}={v}: outside the joint's limits [{j.lower}, {j.upper}]")
    return float(min(max(v, j.lower), j.upper))


def _camera(tree: UrdfTree, opts: ImportOptions, arm_links: set[str]) -> tuple[str, list[str]]:
    if opts.camera is not None:
        if opts.camera not in tree.links:
            raise ValueError(f"--camera {opts.camera}: no such link in {tree.path.name}")
        return opts.camera, []
    cands = [x for x in tree.links if CAMERA_WORDS & set(words(x)) and x not in arm_links]
    if not cands:
        heads = [x for x in tree.links if "head" in words(x) and x not in arm_links]
        raise ValueError(
            f"{tree.path}: no camera link found outside the arms; give one with --camera LINK "
            f"[--camera-offset X,Y,Z] (head links: {heads or 'none'})"
        )

    def score(x: str) -> tuple[int, int]:
        w = set(words(x))
        mount = bool(w & {"screw", "mount", "bottom", "base"})
        return (
            ("rgb" in w) + ("optical" in w) + ("head" in w) + 2 * ("depth" not in w) - 2 * mount,
            -tree.depth(x),
        )

    top = max(score(x) for x in cands)
    best = [x for x in cands if score(x) == top]
    if len(best) > 1:
        raise ValueError(f"{tree.path}: the eye camera is one of {best}; choose with --camera LINK")
    return best[0], [x for x in cands if x != best[0]]


def _geometry_points(tree: UrdfTree, poses: dict[str, np.ndarray], files: dict[int, Path]) -> np.ndarray:
    """[N, 3] points on the visual geometry at `poses` (mesh vertices, primitive surface points)."""
    pts = [
        p @ poses[link][:3, :3].T + poses[link][:3, 3]
        for link, p in link_points(tree, lambda m: files[id(m)], kinds=("visual",)).items()
    ]
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def import_urdf(urdf: str | Path, out: str | Path, opts: ImportOptions | None = None) -> ImportResult:
    """Prepare `urdf` into the robot folder `out` (robot.yaml, robot.urdf, meshes/, import.json)."""
    opts = opts or ImportOptions()
    tree = UrdfTree(urdf)
    src = tree.path
    out = Path(out)
    decisions: list[str] = []
    checks: list[str] = []
    tree.strip()

    hands = _hands(tree, opts)
    torso = _torso(tree, hands)
    decisions.append(f"hands: right {hands['right']}, left {hands['left']}; torso {torso}")
    arm_joints = {s: [j.name for j in tree.chain(hands[s], torso) if j.type != "fixed"] for s in SIDES}
    for s in SIDES:
        if not arm_joints[s]:
            raise ValueError(f"{src}: no movable joint between {torso} and {hands[s]}")
        mimics = [j for j in arm_joints[s] if tree.joints[j].mimic is not None]
        if mimics:
            raise ValueError(
                f"{src}: {s} arm joints {mimics} are mimic joints; the importer cannot drive them"
            )
        decisions.append(f"{s} arm: {len(arm_joints[s])} joints {arm_joints[s]}")
    motors = {s: _motors(tree, hands[s], str(src)) for s in SIDES}
    for s in SIDES:
        n = sum(len(v) for v in motors[s].values())
        decisions.append(f"{s} hand: {len(motors[s])} motors driving {n} joints {list(motors[s])}")
        fingers = [
            j.name
            for j in tree.movable()
            if side_of(j.name) == s
            and any(w.startswith(("finger", "thumb")) for w in words(j.name))
            and j.name not in {x for m in motors[s].values() for x in m}
        ]
        if fingers:
            checks.append(
                f"{s} finger joints {fingers[:4]}{'...' if len(fingers) > 4 else ''} are not below the hand "
                f"{hands[s]}: they get locked; to drive them, choose a hand link above them (--hand {s}=LINK)"
            )
    if len(arm_joints["right"]) != len(arm_joints["left"]) or len(motors["right"]) != len(motors["left"]):
        checks.append("the two arms differ in joints or hand motors: check the hands chosen")

    driven = {j for s in SIDES for j in arm_joints[s]} | {
        j for s in SIDES for m in motors[s].values() for j in m
    }
    locks = {j.name: _lock_value(tree, j.name, opts) for j in tree.movable() if j.name not in driven}
    for j in list(locks):
        mim = tree.joints[j].mimic
        if mim is not None and mim[0] in locks and j not in opts.locks:
            locks[j] = mim[1] * locks[mim[0]] + mim[2]
        elif mim is not None and mim[0] in driven:
            raise ValueError(f"{src}: joint {j!r} mimics arm/hand joint {mim[0]!r} outside the hand")
    unknown = sorted(set(opts.locks) - set(locks))
    if unknown:
        raise ValueError(f"--lock: {unknown} are not joints the importer locks (arm/hand or not movable)")
    nonzero = {k: round(v, 4) for k, v in locks.items() if v != 0.0}
    decisions.append(
        f"locked {len(locks)} joints (legs, waist, head ...) at 0"
        + (f", except {nonzero}" if nonzero else "")
        + (f": {sorted(locks)}" if len(locks) <= 12 else "")
    )
    if locks:
        checks.append("the locked pose is the standing pose you want (--lock JOINT=VALUE to change it)")

    # Meshes: resolve every file before anything is written.
    files = {id(m): tree.resolve(m.get("filename"), opts.package_dirs) for _, _, m in tree.mesh_elements()}
    poses0 = tree.link_poses(locks)
    pts = _geometry_points(tree, poses0, files)
    R0 = Rotation.from_euler("xyz", opts.root_rpy).as_matrix()
    if len(pts):
        floor = float((pts @ R0.T)[:, 2].min())
    else:
        floor = 0.0
        checks.append("the URDF has no visual geometry: the floor is put at the old root's height")
    T_root = np.eye(4)
    T_root[:3, :3] = R0
    T_root[:3, 3] = (0.0, 0.0, -floor)
    decisions.append(
        f"root {BASE}: old root {tree.root} at {(-floor):+.4f} m above the floor (lowest geometry)"
        + (f", turned by rpy {opts.root_rpy}" if any(opts.root_rpy) else "")
    )

    arm_links = {x for s in SIDES for x in tree.subtree(tree.joints[arm_joints[s][0]].child)}
    cam_link, others = _camera(tree, opts, arm_links)
    world = {k: T_root @ v for k, v in poses0.items()}
    T_cam = np.eye(4)
    T_cam[:3, :3] = OPTICAL
    T_cam[:3, 3] = world[cam_link][:3, 3] + np.asarray(opts.camera_offset, dtype=np.float64)
    decisions.append(
        f"camera {CAMERA}: at {cam_link}"
        + (f" + {tuple(opts.camera_offset)} m" if any(opts.camera_offset) else "")
        + ", level and looking forward (the simulator aims it at the person)"
        + (f"; other camera links: {others}" if others else "")
    )
    checks.append(f"the eye camera sits where the robot's eye is ({cam_link}; --camera / --camera-offset)")

    # The frame must be x forward / y left / z up: the left hand on +y, the camera above the hands.
    yl, yr = world[hands["left"]][1, 3], world[hands["right"]][1, 3]
    if not yl > yr:
        raise ValueError(
            f"{src}: in the base frame the left hand is not on +y (y left {yl:+.3f}, right {yr:+.3f}): the "
            "URDF is not x-forward / z-up; turn it with --root-rpy (e.g. 0,0,3.14159)"
        )
    if not world[cam_link][2, 3] > max(world[hands[s]][2, 3] for s in SIDES) - 0.3:
        checks.append("the camera is far below the hands: check --root-rpy (z must point up)")

    # Write: meshes, URDF, spec, provenance.
    final = out
    with _staged(final) as out:
        top = _common_dir([files[k] for k in files])
        faces = {f: face_count(f) for f in set(files.values())}
        total = sum(faces.values())
        budget: dict[Path, int | None] = dict.fromkeys(faces)
        if opts.max_faces is not None and total > opts.max_faces:
            budget = {f: max(200, int(opts.max_faces * n / total)) for f, n in faces.items()}
        written: dict[Path, Path] = {}
        for _, _, m in tree.mesh_elements():
            f = files[id(m)]
            if f not in written:
                written[f] = bring(f, out / "meshes" / f.relative_to(top), budget[f])
            m.set("filename", written[f].relative_to(out).as_posix())
        converted = sum(1 for a, b in written.items() if a.suffix.lower() != b.suffix.lower())
        after = sum(face_count(p) for p in written.values())
        decisions.append(
            f"meshes: {len(written)} files copied to meshes/"
            + (f", {converted} converted to STL" if converted else "")
            + (f", decimated from {total:,} to {after:,} faces (--max-faces)" if after < total else "")
        )

        for j, v in locks.items():
            tree.lock(j, v)
        tree.drop_mimic_tags()
        old_root = tree.root
        tree.add_root(BASE, T_root)
        tree.add_link(CAMERA, cam_link, np.linalg.inv(world[cam_link]) @ T_cam)
        tree.write(out / "robot.urdf")

        name = opts.name or re.sub(r"[^a-z0-9_-]+", "_", tree.name.lower()).strip("_") or "robot"
        spec, limit_notes = _spec(tree, name, hands, arm_joints, motors)
        checks.extend(limit_notes)
        header = f"# {name}: imported by `dirigent robots import` from {src.name} (see import.json)\n"

        def write_spec() -> None:
            (out / "robot.yaml").write_text(header + yaml.safe_dump(spec, sort_keys=False, width=110))

        write_spec()

        from .robot import load_robot

        first = load_robot(out / "robot.yaml")
        model = build_model(first, tree)
        save(model, out / "collision.json")
        spec["collision"] = "collision.json"
        spec["sim"], sim_notes = sim_setup(first, tree, arm_joints, hands, model, opts.box_depth)
        decisions.extend(sim_notes)
        checks.append("the sim boxes (robot.yaml sim.boxes) are where the robot should move in a recording")
        write_spec()
        dropped = ", ".join(f"{v} {k}" for k, v in model.get("dropped_pairs", {}).items())
        decisions.append(
            f"self-collision: {len(model['capsules'])} capsules fitted to the links' collision geometry, "
            f"{len(model['pairs'])} pairs checked" + (f" (dropped: {dropped})" if dropped else "")
        )
        info = {
            "source": str(src),
            "source_sha256": _sha256(src),
            "name": name,
            "hands": hands,
            "torso": torso,
            "locks": locks,
            "root": {"link": BASE, "old_root": old_root, "T_old_root": T_root.tolist()},
            "camera": {"link": CAMERA, "at": cam_link, "offset": list(opts.camera_offset)},
            "decisions": decisions,
            "checks": checks,
        }
        (out / "import.json").write_text(json.dumps(info, indent=2) + "\n")
        load_robot(out / "robot.yaml")  # the spec checks itself against the URDF
    return ImportResult(final / "robot.yaml", decisions, checks, info)


@contextlib.contextmanager
def _staged(final: Path):
    """A sibling folder to write the robot folder into, moved to `final` when the block ends without an
    error: an interrupted or failed import leaves the old folder (or none), never half of one."""
    if final.exists() and any(final.iterdir()) and not (final / "import.json").exists():
        raise ValueError(f"{final}: exists and is not a robot folder made by `robots import`; choose another")
    work = final.parent / f".{final.name}.partial"
    if work.exists():
        shutil.rmtree(work)
    (work / "meshes").mkdir(parents=True)
    try:
        yield work
        if final.exists():
            shutil.rmtree(final)
        work.rename(final)
    finally:
        if work.exists():
            shutil.rmtree(work)


def _common_dir(paths: list[Path]) -> Path:
    if not paths:
        return Path(".")
    parts = [p.parent.parts for p in paths]
    n = 0
    while all(len(p) > n and p[n] == parts[0][n] for p in parts):
        n += 1
    return Path(*parts[0][:n])


def _keypoints(
    tree: UrdfTree, arm_joints: dict[str, list[str]], hands: dict[str, str], world: dict[str, np.ndarray]
) -> dict[str, list[str]]:
    """Per arm: the links the arm joints move (one per distinct position) and the hand, same count each."""
    cand = {s: [tree.joints[j].child for j in arm_joints[s]] + [hands[s]] for s in SIDES}
    n = min(len(c) for c in cand.values())
    cand = {s: c[-n:] for s, c in cand.items()}
    keep = []
    for i in range(n):
        if i and all(
            np.linalg.norm(world[c[i]][:3, 3] - world[c[keep[-1]]][:3, 3]) < 0.01 for c in cand.values()
        ):
            keep[-1] = i  # the deeper of two coincident links
            continue
        keep.append(i)
    return {s: [c[i] for i in keep] for s, c in cand.items()}


def _match_hands(tree: UrdfTree, motors: dict, notes: list[str]) -> dict:
    """Left hand motors turned (gain -1) where their range is the right one's negated (G1's fingers bend
    the other way on each side), so that one motor value means one hand posture on either side (the mirror
    augmentation swaps the hands' motor values)."""
    right, left = list(motors["right"].items()), list(motors["left"].items())
    if len(right) != len(left):
        return motors
    out = dict(motors["left"])
    turned = []
    for (_, cr), (ml, cl) in zip(right, left, strict=True):
        (lo_r, hi_r), (lo_l, hi_l) = _motor_range(tree, cr, "right"), _motor_range(tree, cl, ml)
        same = abs(lo_r - lo_l) < 1e-6 and abs(hi_r - hi_l) < 1e-6
        if not same and abs(lo_r + hi_l) < 1e-6 and abs(hi_r + lo_l) < 1e-6:
            out[ml] = {j: (-g, o) for j, (g, o) in cl.items()}
            turned.append(ml)
    if turned:
        notes.append(
            f"left hand motors {turned} turned (motor = -joint): their range was the right's negated"
        )
    return {"right": motors["right"], "left": out}


def _spec(tree: UrdfTree, name: str, hands, arm_joints, motors) -> tuple[dict, list[str]]:
    world = tree.link_poses()  # the new root's frame
    kps = _keypoints(tree, arm_joints, hands, world)
    actions, arms, hand_motors, limits, notes = [], {}, {}, {}, []
    motors = _match_hands(tree, motors, notes)
    for s in SIDES:
        for j in arm_joints[s]:
            actions.append(j)
            jt = tree.joints[j]
            if not (math.isfinite(jt.lower) and math.isfinite(jt.upper)):
                limits[j] = [-math.pi, math.pi]
                notes.append(f"{j} has no finite limits in the URDF: limited to [-pi, pi] in robot.yaml")
        for m, coupling in motors[s].items():
            actions.append(m)
            lo, hi = _motor_range(tree, coupling, m)
            hand_motors[m] = {"range": [lo, hi], "joints": {j: [g, o] for j, (g, o) in coupling.items()}}
        arms[s] = {
            "joints": list(arm_joints[s]),
            "end_effector": hands[s],
            "keypoints": kps[s],
            "hand_motors": list(motors[s]),
        }
    spec = {
        "name": name,
        "urdf": "robot.urdf",
        "base_link": BASE,
        "camera_link": CAMERA,
        "actions": actions,
        "arms": arms,
        "hand_motors": hand_motors,
    }
    if limits:
        spec["limits"] = limits
    return spec, notes
