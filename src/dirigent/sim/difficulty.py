"""How hard a dataset's task is: the floor every model is read against (`dirigent sim difficulty`).

Two references, both from the frames' labels and the simulator's exact keypoints, never from pixels:
- mean pose: always answer the training frames' mean (end-effector positions, joint values);
- pose oracles on the exact COCO-17 arm keypoints (u, v and optionally the depth of shoulders, elbows and
  wrists): a small MLP (one for the end-effector positions, one for the joint values) and a 3-nearest-
  neighbour lookup. They are what a model with perfect perception of the person could reach, so a split
  where they stay near the mean pose cannot be learned from images either. The floor of a split is chosen
  before any test error is seen: the lookup where every test person is in the training frames (a random split
  of near-repeating frames), the MLP where someone is new. The MLP's width and steps were chosen on the
  unseen-person results of two datasets (seeds 0 and 1), so on those the floor is slightly optimistic.
Both are measured on an unseen person, on a random 90:10 split, from 2D keypoints only, and per participant
(each one left out in turn). Errors are the paper's: mean absolute end-effector error per axis (mm, robot
base frame, x = depth from the robot's camera); joint MSE in normalised units ([-1, 1] by the joint
limits), separately for arm joints and hand motors.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirigent.data.keypoints import COCO17, COCO17_ARMS, KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.evaluation.paper_numbers import ROWS

ARM_KP = [COCO17.index(n) for n in COCO17_ARMS]


@dataclasses.dataclass
class OracleConfig:
    """The pose oracles: a small MLP (it generalises to a new body) and k nearest neighbours (they recall
    near-identical frames of a person already seen, as on a random split)."""

    hidden: int = 32
    """Width of the MLP's 3 hidden layers: narrow, because nine bodies are few (wider nets memorise them:
    64 gave 37-41 / 42-45 / 32-37 mm on two unseen-person datasets, 128 gave 37-46 / 47-52 / 35-40)."""
    layers: int = 3
    steps: int = 2000
    batch: int = 512
    lr: float = 2e-3
    weight_decay: float = 1e-2
    neighbours: int = 3
    seed: int = 0


@dataclasses.dataclass
class Labels:
    """Per-frame arrays of a dataset that the references need."""

    keypoints: np.ndarray
    """[N, 17, 3] u, v, visibility."""
    depth: np.ndarray
    """[N, 17] metres."""
    ee: np.ndarray
    """[N, n_arms, 3] end-effector positions (m)."""
    joints: np.ndarray
    """[N, n_actions] normalised joint values."""
    participant: np.ndarray
    """[N] str."""
    arm_idx: list[int]
    hand_idx: list[int]


def camera_points(keypoints: np.ndarray, depth: np.ndarray, fovy_deg: float = 54.0) -> np.ndarray:
    """[..., 17, 3] keypoints in the camera frame (m) from u, v and depth, with the eye camera's nominal fov
    (random scenes vary it by +-2 degrees: about +-4 % of scale, as an uncalibrated camera would)."""
    f = 1.0 / (2.0 * np.tan(np.radians(fovy_deg) / 2.0))
    return np.stack(
        [(keypoints[..., 0] - 0.5) / f * depth, (keypoints[..., 1] - 0.5) / f * depth, depth], axis=-1
    )


def features(labels: Labels, rows: np.ndarray, depth: bool) -> np.ndarray:
    """Body-relative arm features of the exact keypoints of `rows` (shoulders, elbows, wrists).

    Per arm the elbow and wrist relative to that shoulder and the two segment lengths: in the camera frame
    (m) with depth, in image coordinates without. Where the person stands is left out on purpose: with it
    (or with raw coordinates) an MLP trained on nine bodies memorises the people instead of the mapping
    (measured: 45 / 46 / 50 mm on an unseen person against 29 / 33 / 28 without)."""
    kp = labels.keypoints[rows][:, ARM_KP]
    pts = camera_points(kp, labels.depth[rows][:, ARM_KP]) if depth else kp[..., :2]
    ls, rs, le, re, lw, rw = (pts[:, i] for i in range(6))
    parts = [le - ls, lw - ls, re - rs, rw - rs]
    lengths = [np.linalg.norm(x, axis=1, keepdims=True) for x in (le - ls, lw - le, re - rs, rw - re)]
    return np.concatenate(parts + lengths, axis=1)


def fit_predict(x: np.ndarray, y: np.ndarray, x_test: np.ndarray, cfg: OracleConfig) -> np.ndarray:
    """Train an MLP x -> y (standardised both ways, Adam, cosine decay) and predict y for x_test."""
    if len(x) == 0:
        raise ValueError("the pose oracle has no training frames (the split holds out the whole dataset)")
    with torch.random.fork_rng():  # the caller's global torch generator stays as it was
        torch.manual_seed(cfg.seed)
        return _fit_predict(x, y, x_test, cfg)


def _fit_predict(x: np.ndarray, y: np.ndarray, x_test: np.ndarray, cfg: OracleConfig) -> np.ndarray:
    gen = torch.Generator().manual_seed(cfg.seed)
    xm, xs = x.mean(0), x.std(0) + 1e-6
    ym, ys = y.mean(0), y.std(0) + 1e-6
    X = torch.as_tensor((x - xm) / xs, dtype=torch.float32)
    Y = torch.as_tensor((y - ym) / ys, dtype=torch.float32)
    dims = [X.shape[1]] + [cfg.hidden] * cfg.layers
    mods: list[torch.nn.Module] = []
    for a, b in zip(dims[:-1], dims[1:], strict=True):
        mods += [torch.nn.Linear(a, b), torch.nn.GELU()]
    net = torch.nn.Sequential(*mods, torch.nn.Linear(dims[-1], Y.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.steps, pct_start=0.05)
    for _ in range(cfg.steps):
        idx = torch.randint(0, len(X), (min(cfg.batch, len(X)),), generator=gen)
        loss = torch.nn.functional.mse_loss(net(X[idx]), Y[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        out = net(torch.as_tensor((x_test - xm) / xs, dtype=torch.float32)).numpy()
    return out * ys + ym


def neighbours_predict(x: np.ndarray, y: np.ndarray, x_test: np.ndarray, k: int) -> np.ndarray:
    """Mean of y over the k nearest training rows (standardised features, Euclidean), in chunks."""
    xm, xs = x.mean(0), x.std(0) + 1e-6
    X = torch.as_tensor((x - xm) / xs, dtype=torch.float32)
    T = torch.as_tensor((x_test - xm) / xs, dtype=torch.float32)
    if len(X) == 0:
        raise ValueError("the pose oracle has no training frames (the split holds out the whole dataset)")
    out = []
    for chunk in T.split(max(1, 2**25 // len(X))):  # ~128 MB of distances at a time
        idx = torch.cdist(chunk, X).topk(min(k, len(X)), largest=False).indices.numpy()
        out.append(y[idx].mean(axis=1))
    return np.concatenate(out) if out else np.zeros((0, *y.shape[1:]))


def errors(labels: Labels, test: np.ndarray, ee_pred: np.ndarray, joints_pred: np.ndarray) -> dict[str, Any]:
    """The paper's metrics of predictions for the `test` rows (ee [T, arms, 3] m, joints normalised)."""
    axis_mm = np.abs(ee_pred - labels.ee[test]).mean(axis=(0, 1)) * 1000
    sq = (joints_pred - labels.joints[test]) ** 2
    return {
        "frames": int(len(test)),
        "x_mm": float(axis_mm[0]),
        "y_mm": float(axis_mm[1]),
        "z_mm": float(axis_mm[2]),
        "arm_joint_mse": float(sq[:, labels.arm_idx].mean()),
        "hand_mse": float(sq[:, labels.hand_idx].mean()) if labels.hand_idx else 0.0,
        "joint_mse": float(sq.mean()),
    }


def references(
    labels: Labels, train: np.ndarray, test: np.ndarray, cfg: OracleConfig, depth_options=(True, False)
) -> dict[str, Any]:
    """Mean pose and pose oracle(s) trained on `train` rows, measured on `test` rows."""
    n_test = len(test)
    out: dict[str, Any] = {
        "mean_pose": errors(
            labels,
            test,
            np.broadcast_to(labels.ee[train].mean(0), (n_test, *labels.ee.shape[1:])),
            np.broadcast_to(labels.joints[train].mean(0), (n_test, labels.joints.shape[1])),
        )
    }
    for depth in depth_options:
        x, xt = features(labels, train, depth), features(labels, test, depth)
        suffix = "2d_depth" if depth else "2d"
        ee = fit_predict(x, labels.ee[train].reshape(len(train), -1), xt, cfg).reshape(n_test, -1, 3)
        jp = fit_predict(x, labels.joints[train], xt, cfg)
        out[f"oracle_{suffix}"] = errors(labels, test, ee, jp)
        ee = neighbours_predict(x, labels.ee[train], xt, cfg.neighbours)
        jp = neighbours_predict(x, labels.joints[train], xt, cfg.neighbours)
        out[f"knn_{suffix}"] = errors(labels, test, ee, jp)
    best = "knn_2d_depth" if floor_kind(labels, train, test) == "3-NN" else "oracle_2d_depth"
    out["floor"] = dict(out[best], reference=best)
    return out


def floor_kind(labels: Labels, train: np.ndarray, test: np.ndarray) -> str:
    """Which oracle is a split's floor, decided before looking at any test error: the lookup where every test
    frame's person is also in the training frames (near-repeating frames), the MLP where someone is new."""
    seen = set(labels.participant[train].tolist())
    return "3-NN" if set(labels.participant[test].tolist()) <= seen else "MLP"


def axis_mean(r: dict[str, Any]) -> float:
    return (r["x_mm"] + r["y_mm"] + r["z_mm"]) / 3


def load_labels(root: str | Path, robot=None) -> Labels:
    """Keypoints, end-effector positions and normalised joints of every frame of a dataset."""
    from dirigent.data.errors import DatasetError
    from dirigent.data.meta import dataset_robot, load_meta

    meta = load_meta(root)
    robot = robot if robot is not None else dataset_robot(meta)
    for key in (KEYPOINTS_KEY, KEYPOINTS_DEPTH_KEY):
        if key not in meta.info["features"]:
            raise DatasetError(
                f"{meta.root}: no {key!r} feature; the pose oracle needs the simulator's exact keypoints "
                "(datasets written by `dirigent sim record`)"
            )
    q = torch.as_tensor(np.array(meta.read_column("action"), dtype=np.float64))
    with torch.no_grad():
        ee = torch.cat([robot.forward_kinematics(c).position for c in q.split(8192)]).numpy()
        joints = robot.normalize(q).numpy()
    return Labels(
        keypoints=meta.read_column(KEYPOINTS_KEY).reshape(len(q), -1, 3).astype(np.float64),
        depth=meta.read_column(KEYPOINTS_DEPTH_KEY).astype(np.float64),
        ee=ee,
        joints=joints,
        participant=meta.frame_participant,
        arm_idx=[i for a in robot.arms for i in robot.arm_joint_indices(a)],
        hand_idx=[i for a in robot.arms for i in robot.hand_motor_indices(a)],
    )


def measure(
    labels: Labels,
    holdout: str | None = None,
    per_participant: bool = True,
    cfg: OracleConfig | None = None,
    progress_bar: bool = True,
) -> dict[str, Any]:
    """The whole difficulty report: unseen person (default: the last participant), random 90:10, and each
    participant left out in turn (2D + depth oracle)."""
    from dirigent.data.format import natural_key
    from dirigent.utils.progress import progress

    cfg = cfg or OracleConfig()
    people = sorted(set(labels.participant.tolist()), key=natural_key)
    if len(people) < 2:
        raise ValueError(f"the dataset has participants {people}; an unseen person needs two or more")
    if holdout is None:
        holdout = people[-1]
    if holdout not in people:
        raise ValueError(
            f"--holdout {holdout!r}: not a participant of the dataset; participants are {people}"
        )
    n = len(labels.participant)
    perm = np.random.default_rng(0).permutation(n)
    n_train = int(round(0.9 * n))
    todo = [("unseen_person", holdout), ("random", None)]
    if per_participant:
        todo += [("participant", p) for p in people if p != holdout]
    bar = progress(total=len(todo), desc="sim difficulty", unit="split", disable=not progress_bar or None)
    result: dict[str, Any] = {"holdout": holdout, "participants": people, "oracle": dataclasses.asdict(cfg)}
    per: dict[str, Any] = {}
    for kind, who in todo:
        if kind == "random":
            train, test = np.sort(perm[:n_train]), np.sort(perm[n_train:])
        else:
            test = np.flatnonzero(labels.participant == who)
            train = np.flatnonzero(labels.participant != who)
        depth_options = (True, False) if kind != "participant" else (True,)
        r = references(labels, train, test, cfg, depth_options)
        if kind == "participant" or kind == "unseen_person":
            per[who] = {k: r[k] for k in ("mean_pose", "oracle_2d_depth", "knn_2d_depth", "floor")}
        if kind != "participant":
            result[kind] = r
        bar.update(1)
    bar.close()
    if per_participant:
        result["per_participant"] = {p: per[p] for p in people}
        keys = ("x_mm", "y_mm", "z_mm", "arm_joint_mse", "hand_mse", "joint_mse")
        result["all_participants"] = {
            ref: {k: float(np.mean([per[p][ref][k] for p in people])) for k in keys}
            for ref in ("mean_pose", "oracle_2d_depth", "floor")
        }
    return result


def _paper(name: str) -> dict[str, float]:
    """A Table 1 row of the paper's DIRIGENt on real images, in mm and in our axes (`PaperRow.base_frame`)."""
    row = ROWS[name]
    mm = {f"{a}_mm": round(v * 1000, 1) for a, v in zip("xyz", row.base_frame, strict=True)}
    return {**mm, "joint_mse": row.joint_loss}


PAPER_FOLD10 = _paper("DIRI fold 10")
PAPER_RANDOM = _paper("DIRI random 90:10")


def table(result: dict[str, Any]) -> str:
    """A Markdown table of the report."""
    lines = [
        f"Unseen person: {result['holdout']}. Per axis: mean absolute end-effector error (mm); joint MSE in "
        "normalised units ([-1, 1] by the limits).",
        "",
        "| split | reference | frames | x (mm) | y (mm) | z (mm) | arm-joint MSE | hand MSE |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def row(split: str, name: str, r: dict[str, Any]) -> str:
        return (
            f"| {split} | {name} | {r.get('frames', '')} "
            f"| {r['x_mm']:.1f} | {r['y_mm']:.1f} | {r['z_mm']:.1f} "
            f"| {r['arm_joint_mse']:.4f} | {r['hand_mse']:.4f} |"
        )

    names = {
        "mean_pose": "mean pose",
        "oracle_2d_depth": "pose oracle, MLP (2D + depth)",
        "knn_2d_depth": "pose oracle, 3-NN (2D + depth)",
        "oracle_2d": "pose oracle, MLP (2D)",
        "knn_2d": "pose oracle, 3-NN (2D)",
    }
    for split, label in (("unseen_person", "unseen person"), ("random", "random 90:10")):
        for key, name in names.items():
            if key in result.get(split, {}):
                lines.append(row(label, name, result[split][key]))
    if "all_participants" in result:
        for key in ("mean_pose", "oracle_2d_depth"):
            lines.append(row("each person left out (mean)", names[key], result["all_participants"][key]))
        for p, r in result["per_participant"].items():
            lines.append(row(f"left out: {p}", names["oracle_2d_depth"], r["oracle_2d_depth"]))
    p = PAPER_FOLD10
    lines.append(
        f"| paper, DIRI fold 10 | DIRIGENt on real images | | {p['x_mm']:.0f} | {p['y_mm']:.0f} | "
        f"{p['z_mm']:.0f} | {p['joint_mse']} (all 26) | |"
    )
    p = PAPER_RANDOM
    lines.append(
        f"| paper, DIRI random 90:10 | DIRIGENt on real images | | {p['x_mm']:.0f} | {p['y_mm']:.0f} | "
        f"{p['z_mm']:.0f} | {p['joint_mse']} (all 26) | |"
    )
    return "\n".join(lines) + "\n"


def floor_rows(
    labels: Labels,
    train: np.ndarray,
    groups: dict[str, np.ndarray],
    cfg: OracleConfig | None = None,
    depth: bool = True,
) -> dict[str, dict[str, Any]]:
    """Per group of test rows the pose-oracle floor (`floor_kind`: the 3-NN for people in the training
    frames, the MLP for new ones; 2D + depth, or the 2D keypoints alone with depth=False), trained once on
    `train`, in the evaluation's metric format (joint MSE over all actions, m, m²)."""
    cfg = cfg or OracleConfig()
    if len(train) == 0:
        return {}
    test = np.concatenate(list(groups.values())) if groups else np.zeros(0, dtype=np.int64)
    if len(test) == 0:
        return {}
    x, xt = features(labels, train, depth), features(labels, test, depth)
    kinds = {floor_kind(labels, train, rows) for rows in groups.values() if len(rows)}
    preds = {}  # only the oracles some group's floor needs
    if "MLP" in kinds:
        preds["MLP"] = (
            fit_predict(x, labels.ee[train].reshape(len(train), -1), xt, cfg).reshape(len(test), -1, 3),
            fit_predict(x, labels.joints[train], xt, cfg),
        )
    if "3-NN" in kinds:
        preds["3-NN"] = (
            neighbours_predict(x, labels.ee[train], xt, cfg.neighbours),
            neighbours_predict(x, labels.joints[train], xt, cfg.neighbours),
        )
    out, start = {}, 0
    for name, rows in groups.items():
        sel = slice(start, start + len(rows))
        start += len(rows)
        if len(rows) == 0:
            continue
        kind = floor_kind(labels, train, rows)
        ee, jp = preds[kind]
        err = ee[sel] - labels.ee[rows]
        out[name] = {
            "n_frames": int(len(rows)),
            "joint_mse": float(((jp[sel] - labels.joints[rows]) ** 2).mean()),
            "cartesian_mse": float((err**2).mean()),
            "axis_error_m": dict(zip("xyz", np.abs(err).reshape(-1, 3).mean(0).tolist(), strict=True)),
            "oracle": kind,
        }
    return out


def figure(result: dict[str, Any], path: str | Path) -> Path:
    """PNG: per-axis errors of the unseen person (references beside the paper) and of each person left out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dirigent.utils.io import atomic_path

    bars = {
        "mean pose": result["unseen_person"]["mean_pose"],
        "oracle MLP (2D + depth)": result["unseen_person"]["oracle_2d_depth"],
        "oracle MLP (2D)": result["unseen_person"]["oracle_2d"],
        "paper DIRIGENt, fold 10": PAPER_FOLD10,
    }
    per = result.get("per_participant", {})
    fig, axes = plt.subplots(1, 2 if per else 1, figsize=(11 if per else 5.5, 3.4), squeeze=False)
    ax = axes[0, 0]
    width = 0.8 / len(bars)
    for i, (name, r) in enumerate(bars.items()):
        ax.bar(
            np.arange(3) + (i - len(bars) / 2 + 0.5) * width, [r[f"{a}_mm"] for a in "xyz"], width, label=name
        )
    ax.set_xticks(range(3), ["x (depth)", "y", "z"])
    ax.set_ylabel("mean abs. end-effector error (mm)")
    ax.set_title(f"unseen person: {result['holdout']}", fontsize=9)
    ax.legend(fontsize=7)
    if per:
        ax = axes[0, 1]
        names = list(per)
        for a in "xyz":
            ax.plot(range(len(names)), [per[p]["oracle_2d_depth"][f"{a}_mm"] for p in names], "o-", label=a)
        ax.set_xticks(range(len(names)), [n.split("-")[-1] for n in names], fontsize=7)
        ax.set_xlabel("participant left out")
        ax.set_title("pose oracle (MLP, 2D + depth) per person left out", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return path
