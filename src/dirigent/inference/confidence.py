"""When not to move: how familiar a frame looks to the model, and how much its samples disagree.

Two signals, both computed from what the imitator runs anyway:

- **familiarity**: the Mahalanobis distance of the frame's pooled image-path features (the condition encoder's
  outputs, mean- and max-pooled) from those of the run's training frames. `calibrate` fits the mean and a
  shrunk covariance on training frames; the hold threshold comes from people the statistics have not seen
  (each of a few training people left out of the fit in turn), because a new demonstrator is the normal case
  and looks less familiar than the training people. A frame farther than that is unlike anything the model
  learned from (an empty room, a photo without arms) and the robot holds still.
- **spread**: K commands from K starting noises (`Imitator.sample`, the image path once); the RMS distance
  of each arm's end effector from the samples' mean, in metres.

`HoldMonitor` turns them into a decision per frame, with hysteresis: it resumes following only after
`resume_frames` familiar frames in a row. The statistics live beside the checkpoint, as safetensors + JSON:
RUN/confidence/familiarity.safetensors and familiarity.json.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

STATS_NAME = "familiarity.safetensors"
META_NAME = "familiarity.json"
SHRINK = 0.1  # covariance shrinkage towards its diagonal (a few thousand frames for a few hundred features)


GRID = 4


def pool_features(feats: list[Any]) -> np.ndarray:
    """Condition features [c1, c2, c3] (torch or numpy, [B, C, H, W]) -> [B, C * 4 * 4] float64: the deepest
    map c3 averaged onto a 4 x 4 grid, so that where things are in the frame counts (a person fills its
    middle; measured against mean / max pooling of c1-c3 in the README)."""
    c3 = feats[2]
    c3 = np.asarray(c3.float().cpu().numpy() if hasattr(c3, "float") else c3, dtype=np.float64)
    b, c, h, w = c3.shape
    if h % GRID or w % GRID:
        raise ValueError(f"condition features {list(c3.shape)}: H and W must be multiples of {GRID}")
    return c3.reshape(b, c, GRID, h // GRID, GRID, w // GRID).mean(axis=(3, 5)).reshape(b, -1)


@dataclasses.dataclass
class Familiarity:
    mean: np.ndarray
    precision: np.ndarray
    threshold: float
    info: dict[str, Any]
    _precision_t: Any = dataclasses.field(default=None, repr=False)

    def distance(self, pooled: np.ndarray) -> np.ndarray:
        """[B, F] pooled features -> [B] Mahalanobis distances."""
        d = np.asarray(pooled, dtype=np.float64) - self.mean
        if "torch" in sys.modules:
            # torch's own thread pool: numpy's BLAS pool would spin beside it and slow the next forward pass
            # of the model ~7x on 2 cores (measured); numpy's einsum is single-threaded but ~10x slower.
            import torch

            if self._precision_t is None:
                self._precision_t = torch.from_numpy(self.precision)
            dt = torch.from_numpy(d)
            return torch.sqrt(((dt @ self._precision_t) * dt).sum(dim=1).clamp_min(0.0)).numpy()
        return np.sqrt(np.maximum(np.einsum("bi,ij,bj->b", d, self.precision, d, optimize=False), 0.0))

    def save(self, directory: str | os.PathLike) -> Path:
        from safetensors.numpy import save_file

        from dirigent.utils.io import atomic_path, write_json_atomic

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_path(directory / STATS_NAME) as tmp:
            save_file({"mean": self.mean, "precision": self.precision.astype(np.float32)}, str(tmp))
        write_json_atomic(directory / META_NAME, {**self.info, "threshold": self.threshold})
        return directory

    @classmethod
    def load(cls, directory: str | os.PathLike) -> Familiarity:
        from safetensors.numpy import load_file

        directory = Path(directory)
        for name in (STATS_NAME, META_NAME):
            if not (directory / name).is_file():
                raise FileNotFoundError(
                    f"{directory / name}: not found; run `dirigent calibrate --run RUN` to write it"
                )
        tensors = load_file(str(directory / STATS_NAME))
        info = json.loads((directory / META_NAME).read_text())
        mean, precision = tensors["mean"], tensors["precision"].astype(np.float64)
        if mean.ndim != 1 or precision.shape != (len(mean), len(mean)):
            raise ValueError(
                f"{directory / STATS_NAME}: mean {mean.shape} and precision {precision.shape} disagree"
            )
        return cls(mean=mean, precision=precision, threshold=float(info["threshold"]), info=info)


def fit(train: np.ndarray) -> Familiarity:
    """Mean and shrunk-covariance precision of pooled features [N, F] (threshold not yet set)."""
    mean = train.mean(axis=0)
    cov = np.cov(train, rowvar=False)
    cov = (1 - SHRINK) * cov + SHRINK * np.diag(np.diag(cov)) + 1e-6 * np.eye(len(mean))
    return Familiarity(mean=mean, precision=np.linalg.inv(cov), threshold=np.inf, info={})


def fit_familiarity(
    train: np.ndarray, people: np.ndarray, quantile: float = 0.995, margin: float = 1.0, folds: int = 10
) -> Familiarity:
    """Fit on pooled training features [N, F] of `people` [N] (their participant ids); the threshold is
    margin x the `quantile` of the distances of each of up to `folds` people from a fit without them."""
    ids = sorted(set(people.tolist()))
    if len(ids) < 2:
        raise ValueError(f"calibration needs training frames of at least 2 people, got {ids}")
    if folds >= len(ids):
        left_out = ids
    else:  # evenly spread over the (naturally sorted) people
        left_out = [ids[round(k * (len(ids) - 1) / max(folds - 1, 1))] for k in range(folds)]
    held = []
    for person in dict.fromkeys(left_out):
        inside = people != person
        held.append(fit(train[inside]).distance(train[~inside]))
    d_new = np.concatenate(held)
    fam = fit(train)
    fam.threshold = float(margin * np.quantile(d_new, quantile))
    fam.info = {
        "features": int(train.shape[1]),
        "fit_frames": int(len(train)),
        "people": ids,
        "left_out_people": list(dict.fromkeys(left_out)),
        "quantile": quantile,
        "margin": margin,
        "left_out_distance": {q: float(np.quantile(d_new, float(q))) for q in ("0.5", "0.99", "0.995", "1")},
    }
    return fam


def arm_spread(robot: Any, samples: np.ndarray) -> np.ndarray:
    """K commands [K, n] -> per-arm RMS distance (m) of the end effectors from their mean, [arms]."""
    import torch

    with torch.no_grad():
        p = robot.forward_kinematics(torch.from_numpy(np.asarray(samples, dtype=np.float32))).position
    d = (p - p.mean(dim=0, keepdim=True)).norm(dim=-1)
    return d.pow(2).mean(dim=0).sqrt().numpy()


class HoldMonitor:
    """Per-frame hold decision from the familiarity distance and the arms' spread (module docstring)."""

    def __init__(
        self,
        familiarity: Familiarity | None = None,
        max_spread: float | None = None,
        resume_frames: int = 3,
    ) -> None:
        self.familiarity = familiarity
        self.max_spread = max_spread
        self.resume_frames = int(resume_frames)
        self._familiar_run = self.resume_frames  # start ready to follow
        self.holding = False

    def __call__(
        self, pooled: np.ndarray | None, spread: np.ndarray | None
    ) -> tuple[str | None, dict[str, float]]:
        """-> (hold reason or None, the measured signals)."""
        signals: dict[str, float] = {}
        reason = None
        if self.familiarity is not None and pooled is not None:
            d = float(self.familiarity.distance(pooled.reshape(1, -1))[0])
            signals["familiarity_distance"] = d
            if d > self.familiarity.threshold:
                reason = f"unfamiliar scene (feature distance {d:.1f} > {self.familiarity.threshold:.1f})"
        if spread is not None:
            signals["spread_m"] = float(np.max(spread))
            if reason is None and self.max_spread is not None and float(np.max(spread)) > self.max_spread:
                reason = f"uncertain (arm spread {float(np.max(spread)):.3f} m > {self.max_spread:.3f} m)"
        if reason is not None:
            self._familiar_run = 0
            self.holding = True
            return reason, signals
        self._familiar_run += 1
        if self.holding and self._familiar_run < self.resume_frames:
            return f"resuming ({self._familiar_run}/{self.resume_frames} familiar frames)", signals
        self.holding = False
        return None, signals
