"""`OnnxImitator`: the exported network (`dirigent export`) on ONNX Runtime; numpy + PIL only, no PyTorch.

    from dirigent.inference.onnx_backend import OnnxImitator
    imitator = OnnxImitator.from_pretrained("runs/demo/export/onnx")   # or the run folder
    q = imitator("frame.jpg")             # np.float32 [n] inside the limits; Imitator's output within 1e-4
    qs = imitator.sample(frame, k=8)      # [8, n] from 8 starting noises, the image path once

One denoising step from pure noise (the model's default inference), as `Imitator(steps=1)`; frames are
resized exactly as the PyTorch imitator resizes them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dirigent.inference.images import ImageLike, load_rgb

DEPLOY_NAME = "deploy.json"
DEPLOY_FORMAT = "dirigent-onnx/1"


def resolve_export(path: str | os.PathLike) -> Path:
    """An export folder, or a run folder holding export/onnx."""
    path = Path(path)
    for candidate in (path, path / "export" / "onnx"):
        if (candidate / DEPLOY_NAME).is_file():
            return candidate
    raise FileNotFoundError(
        f"{path}: no {DEPLOY_NAME} (in it or in export/onnx/); run `dirigent export --run {path}` first"
    )


class OnnxImitator:
    """See the module docstring. `threads`: ONNX Runtime intra-op threads (default: its own choice)."""

    steps = 1

    def __init__(self, directory: str | os.PathLike, threads: int | None = None) -> None:
        import onnxruntime as ort

        self.directory = resolve_export(directory)
        meta = json.loads((self.directory / DEPLOY_NAME).read_text())
        if meta.get("format") != DEPLOY_FORMAT:
            raise ValueError(
                f"{self.directory / DEPLOY_NAME}: format {meta.get('format')!r}, not {DEPLOY_FORMAT}"
            )
        self.meta = meta
        self.action_names: list[str] = list(meta["action_names"])
        self.image_size = int(meta["image_size"])
        self.seed = int(meta["seed"])
        self.n_actions = int(meta["n_actions"])
        self.noise = np.asarray(meta["noise"], dtype=np.float32)
        self.top = int(meta["top_timestep"])
        self._low = np.asarray(meta["normalization"]["low"], dtype=np.float32)
        self._high = np.asarray(meta["normalization"]["high"], dtype=np.float32)
        self.limits = (
            np.asarray(meta["limits"]["low"], dtype=np.float32),
            np.asarray(meta["limits"]["high"], dtype=np.float32),
        )
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        providers = ["CPUExecutionProvider"]
        self.encoder = ort.InferenceSession(str(self.directory / "encoder.onnx"), opts, providers=providers)
        self.denoiser = ort.InferenceSession(str(self.directory / "denoiser.onnx"), opts, providers=providers)

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike, threads: int | None = None) -> OnnxImitator:
        return cls(path, threads=threads)

    def reset(self) -> None:
        """Nothing to forget (no past frames)."""

    def _images(self, images: Sequence[ImageLike]) -> np.ndarray:
        arrays = np.stack([load_rgb(img, self.image_size) for img in images])
        return np.ascontiguousarray(arrays.transpose(0, 3, 1, 2), dtype=np.float32) / np.float32(255.0)

    def features(self, images: Sequence[ImageLike]) -> list[np.ndarray]:
        """The image path's outputs c1, c2, c3 for a batch of frames."""
        return self.encoder.run(None, {"image": self._images(images)})

    def actions(self, x0: np.ndarray) -> np.ndarray:
        """Model vectors [N, D] -> joint values [N, n] inside the robot's limits (float32, as PyTorch)."""
        x = np.clip(x0[:, : self.n_actions].astype(np.float32), -1.0, 1.0)
        q = self._low + (x + np.float32(1.0)) * (self._high - self._low) / np.float32(2.0)
        return np.clip(q, self.limits[0], self.limits[1]).astype(np.float32)

    def denoise(self, feats: list[np.ndarray], noise: np.ndarray) -> np.ndarray:
        """One step from `noise` [N, D] at the top noise level with features of batch N -> x0 [N, D]."""
        t = np.full(len(noise), self.top, dtype=np.int64)
        (x0,) = self.denoiser.run(None, {"x": noise, "t": t, "c1": feats[0], "c2": feats[1], "c3": feats[2]})
        return np.clip(x0, -1.0, 1.0)

    def predict_batch(self, images: Sequence[ImageLike]) -> np.ndarray:
        """Independent frames -> float32 [B, n] (each from the same starting noise, as Imitator)."""
        if len(images) == 0:
            return np.zeros((0, self.n_actions), dtype=np.float32)
        feats = self.features(images)
        noise = np.repeat(self.noise[:1], len(images), axis=0)
        return self.actions(self.denoise(feats, noise))

    def __call__(self, image: ImageLike) -> np.ndarray:
        return self.predict_batch([image])[0]

    def sample(self, image: ImageLike, k: int, features: list | None = None) -> np.ndarray:
        """k commands for one frame from the first k stored starting noises -> float32 [k, n]; a list given as
        `features` receives the frame's condition features [c1, c2, c3]."""
        if not 1 <= k <= len(self.noise):
            raise ValueError(f"k must be in 1..{len(self.noise)} (the stored starting noises), got {k}")
        feats = self.features([image])
        if features is not None:
            features[:] = feats
        return self.actions(self.denoise([np.repeat(f, k, axis=0) for f in feats], self.noise[:k]))

    def condition_features(self, images: Sequence[ImageLike]) -> list[np.ndarray]:
        return self.features(images)
