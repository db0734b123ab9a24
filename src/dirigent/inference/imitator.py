"""`Imitator`: one camera frame of a human -> the robot's joint command (radians, inside the limits).

    imitator = Imitator.from_pretrained("runs/demo")  # a run folder or a pretrained_model folder
    q = imitator("frame.jpg")  # np.float32 [n]; also HxWx3 uint8 arrays and PIL images
    dict(zip(imitator.action_names, q))

Images of any size are resized to the model's input size exactly like the training cache does (PIL bicubic,
antialiased). Models trained with past frames keep a history of the frames they were called with (`reset()`
clears it); models with a pose condition take COCO-17 keypoints (and, for pose3d, their depths in metres)
through `from_keypoints`.
"""

from __future__ import annotations

import collections
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirigent.data.keypoints import KEYPOINTS_DEPTH_KEY, KEYPOINTS_KEY
from dirigent.inference.images import ImageLike, load_rgb
from dirigent.models.checkpoint import CONFIG_NAME, load_pretrained


def starting_noise(dim: int, seed: int, rows: int) -> np.ndarray:
    """Row k: torch.randn(1, dim) from Generator(seed + k); row 0 is the noise every frame starts from."""
    out = [torch.randn(1, dim, generator=torch.Generator().manual_seed(seed + k)) for k in range(rows)]
    return torch.cat(out).numpy().astype(np.float32)


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """RUN, RUN/checkpoints/last, a pretrained_model folder or a shipped model's name (`nicol-sim`) -> the
    folder holding config.json."""
    from dirigent.pretrained import resolve_run

    path = resolve_run(path)
    for candidate in (path, path / "pretrained_model", path / "checkpoints" / "last" / "pretrained_model"):
        if (candidate / CONFIG_NAME).is_file():
            return candidate
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such run or checkpoint folder")
    raise FileNotFoundError(
        f"{path}: no checkpoint found (looked for {CONFIG_NAME} in it, in pretrained_model/ "
        "and in checkpoints/last/pretrained_model/)"
    )


class Imitator:
    """A loaded policy that turns images into joint commands (see the module docstring)."""

    def __init__(self, policy: Any, steps: int | None = None, seed: int | None = 0):
        """`policy`: a DirigentPolicy (or the baseline, which ignores `steps` and `seed`)."""
        self.policy = policy.eval()
        self.steps = getattr(policy.cfg, "inference_steps", 1) if steps is None else int(steps)
        self.seed = seed
        self._history: collections.deque[torch.Tensor] = collections.deque(
            maxlen=max(policy.cfg.past_frames, 1)
        )

    @classmethod
    def from_pretrained(
        cls,
        path: str | os.PathLike,
        steps: int | None = None,
        device: str | None = None,
        robot: Any = None,
        precision: str | None = None,
        seed: int | None = 0,
        backend: str = "torch",
    ) -> Imitator:
        """Load from a run folder (RUN/checkpoints/last/pretrained_model), a pretrained_model folder, or a
        model shipped with the package by name (`"nicol-sim"`, see `dirigent.pretrained`).

        backend="onnxruntime" returns an `OnnxImitator` on the run's export (`dirigent export`), which needs
        neither PyTorch nor autograd (one denoising step; steps, device, precision, seed do not apply).
        """
        if backend == "onnxruntime":
            from dirigent.inference.onnx_backend import OnnxImitator

            return OnnxImitator.from_pretrained(path)  # type: ignore[return-value]
        if backend != "torch":
            raise ValueError(f"backend must be 'torch' or 'onnxruntime', got {backend!r}")
        policy = load_pretrained(resolve_checkpoint(path), robot=robot, device=device, precision=precision)
        return cls(policy, steps=steps, seed=seed)

    @property
    def action_names(self) -> list[str]:
        return list(self.policy.action_names)

    @property
    def image_size(self) -> int:
        return self.policy.cfg.image_size

    def reset(self) -> None:
        """Forget the past frames (start of a new demonstration)."""
        self._history.clear()

    def _noise(self, batch: int) -> torch.Tensor | None:
        """The same starting noise for every frame (seeded), so an answer does not depend on the batching."""
        if self.seed is None or not hasattr(self.policy, "diffusion"):
            return None
        dim = self.policy.network.vector_dim
        row = torch.randn(1, dim, generator=torch.Generator().manual_seed(self.seed))
        return row.expand(batch, dim).contiguous()

    def _tensor(self, images: Sequence[ImageLike]) -> torch.Tensor:
        arrays = [load_rgb(img, self.image_size) for img in images]
        return torch.from_numpy(np.stack(arrays)).permute(0, 3, 1, 2).float().div_(255.0)

    def _run(self, batch: dict[str, Any], size: int) -> np.ndarray:
        gen = None if self.seed is None else torch.Generator().manual_seed(self.seed + 1)
        with torch.inference_mode():  # the answer leaves as numpy: no autograd bookkeeping at all
            q = self.policy.predict(batch, steps=self.steps, generator=gen, noise=self._noise(size))
        return q.float().cpu().numpy().astype(np.float32)

    def __call__(self, image: ImageLike) -> np.ndarray:
        """One frame -> np.float32 [n] (radians; hand motors in motor units), inside the robot's limits."""
        if self.policy.cfg.condition != "rgb":
            raise ValueError(
                f"this model is conditioned on {self.policy.cfg.condition} keypoints, "
                "not on images: use Imitator.from_keypoints"
            )
        img = self._tensor([image])
        batch: dict[str, Any] = {"image": img}
        k = self.policy.cfg.past_frames
        if k > 0:
            # A demonstration's first frames use the current frame as their own past.
            past = list(self._history) or [img[0]]
            past = [past[0]] * (k - len(past)) + past
            batch["past_images"] = torch.stack(past).unsqueeze(0)
            self._history.append(img[0])
        return self._run(batch, 1)[0]

    def predict_batch(self, images: Sequence[ImageLike]) -> np.ndarray:
        """Independent frames -> np.float32 [len(images), n] (no past-frame history)."""
        if self.policy.cfg.condition != "rgb":
            raise ValueError(
                f"this model is conditioned on {self.policy.cfg.condition} keypoints: "
                "use Imitator.from_keypoints"
            )
        if len(images) == 0:
            return np.zeros((0, len(self.action_names)), dtype=np.float32)
        img = self._tensor(images)
        batch: dict[str, Any] = {"image": img}
        if self.policy.cfg.past_frames > 0:
            batch["past_images"] = img.unsqueeze(1).repeat(1, self.policy.cfg.past_frames, 1, 1, 1)
        return self._run(batch, len(images))

    def sample(self, image: ImageLike, k: int, features: list | None = None) -> np.ndarray:
        """k commands for one frame from k starting noises (rows of `starting_noise(D, seed, k)`; row 0 is
        what `__call__` starts from), the image path run once -> np.float32 [k, n]. Pass a list as
        `features` to receive the frame's condition features [c1, c2, c3] (for `confidence.pool_features`)."""
        if (
            self.policy.cfg.condition != "rgb"
            or self.policy.cfg.past_frames
            or not hasattr(self.policy, "diffusion")
        ):
            raise ValueError("sample() needs an RGB diffusion model without past frames")
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        noise = torch.from_numpy(starting_noise(self.policy.network.vector_dim, self.seed or 0, k))
        gen = torch.Generator().manual_seed((self.seed or 0) + 1)
        with torch.inference_mode():
            q = self.policy.predict(
                {"image": self._tensor([image])},
                steps=self.steps,
                generator=gen,
                noise=noise,
                samples=k,
                features=features,
            )
        return q.float().cpu().numpy().astype(np.float32)

    def condition_features(self, images: Sequence[ImageLike]) -> list[torch.Tensor]:
        """The image path's outputs [c1, c2, c3] for a batch of frames (float32)."""
        with torch.inference_mode():
            cond = self.policy.condition_image({"image": self._tensor(images)})
            net = self.policy.inference_network()
            with self.policy.autocast():
                return [f.float() for f in net.encode_condition(cond)]

    def from_keypoints(
        self, keypoints: np.ndarray | torch.Tensor, depth: np.ndarray | torch.Tensor | None = None
    ) -> np.ndarray:
        """COCO-17 keypoints [17, 3] or [B, 17, 3] (u, v in [0, 1], visibility) -> actions.

        depth: each keypoint's depth along the camera's optical axis in metres, [17] or [B, 17]; pose3d models
        need it (pose2d models ignore it).
        """
        if self.policy.cfg.condition == "rgb":
            raise ValueError("this model is conditioned on RGB images: call the imitator with an image")
        kp = torch.as_tensor(np.asarray(keypoints, dtype=np.float32))
        single = kp.ndim == 2
        n = 1 if single else kp.shape[0]
        batch: dict[str, Any] = {KEYPOINTS_KEY: kp.reshape(n, -1)}
        if self.policy.cfg.condition == "pose3d":
            if depth is None:
                raise ValueError("this model is conditioned on pose3d: pass each keypoint's depth (metres)")
            z = torch.as_tensor(np.asarray(depth, dtype=np.float32))
            if z.numel() != 17 * n:
                raise ValueError(f"depth must be [17] or [B, 17] for {n} keypoint sets, got {list(z.shape)}")
            batch[KEYPOINTS_DEPTH_KEY] = z.reshape(n, 17)
        out = self._run(batch, n)
        return out[0] if single else out
