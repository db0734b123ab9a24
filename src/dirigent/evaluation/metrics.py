"""The paper's metrics: joint loss, Cartesian loss and per-axis end-effector distance.

- ``joint_mse``: MSE of the normalised action vectors (``robot.normalize``, by the robot's limits whatever
  normalisation the model used), the paper's "Joint Loss"; ``arm_joint_mse`` and ``hand_mse`` split it
  into the arm joints and the hand motors (given their indices).
- ``cartesian_mse``: MSE of the end-effector positions in metres (squared metres), over frames, arms and axes.
- ``cartesian_mse_7``: MSE over the seven values the paper's section 3.3 says describe the end effector,
  position (m) and unit quaternion (w, x, y, z; the sign that matches better, q and -q being one rotation),
  mixed units as in the paper (when the evaluation passes quaternions).
- ``axis_error_m``: mean absolute end-effector distance along x, y and z in metres (the paper's axis columns),
  averaged over arms; ``per_arm`` gives each arm alone, ``per_participant`` the same numbers per demonstrator.

`compute_metrics` works on whole arrays; `EvalCollector` gathers them batch by batch during evaluation.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

AXES = ("x", "y", "z")


def _as_np(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().float().cpu().numpy().astype(np.float64)
    return np.asarray(x, dtype=np.float64)


def _axis_dict(values: np.ndarray) -> dict[str, float]:
    out = {a: float(v) for a, v in zip(AXES, values, strict=True)}
    out["mean"] = float(np.mean(values))
    return out


def _position_metrics(pred_pos: np.ndarray, true_pos: np.ndarray) -> dict[str, Any]:
    """Metrics of positions [N, 3] (one arm) or [N, A, 3] (all arms)."""
    diff = pred_pos - true_pos
    axes = np.abs(diff).reshape(-1, 3).mean(axis=0)
    return {
        "cartesian_mse": float(np.mean(diff**2)),
        "axis_error_m": _axis_dict(axes),
        "ee_distance_m": float(np.linalg.norm(diff, axis=-1).mean()),
    }


def compute_metrics(
    pred_norm: Any,
    true_norm: Any,
    pred_pos: Any,
    true_pos: Any,
    arm_names: Sequence[str],
    participants: Sequence[str] | None = None,
    arm_joint_indices: Sequence[int] | None = None,
) -> dict[str, Any]:
    """All metrics of one evaluation.

    pred_norm, true_norm: [N, n_actions] normalised actions; pred_pos, true_pos: [N, n_arms, 3] end-effector
    positions in metres; participants: N demonstrator ids for the per-participant breakdown;
    arm_joint_indices: which actions are arm joints (the others hand motors), for the split joint MSE.
    """
    pn, tn = _as_np(pred_norm), _as_np(true_norm)
    pp, tp = _as_np(pred_pos), _as_np(true_pos)
    if pn.shape != tn.shape or pn.ndim != 2:
        raise ValueError(f"normalised actions must both be [N, n], got {pn.shape} and {tn.shape}")
    if pp.shape != tp.shape or pp.ndim != 3 or pp.shape[-1] != 3:
        raise ValueError(f"positions must both be [N, arms, 3], got {pp.shape} and {tp.shape}")
    if pp.shape[0] != pn.shape[0]:
        raise ValueError(f"{pn.shape[0]} action rows but {pp.shape[0]} position rows")
    if pp.shape[1] != len(arm_names):
        raise ValueError(f"positions have {pp.shape[1]} arms, arm_names {list(arm_names)}")
    n = pn.shape[0]
    if n == 0:
        raise ValueError("no frames to evaluate")
    arm_mask = None
    if arm_joint_indices is not None:
        arm_mask = np.zeros(pn.shape[1], dtype=bool)
        arm_mask[list(arm_joint_indices)] = True

    def joint_errors(m: np.ndarray | slice) -> dict[str, float]:
        sq = (pn[m] - tn[m]) ** 2
        out = {"joint_mse": float(np.mean(sq))}
        if arm_mask is not None:
            out["arm_joint_mse"] = float(np.mean(sq[:, arm_mask]))
            out["hand_mse"] = float(np.mean(sq[:, ~arm_mask])) if (~arm_mask).any() else 0.0
        return out

    out: dict[str, Any] = {"n_frames": n, "arms": list(arm_names), **joint_errors(slice(None))}
    out.update(_position_metrics(pp, tp))
    out["per_arm"] = {arm: _position_metrics(pp[:, i], tp[:, i]) for i, arm in enumerate(arm_names)}
    if participants is not None:
        parts = np.asarray([str(p) for p in participants])
        if len(parts) != n:
            raise ValueError(f"{len(parts)} participant ids for {n} frames")
        per: dict[str, Any] = {}
        for pid in sorted(set(parts.tolist()), key=natural_key):
            m = parts == pid
            entry: dict[str, Any] = {"n_frames": int(m.sum()), **joint_errors(m)}
            entry.update(_position_metrics(pp[m], tp[m]))
            per[pid] = entry
        out["per_participant"] = per
    return out


def natural_key(text: str) -> list[Any]:
    """Sort key putting "p2" before "p10"."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


@dataclass
class EvalCollector:
    """Collects predictions batch by batch (as numpy), then computes metrics and feeds the figures."""

    arm_names: list[str]
    arm_joint_indices: list[int] | None = None
    pred_norm: list[np.ndarray] = field(default_factory=list)
    true_norm: list[np.ndarray] = field(default_factory=list)
    pred_pos: list[np.ndarray] = field(default_factory=list)
    true_pos: list[np.ndarray] = field(default_factory=list)
    participants: list[str] = field(default_factory=list)
    episode_index: list[np.ndarray] = field(default_factory=list)
    frame_index: list[np.ndarray] = field(default_factory=list)
    index: list[np.ndarray] = field(default_factory=list)
    pred_quat: list[np.ndarray] = field(default_factory=list)
    true_quat: list[np.ndarray] = field(default_factory=list)

    def add(
        self,
        pred_norm: Any,
        true_norm: Any,
        pred_pos: Any,
        true_pos: Any,
        participants: Sequence[str],
        episode_index: Any,
        frame_index: Any,
        index: Any,
        pred_quat: Any = None,
        true_quat: Any = None,
    ) -> None:
        if pred_quat is not None and true_quat is not None:
            self.pred_quat.append(_as_np(pred_quat))
            self.true_quat.append(_as_np(true_quat))
        self.pred_norm.append(_as_np(pred_norm))
        self.true_norm.append(_as_np(true_norm))
        self.pred_pos.append(_as_np(pred_pos))
        self.true_pos.append(_as_np(true_pos))
        self.participants.extend(str(p) for p in participants)
        self.episode_index.append(_as_np(episode_index).astype(np.int64).reshape(-1))
        self.frame_index.append(_as_np(frame_index).astype(np.int64).reshape(-1))
        self.index.append(_as_np(index).astype(np.int64).reshape(-1))

    def __len__(self) -> int:
        return len(self.participants)

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything collected, concatenated."""
        if not self.participants:
            raise ValueError("no frames collected")
        cat = np.concatenate
        return {
            "pred_norm": cat(self.pred_norm),
            "true_norm": cat(self.true_norm),
            "pred_pos": cat(self.pred_pos),
            "true_pos": cat(self.true_pos),
            "participants": np.asarray(self.participants),
            "episode_index": cat(self.episode_index),
            "frame_index": cat(self.frame_index),
            "index": cat(self.index),
        }

    def metrics(self) -> dict[str, Any]:
        a = self.arrays()
        out = compute_metrics(
            a["pred_norm"],
            a["true_norm"],
            a["pred_pos"],
            a["true_pos"],
            self.arm_names,
            a["participants"].tolist(),
            self.arm_joint_indices,
        )
        if self.pred_quat and len(self.pred_quat) == len(self.pred_pos):
            out["cartesian_mse_7"] = pose7_mse(
                a["pred_pos"], a["true_pos"], np.concatenate(self.pred_quat), np.concatenate(self.true_quat)
            )
        return out


def pose7_mse(
    pred_pos: np.ndarray, true_pos: np.ndarray, pred_quat: np.ndarray, true_quat: np.ndarray
) -> float:
    """MSE over position (3, m) + quaternion (4) per arm and frame; each quaternion compared with the sign
    that matches better."""
    same = ((pred_quat - true_quat) ** 2).sum(-1)
    flipped = ((pred_quat + true_quat) ** 2).sum(-1)
    sq = ((pred_pos - true_pos) ** 2).sum(-1) + np.minimum(same, flipped)
    return float(sq.mean() / 7)
