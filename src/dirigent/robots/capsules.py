"""Self-collision capsules for any robot, fitted to its URDF's collision geometry (the visual geometry where a
link has none), and the pairs worth checking; saved as the robot folder's collision.json.

One capsule per link with geometry: the principal axis of its points, covering 98 % of them. Pairs: every
link an arm moves against every other link, except links of one rigid body or joined by one joint, pairs
inside one hand, and pairs that touch at the home pose or in most random poses (structural contact, as
MoveIt's setup assistant disables them). `inference/collision.py` checks commands against the model.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .meshes import vertices
from .urdf_tree import UrdfTree, origin_matrix

COVER = 98.0  # percent of a link's points inside its capsule
SAMPLES = 2000
ALWAYS = 0.5  # a pair touching in more random poses than this is structural
HOME_CLEARANCE = 0.02  # pairs closer than this at the home pose are dropped (the checker's margin is 0.01)


@dataclass(frozen=True)
class Capsule:
    """A segment between two points, each fixed in a link's frame (m), and a radius."""

    link_a: str
    a: tuple[float, float, float]
    link_b: str
    b: tuple[float, float, float]
    radius: float

    def as_dict(self) -> dict:
        return {"a": [self.link_a, list(self.a)], "b": [self.link_b, list(self.b)], "radius": self.radius}


def segment_distance(p1: torch.Tensor, q1: torch.Tensor, p2: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """Closest distance between segments p1-q1 and p2-q2 ([..., 3] each) -> [...] (Ericson, RTCD 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    eps = 1e-12
    denom = a * e - b * b
    s = torch.where(denom > eps, ((b * f - c * e) / denom.clamp_min(eps)).clamp(0, 1), torch.zeros_like(a))
    t = (b * s + f) / e.clamp_min(eps)
    s = torch.where(
        t < 0,
        (-c / a.clamp_min(eps)).clamp(0, 1),
        torch.where(t > 1, ((b - c) / a.clamp_min(eps)).clamp(0, 1), s),
    )
    t = t.clamp(0, 1)
    s = torch.where(a <= eps, torch.zeros_like(s), s)
    t = torch.where(e <= eps, torch.zeros_like(t), t)
    return (p1 + d1 * s[..., None] - p2 - d2 * t[..., None]).norm(dim=-1)


def _shape_points(shape: Any, mesh_path: Callable[[Any], Path]) -> np.ndarray | None:
    """[N, 3] points on a URDF <mesh> (its vertices) or primitive, in its own frame."""
    if shape.tag == "mesh":
        scale = np.array([float(v) for v in shape.get("scale", "1 1 1").split()])
        return vertices(mesh_path(shape), scale)
    if shape.tag == "box":
        s = np.array([float(v) for v in shape.get("size").split()]) / 2
        g = np.linspace(-1, 1, 5)
        return np.array([[x, y, z] for x in g for y in g for z in g]) * s
    if shape.tag in ("cylinder", "sphere"):
        r = float(shape.get("radius"))
        h = float(shape.get("length", 0.0)) / 2
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = np.stack([r * np.cos(ang), r * np.sin(ang)], 1)
        if shape.tag == "sphere":
            return np.concatenate(
                [np.c_[ring, np.zeros(16)], [[0, 0, r], [0, 0, -r]], np.c_[np.zeros((16, 1)), ring]]
            )
        return np.concatenate([np.c_[ring, np.full(16, z)] for z in (-h, 0.0, h)])
    return None


def link_points(
    tree: UrdfTree, mesh_path: Callable[[Any], Path], kinds: tuple[str, ...] = ("collision", "visual")
) -> dict[str, np.ndarray]:
    """link -> [N, 3] points of its first geometry of `kinds` (collision, else visual), in the link's frame;
    `mesh_path(<mesh>)` is the file a <mesh> element names."""
    out = {}
    for name, link in tree.links.items():
        for kind in kinds:
            pts = []
            for part in link.findall(kind):
                geom = part.find("geometry")
                shape = geom[0] if geom is not None and len(geom) else None
                p = None if shape is None else _shape_points(shape, mesh_path)
                if p is not None and len(p):
                    T = origin_matrix(part.find("origin"))
                    pts.append(p @ T[:3, :3].T + T[:3, 3])
            if pts:
                out[name] = np.concatenate(pts)
                break
    return out


def _volume(c: Capsule) -> float:
    length = float(np.linalg.norm(np.subtract(c.b, c.a)))
    return np.pi * c.radius**2 * (length + 4.0 / 3.0 * c.radius)


def fit_link(points: np.ndarray, link: str, max_parts: int = 4) -> list[Capsule]:
    """One capsule, or up to `max_parts` fitted to k-means clusters of the points when that covers them with
    clearly less volume (a wide torso as one capsule is a fat sphere that flags an arm in front of it)."""
    from scipy.cluster.vq import kmeans2

    best = [fit(points, link)]
    best_cost = _volume(best[0])
    if len(points) < 8 * max_parts:
        return best
    for k in range(2, max_parts + 1):
        _, labels = kmeans2(points, k, seed=np.random.default_rng(0), minit="++")
        parts = [points[labels == i] for i in range(k) if (labels == i).sum() >= 4]
        caps = [fit(p, link) for p in parts]
        cost = sum(_volume(c) for c in caps) * (1.0 + 0.1 * (k - 1))  # a part must pay for itself
        if cost < 0.75 * best_cost:
            best, best_cost = caps, cost
    return best


def fit(points: np.ndarray, link: str) -> Capsule:
    """The capsule along the points' principal axis that holds COVER % of them."""
    c = points.mean(0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    u = vt[0]
    t = (points - c) @ u
    radial = np.linalg.norm(points - c - t[:, None] * u, axis=1)
    r = float(max(np.percentile(radial, COVER), 1e-3))
    lo, hi = np.percentile(t, 100 - COVER) + r, np.percentile(t, COVER) - r
    if lo > hi:
        lo = hi = (lo + hi) / 2
    return Capsule(link, tuple(map(float, c + lo * u)), link, tuple(map(float, c + hi * u)), r)


def _bodies(tree: UrdfTree) -> dict[str, int]:
    """link -> rigid body id (links joined by fixed joints share one)."""
    body: dict[str, int] = {}
    for link in tree.links:
        top = link
        while top in tree.by_child and tree.by_child[top].type == "fixed":
            top = tree.by_child[top].parent
        body[link] = hash(top)
    return body


def _joint_hops(tree: UrdfTree):
    """hops(a, b): movable joints on the tree path between links a and b."""

    def up(link: str) -> list[tuple[str, int]]:
        out, n = [(link, 0)], 0
        while link in tree.by_child:
            j = tree.by_child[link]
            n += j.type != "fixed"
            link = j.parent
            out.append((link, n))
        return out

    def hops(a: str, b: str) -> int:
        ua, ub = dict(up(a)), up(b)
        for link, nb in ub:
            if link in ua:
                return ua[link] + nb
        return 1 << 30

    return hops


def build_model(robot: Any, tree: UrdfTree, seed: int = 0) -> dict:
    """The collision.json content for `robot` (its spec's URDF, parsed as `tree`)."""
    folder = robot.urdf_path.parent
    caps: dict[str, Capsule] = {}
    owner: dict[str, str] = {}  # capsule name -> link
    for link, p in link_points(tree, lambda m: folder / m.get("filename")).items():
        if link not in robot.link_names:
            continue
        parts = fit_link(p, link)
        for i, c in enumerate(parts):
            name = link if len(parts) == 1 else f"{link}#{i}"
            caps[name], owner[name] = c, link
    body = _bodies(tree)
    hops = _joint_hops(tree)
    moving: set[str] = set()
    hand_of: dict[str, str] = {}
    for arm in robot.spec.arms:
        first = tree.joints[arm.joints[0]].child
        moving |= set(tree.subtree(first))
        for x in tree.subtree(arm.end_effector):
            hand_of[x] = arm.name
    adjacent = set()
    for j in tree.joints.values():
        if j.type != "fixed":
            adjacent.add(frozenset((body[j.parent], body[j.child])))
    names = sorted(caps)
    pairs = []
    for i, na in enumerate(names):
        for nb in names[i + 1 :]:
            a, b = owner[na], owner[nb]
            if a not in moving and b not in moving:
                continue
            if body[a] == body[b] or frozenset((body[a], body[b])) in adjacent:
                continue
            if a in hand_of and hand_of.get(b) == hand_of[a]:
                continue
            if hops(a, b) <= 2:  # two joints apart on one chain (upper arm and forearm at the elbow)
                continue
            pairs.append((na, nb))
    model = {"capsules": {n: caps[n].as_dict() for n in names}, "pairs": [list(p) for p in pairs]}
    if not pairs:
        return model
    checker = CapsuleChecker(robot, model)
    q = torch.cat([robot.mid_configuration(), robot.sample(SAMPLES, torch.Generator().manual_seed(seed))])
    gaps = checker.gaps(q)  # [1 + S, P]
    touching = (gaps < 0).float()
    touching[0] = (gaps[0] < HOME_CLEARANCE).float()
    keep = (touching[0] == 0) & (touching[1:].mean(0) <= ALWAYS)
    model["pairs"] = [list(p) for p, k in zip(pairs, keep.tolist(), strict=True) if k]
    model["dropped_pairs"] = {
        f"within {HOME_CLEARANCE} m at the home pose": int((touching[0] > 0).sum()),
        f"touching in more than {ALWAYS:.0%} of {SAMPLES} random poses": int(
            ((touching[0] == 0) & (touching[1:].mean(0) > ALWAYS)).sum()
        ),
    }
    return model


def save(model: dict, path: Path) -> None:
    Path(path).write_text(json.dumps(model, indent=1) + "\n")


def load(path: str | Path) -> dict:
    path = Path(path)
    try:
        model = json.loads(path.read_text())
        for n, c in model["capsules"].items():
            ok = all(isinstance(c[k][0], str) and len(c[k][1]) == 3 for k in ("a", "b"))
            if not (ok and float(c["radius"]) > 0):
                raise ValueError(
                    f"capsule {n!r}: expected a: [link, [x, y, z]], b: [link, [x, y, z]], radius > 0"
                )
        for a, b in model["pairs"]:
            if a not in model["capsules"] or b not in model["capsules"]:
                raise ValueError(f"pair {a}|{b} names an unknown capsule")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a collision model: {e}") from None
    return model


class CapsuleChecker:
    """Gaps between the model's capsule pairs for commands q [N, n_actions] (FK of the robot)."""

    def __init__(self, robot: Any, model: dict):
        self.robot = robot
        caps = model["capsules"]
        self.names = list(caps)
        self.links = sorted({caps[n][k][0] for n in caps for k in ("a", "b")})
        unknown = sorted(set(self.links) - set(robot.link_names))
        if unknown:
            raise ValueError(f"{robot.name}: the collision model names links {unknown} the URDF lacks")
        self._la = [self.links.index(caps[n]["a"][0]) for n in self.names]
        self._lb = [self.links.index(caps[n]["b"][0]) for n in self.names]
        self._a = torch.tensor([caps[n]["a"][1] for n in self.names], dtype=torch.float32)
        self._b = torch.tensor([caps[n]["b"][1] for n in self.names], dtype=torch.float32)
        self.radius = torch.tensor([float(caps[n]["radius"]) for n in self.names], dtype=torch.float32)
        idx = {n: i for i, n in enumerate(self.names)}
        self.pairs = torch.tensor([[idx[a], idx[b]] for a, b in model["pairs"]], dtype=torch.long).reshape(
            -1, 2
        )
        self.pair_names = [f"{a}|{b}" for a, b in model["pairs"]]

    def ends(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """[N, C, 3] both ends of every capsule in the base frame."""
        poses = self.robot.link_poses(q.float(), self.links)
        T = torch.stack([poses[x].float() for x in self.links], dim=1)  # [N, L, 4, 4]
        Ta, Tb = T[:, self._la], T[:, self._lb]
        a = (Ta[..., :3, :3] @ self._a[..., None])[..., 0] + Ta[..., :3, 3]
        b = (Tb[..., :3, :3] @ self._b[..., None])[..., 0] + Tb[..., :3, 3]
        return a, b

    @torch.no_grad()
    def gaps(self, q: torch.Tensor) -> torch.Tensor:
        """[N, P] capsule-surface gaps (m, negative: overlap)."""
        a, b = self.ends(q)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        return segment_distance(a[:, i], b[:, i], a[:, j], b[:, j]) - self.radius[i] - self.radius[j]
