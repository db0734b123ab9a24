"""`DirigentPolicy`: the DIRIGENt network + diffusion + the robot's FK + normalisation, with safe checkpoints.

Loss and units (what `compute_loss` returns in `info`):

- ``joint_mse``: MSE between predicted and target actions, **normalised units**: every action is mapped from
  its limits [low, high] to [-1, 1] (so 1 unit = half the joint's range).
- ``cartesian_mse``: MSE between the end-effector positions (metres, robot base frame) from the robot's
  differentiable forward kinematics of the denormalised predicted actions and of the target actions, in
  **m^2** (averaged over arms and x, y, z).
- ``loss`` = w_joint * joint_mse + w_cartesian * cartesian_mse (defaults 1 and 1), plus, with direct
  Cartesian generation, w_direct_cartesian * ``direct_cartesian_mse`` (normalised units: positions mapped to
  [-1, 1] over the workspace box stored in the checkpoint, quaternions as is) and, with the consistency
  ablation, w_consistency * ``consistency_mse`` (m^2, direct positions vs FK of the predicted joints).
- with ``aux_depth`` > 0 (training only), aux_depth * ``aux_depth_mse``: the auxiliary head's error on the
  elbows' and wrists' depths relative to the shoulders (units of 0.3 m; `aux_depth_target`).
- with ``aux_keypoints`` > 0 (training only), aux_keypoints * ``aux_keypoints_mse``: the spatial read-out's
  first six keypoints against the person's shoulders, elbows and wrists in the (augmented) image, in [-1, 1]
  image units, over the keypoints in view (`aux_keypoint_target`).

FK runs in float32 outside autocast; the network runs under bf16 autocast where `precision` allows.

Checkpoint folder (`save_pretrained`): ``model.safetensors`` (network weights), ``config.json`` (format and
version, model config, robot name + action names + the sha256 of its copy, normalisation = the limits used,
scheduler config, size and sha256 of the weights) and ``robot/`` (the copy of the robot: spec, URDF, meshes;
`dirigent.robots.bundle`). `from_pretrained` reads only these (no pickles, no code).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from dirigent.data.keypoints import (
    COCO17,
    COCO17_ARMS,
    DETECTED_3D_KEY,
    DETECTED_DEPTH_OFFSET_M,
    DETECTED_KEY,
    KEYPOINTS_DEPTH_KEY,
    KEYPOINTS_KEY,
)
from dirigent.models.checkpoint import (
    CONFIG_NAME,
    FORMAT_VERSION,
    WEIGHTS_NAME,
    check_robot,
    load_weights,
    read_meta,
    register_format,
    save_checkpoint,
)
from dirigent.models.conditions import draw_keypoint_batch, overlay_past_frames
from dirigent.models.config import DirigentConfig, upgrade_model_dict
from dirigent.models.diffusion import ActionDiffusion
from dirigent.models.network import DirigentNetwork
from dirigent.utils.config import from_dict, to_dict
from dirigent.utils.device import use_bf16

FORMAT = "dirigent-policy"
KEYPOINT_KEYS = (KEYPOINTS_KEY, DETECTED_KEY, "keypoints")  # [B, 51] COCO-17 (u, v, visibility or score)
DEPTH_KEYS = (KEYPOINTS_DEPTH_KEY, "keypoints_depth")  # [B, 17] metres, for pose3d
AUX_DEPTH_SCALE_M = 0.3  # the arm's reach in depth: the auxiliary targets come out within about +-1
AUX_DEPTH_POINTS = tuple(COCO17.index(n) for n in ("left_elbow", "right_elbow", "left_wrist", "right_wrist"))
SHOULDERS = (COCO17.index("left_shoulder"), COCO17.index("right_shoulder"))
ARM_POINTS = tuple(COCO17.index(n) for n in COCO17_ARMS)
AUX_MIN_SCORE = 0.5  # keypoints scored (or visible) below this are left out of the auxiliary keypoint loss

__all__ = ["CONFIG_NAME", "FORMAT", "FORMAT_VERSION", "WEIGHTS_NAME", "DirigentPolicy"]


class DirigentPolicy(nn.Module):
    """Image (+ optional past frames / keypoints) -> robot actions, by x0-predicting diffusion."""

    def __init__(
        self,
        cfg: DirigentConfig,
        robot: Any,
        normalization: dict[str, Any] | None = None,
        scheduler: dict[str, Any] | None = None,
    ):
        super().__init__()
        self.cfg = cfg
        self.robot = robot
        self.action_names = list(robot.action_names)
        self.n_actions = len(self.action_names)
        self.n_arms = len(robot.arms)
        self.cartesian_dim = 7 * self.n_arms if cfg.cartesian_in_diffusion else 0
        self.network = DirigentNetwork(cfg, self.n_actions + self.cartesian_dim)
        if cfg.channels_last:
            self.network.to(memory_format=torch.channels_last)
        self.diffusion = ActionDiffusion(cfg, scheduler)
        self.normalization = normalization or self.default_normalization(robot, cfg)
        norm = self.normalization
        needed = ["action_low", "action_high"] + (
            ["position_low", "position_high"] if self.cartesian_dim else []
        )
        missing = [k for k in needed if k not in norm]
        if missing:
            raise ValueError(f"normalization lacks {missing}")
        if any(h <= lo for lo, h in zip(norm["action_low"], norm["action_high"], strict=False)):
            raise ValueError("normalization: every action needs high > low")
        self.register_buffer(
            "action_low", torch.tensor(norm["action_low"], dtype=torch.float32), persistent=False
        )
        self.register_buffer(
            "action_high", torch.tensor(norm["action_high"], dtype=torch.float32), persistent=False
        )
        if self.action_low.shape != (self.n_actions,) or self.action_high.shape != (self.n_actions,):
            raise ValueError(f"normalization limits must have {self.n_actions} values")
        if cfg.cartesian_in_diffusion:
            self.register_buffer(
                "position_low", torch.tensor(norm["position_low"], dtype=torch.float32), persistent=False
            )
            self.register_buffer(
                "position_high", torch.tensor(norm["position_high"], dtype=torch.float32), persistent=False
            )
        self.precision: str = cfg.precision
        self._bf16_cache: tuple[Any, DirigentNetwork] | None = None

    # ------------------------------------------------------------------ normalisation
    @staticmethod
    def default_normalization(robot: Any, cfg: DirigentConfig) -> dict[str, Any]:
        """Action limits from the robot; with direct Cartesian generation also a workspace box per arm and
        axis (min/max of FK over 512 seeded uniform configurations, widened by 10%)."""
        low, high = robot.limits
        norm: dict[str, Any] = {
            "action_low": [float(v) for v in low],
            "action_high": [float(v) for v in high],
        }
        if cfg.cartesian_in_diffusion:
            gen = torch.Generator().manual_seed(0)
            q = robot.sample(512, generator=gen)
            with torch.no_grad():
                pos = robot.forward_kinematics(q).position.float()
            lo, hi = pos.amin(0), pos.amax(0)
            pad = 0.10 * (hi - lo) + 1e-3
            norm["position_low"] = (lo - pad).tolist()
            norm["position_high"] = (hi + pad).tolist()
        return norm

    @staticmethod
    def dataset_normalization(robot: Any, cfg: DirigentConfig, actions: torch.Tensor) -> dict[str, Any]:
        """Normalisation by the training frames' range: each action's [min, max] widened by 5% of the range
        (at least 0.02) and kept within the robot's limits, so that [-1, 1] spans what the data does. The
        robot's limits still clamp every prediction."""
        norm = DirigentPolicy.default_normalization(robot, cfg)
        low, high = robot.limits
        a = torch.as_tensor(actions, dtype=torch.float32)
        if a.ndim != 2 or a.shape[1] != len(low) or a.shape[0] == 0:
            raise ValueError(f"dataset normalisation needs actions [N, {len(low)}], got {list(a.shape)}")
        lo, hi = a.amin(0), a.amax(0)
        pad = (0.05 * (hi - lo)).clamp(min=0.02)
        norm["action_low"] = torch.maximum(lo - pad, low).tolist()
        norm["action_high"] = torch.minimum(hi + pad, high).tolist()
        norm["source"] = "dataset"
        if cfg.cartesian_in_diffusion:
            with torch.no_grad():
                pos = robot.forward_kinematics(a).position.float()
            plo, phi = pos.amin(0), pos.amax(0)
            ppad = (0.05 * (phi - plo)).clamp(min=0.01)
            norm["position_low"] = (plo - ppad).tolist()
            norm["position_high"] = (phi + ppad).tolist()
        return norm

    def normalize_actions(self, q: torch.Tensor) -> torch.Tensor:
        return 2 * (q - self.action_low) / (self.action_high - self.action_low) - 1

    def denormalize_actions(self, x: torch.Tensor) -> torch.Tensor:
        return self.action_low + (x + 1) * (self.action_high - self.action_low) / 2

    def clamp_actions(self, q: torch.Tensor) -> torch.Tensor:
        """Clamp into the robot's limits (which may be narrower than the normalisation limits)."""
        return self.robot.clamp(q)

    def _normalize_positions(self, p: torch.Tensor) -> torch.Tensor:
        return 2 * (p - self.position_low) / (self.position_high - self.position_low) - 1

    def _denormalize_positions(self, x: torch.Tensor) -> torch.Tensor:
        return self.position_low + (x + 1) * (self.position_high - self.position_low) / 2

    # ------------------------------------------------------------------ runtime
    @property
    def device(self) -> torch.device:
        return next(self.network.parameters()).device

    def bf16_enabled(self) -> bool:
        if self.precision == "bf16":
            return True
        if self.precision == "fp32":
            return False
        return use_bf16(self.device)

    def autocast(self) -> contextlib.AbstractContextManager:
        """bf16 autocast where `precision` allows it, else a no-op."""
        if self.bf16_enabled():
            return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def inference_network(self) -> DirigentNetwork:
        """The network for sampling: with bf16, a cached copy whose weights are already bf16 (autocast
        would re-cast every weight on every call, ~7 ms of a 23 ms CPU forward); rebuilt when a parameter's
        version changes (load_state_dict, plain optimizers) and after every `train()`/`eval()` switch, since
        fused optimizers update weights in place without bumping versions."""
        if not self.bf16_enabled():
            return self.network
        params = list(self.network.parameters())
        key = (self.device, tuple(p._version for p in params), tuple(p.data_ptr() for p in params))
        if self._bf16_cache is None or self._bf16_cache[0] != key:
            net = copy.deepcopy(self.network).requires_grad_(False).eval()
            net.to(torch.bfloat16)
            net.head.float()  # the output layer stays float32 (see DirigentNetwork.denoise)
            self._bf16_cache = (key, net)
        return self._bf16_cache[1]

    def train(self, mode: bool = True) -> DirigentPolicy:
        self._bf16_cache = None  # weights may change while training (see inference_network)
        return super().train(mode)

    def condition_image(self, batch: dict[str, Any]) -> torch.Tensor:
        """The model's condition [B, 3, S, S] float32 on the policy's device, from a batch dict."""
        s, device = self.cfg.image_size, self.device
        if self.cfg.condition == "rgb":
            img = self._image(batch, "image")
            past = batch.get("past_images")
            if self.cfg.past_frames > 0 and past is not None:
                past = torch.as_tensor(past).to(device)
                past = past.float() / 255.0 if past.dtype == torch.uint8 else past.float()
                if past.shape[-1] != img.shape[-1]:
                    b, k = past.shape[:2]
                    past = self._resize(past.flatten(0, 1)).reshape(b, k, 3, s, s)
            return overlay_past_frames(img, past, self.cfg.past_frames, self.cfg.past_opacity)
        if "keypoint_image" in batch:
            return self._image(batch, "keypoint_image")
        key = next((k for k in KEYPOINT_KEYS if k in batch), None)
        if key is None:
            raise KeyError(
                f"condition {self.cfg.condition!r} needs 'keypoint_image' or "
                f"'observation.human_keypoints' in the batch; it has {sorted(batch)}"
            )
        depths = None
        if self.cfg.condition == "pose3d" and DETECTED_3D_KEY in batch and key == DETECTED_KEY:
            world = torch.as_tensor(batch[DETECTED_3D_KEY]).float().reshape(-1, 17, 3)
            depths = DETECTED_DEPTH_OFFSET_M + world[..., 2]
        elif self.cfg.condition == "pose3d":
            depth_key = next((k for k in DEPTH_KEYS if k in batch), None)
            if depth_key is None:
                raise KeyError(
                    "condition 'pose3d' needs each keypoint's depth, 'observation.human_keypoints_depth' "
                    f"([B, 17] metres), in the batch; it has {sorted(batch)}"
                )
            depths = batch[depth_key]
        kp_img = draw_keypoint_batch(batch[key], s, self.cfg.condition, self.cfg.keypoint_radius, depths)
        return kp_img.to(device)

    def _resize(self, img: torch.Tensor) -> torch.Tensor:
        s = self.cfg.image_size
        return F.interpolate(img, size=(s, s), mode="bilinear", align_corners=False, antialias=True)

    def _image(self, batch: dict[str, Any], key: str) -> torch.Tensor:
        if key not in batch:
            raise KeyError(f"the batch has no {key!r} (keys: {sorted(batch)})")
        img = torch.as_tensor(batch[key]).to(self.device)
        if img.ndim != 4 or img.shape[1] != 3:
            raise ValueError(f"batch[{key!r}] must be [B, 3, H, W], got {list(img.shape)}")
        img = img.float() / 255.0 if img.dtype == torch.uint8 else img.float()
        if img.shape[-2:] != (self.cfg.image_size, self.cfg.image_size):
            img = self._resize(img)
        return img

    def _fk(self, q: torch.Tensor) -> Any:
        with torch.autocast(device_type=q.device.type, enabled=False):
            return self.robot.forward_kinematics(q.float())

    def target_vector(self, q: torch.Tensor) -> tuple[torch.Tensor, Any]:
        """Diffusion target x0 [B, D] (normalised actions [+ normalised Cartesian]) and the target FK."""
        with torch.no_grad():
            fk = self._fk(q)
            x0 = self.normalize_actions(q).clamp(-1.0, 1.0)
            if self.cfg.cartesian_in_diffusion:
                pos = self._normalize_positions(fk.position.float()).clamp(-1.0, 1.0)
                x0 = torch.cat([x0, pos.flatten(1), fk.quaternion.float().flatten(1)], dim=1)
        return x0, fk

    # ------------------------------------------------------------------ training
    def compute_loss(
        self, batch: dict[str, Any], generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss of a batch ("image" [B,3,S,S] in [0,1], "action" [B,n] radians); see the module docstring."""
        device, n, cfg = self.device, self.n_actions, self.cfg
        q = torch.as_tensor(batch["action"]).to(device=device, dtype=torch.float32)
        if q.ndim != 2 or q.shape[1] != n:
            raise ValueError(f"batch['action'] must be [B, {n}], got {list(q.shape)}")
        cond = self.condition_image(batch)
        x0, fk_target = self.target_vector(q)
        b = q.shape[0]
        t = self.diffusion.sample_timesteps(b, device, generator)
        gen_device = generator.device if generator is not None else device
        noise = torch.randn(x0.shape, generator=generator, device=gen_device).to(device)
        x_t = self.diffusion.add_noise(x0, noise, t)
        with self.autocast():  # the condition features also feed the auxiliary depth head
            feats = self.network.encode_condition(cond)
            pred, keypoints = self.network.denoise_with_keypoints(x_t, t, feats)
        pred = pred.float()
        joint_mse = F.mse_loss(pred[:, :n], x0[:, :n])
        fk_pred = self._fk(self.denormalize_actions(pred[:, :n]))
        cartesian_mse = F.mse_loss(fk_pred.position, fk_target.position.float())
        loss = cfg.w_joint * joint_mse + cfg.w_cartesian * cartesian_mse
        info = {"joint_mse": float(joint_mse.detach()), "cartesian_mse": float(cartesian_mse.detach())}
        if cfg.cartesian_in_diffusion:
            direct = pred[:, n:]
            direct_mse = F.mse_loss(direct, x0[:, n:])
            loss = loss + cfg.w_direct_cartesian * direct_mse
            info["direct_cartesian_mse"] = float(direct_mse.detach())
            if cfg.cartesian_consistency:
                direct_pos = self._denormalize_positions(
                    direct[:, : 3 * self.n_arms].reshape(b, self.n_arms, 3)
                )
                consistency = F.mse_loss(direct_pos, fk_pred.position)
                loss = loss + cfg.w_consistency * consistency
                info["consistency_mse"] = float(consistency.detach())
        if cfg.aux_depth > 0:
            aux_mse = F.mse_loss(self.network.predict_aux_depth(feats), self.aux_depth_target(batch))
            loss = loss + cfg.aux_depth * aux_mse
            info["aux_depth_mse"] = float(aux_mse.detach())
        if cfg.aux_keypoints > 0 and keypoints is not None:
            target, seen = self.aux_keypoint_target(batch)
            err = ((keypoints[:, : len(ARM_POINTS)].float() - target) ** 2).sum(-1)  # [B, 6]
            kp_mse = (err * seen).sum() / (2 * seen.sum()).clamp(min=1.0)
            loss = loss + cfg.aux_keypoints * kp_mse
            info["aux_keypoints_mse"] = float(kp_mse.detach())
        info["loss"] = float(loss.detach())
        return loss, info

    def aux_keypoint_target(self, batch: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        """[B, 6, 2] image positions in [-1, 1] of the shoulders, elbows and wrists (COCO17_ARMS order) and
        [B, 6] 1 where the keypoint is in view (detected: scored >= AUX_MIN_SCORE), from `cfg.keypoints`."""
        key = DETECTED_KEY if self.cfg.keypoints == "detected" else KEYPOINTS_KEY
        if key not in batch:
            raise ValueError(
                f"aux_keypoints needs the dataset column {key!r} (the simulator writes {KEYPOINTS_KEY!r}; "
                f"`dirigent data detect-poses` writes {DETECTED_KEY!r}); the batch has {sorted(batch)}; "
                "train with --model.aux-keypoints 0 on data without it"
            )
        kp = torch.as_tensor(batch[key]).to(self.device, torch.float32)
        kp = kp.reshape(kp.shape[0], 17, 3)[:, list(ARM_POINTS)]
        seen = kp[..., 2] >= AUX_MIN_SCORE  # the simulator's visibility is 0 or 1
        return 2.0 * kp[..., :2] - 1.0, seen.float()

    def aux_depth_target(self, batch: dict[str, Any]) -> torch.Tensor:
        """[B, 4]: depth of the left / right elbow and wrist minus the shoulders' mean depth, in units of
        AUX_DEPTH_SCALE_M (towards the camera is negative), from the keypoints that `cfg.keypoints` names."""
        key = DETECTED_3D_KEY if self.cfg.keypoints == "detected" else KEYPOINTS_DEPTH_KEY
        if key not in batch:
            raise ValueError(
                f"aux_depth needs the dataset column {key!r} (the simulator writes "
                f"{KEYPOINTS_DEPTH_KEY!r}; `dirigent data detect-poses` writes {DETECTED_3D_KEY!r}); "
                f"the batch has {sorted(batch)}; train with --model.aux-depth 0 on data without it"
            )
        d = torch.as_tensor(batch[key]).to(self.device, torch.float32)
        d = d.reshape(d.shape[0], 17, 3)[..., 2] if key == DETECTED_3D_KEY else d.reshape(d.shape[0], 17)
        return (
            d[:, list(AUX_DEPTH_POINTS)] - d[:, list(SHOULDERS)].mean(1, keepdim=True)
        ) / AUX_DEPTH_SCALE_M

    def forward(self, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """Same as `compute_loss` (so wrappers such as DDP / accelerate can call the module)."""
        return self.compute_loss(batch)

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def predict_vector(
        self,
        batch: dict[str, Any],
        steps: int | None = None,
        generator: torch.Generator | None = None,
        eta: float | None = None,
        noise: torch.Tensor | None = None,
        samples: int = 1,
        features: list[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The sampled diffusion vector x0 [B * samples, D] in [-1, 1] (normalised actions [+ Cartesian]);
        `noise` [B * samples, D] replaces the starting noise drawn from `generator`. With `samples` > 1 each
        frame's condition features are computed once and shared by its `samples` rows (frame-major). Pass a
        list as `features` to receive the condition features [c1, c2, c3] of the B frames."""
        cond = self.condition_image(batch)
        net = self.inference_network()
        with self.autocast():
            feats = net.encode_condition(cond)
        if features is not None:
            features[:] = feats
        if samples > 1:
            feats = [f.repeat_interleave(samples, dim=0) for f in feats]

        def denoise(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            with self.autocast():
                return net.denoise(x, t, feats).float()

        steps = self.cfg.inference_steps if steps is None else int(steps)
        shape = (cond.shape[0] * samples, self.n_actions + self.cartesian_dim)
        return self.diffusion.sample(
            denoise, shape, steps=steps, eta=eta, generator=generator, device=self.device, noise=noise
        )

    @torch.no_grad()
    def predict(
        self,
        batch: dict[str, Any],
        steps: int | None = None,
        generator: torch.Generator | None = None,
        eta: float | None = None,
        noise: torch.Tensor | None = None,
        samples: int = 1,
        features: list[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Actions [B * samples, n] in radians (hand motors in motor units), inside the robot's limits."""
        x0 = self.predict_vector(
            batch, steps=steps, generator=generator, eta=eta, noise=noise, samples=samples, features=features
        )
        q = self.denormalize_actions(x0[:, : self.n_actions].clamp(-1.0, 1.0))
        return self.clamp_actions(q)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_config(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "model": to_dict(self.cfg),
            "robot": {"name": self.robot.name, "action_names": self.action_names},
            "normalization": self.normalization,
            "scheduler": dict(self.diffusion.config),
        }

    def save_pretrained(self, directory: str | Path) -> Path:
        """Write model.safetensors then config.json (each atomically) into `directory`; returns it."""
        return save_checkpoint(directory, self.network, self.checkpoint_config(), robot=self.robot)

    @classmethod
    def from_pretrained(
        cls,
        directory: str | Path,
        robot: Any = None,
        device: torch.device | str | None = None,
        precision: str | None = None,
    ) -> DirigentPolicy:
        """Load a `save_pretrained` folder. `robot` defaults to the checkpoint's own (its copy in robot/, else
        the built-in robot it names); a robot whose name or action names differ is refused, as are unknown
        config fields, a changed robot copy and truncated/corrupt weights."""
        config_path, meta = read_meta(directory, (FORMAT,))
        model = upgrade_model_dict(meta["model"]) if isinstance(meta["model"], dict) else meta["model"]
        cfg = from_dict(DirigentConfig, model, source=f"{config_path} model")
        if precision is not None:
            cfg = dataclasses.replace(cfg, precision=precision)
        robot = check_robot(config_path, meta["robot"], robot)
        policy = cls(cfg, robot, normalization=meta["normalization"], scheduler=meta.get("scheduler"))
        load_weights(directory, meta, policy.network)
        if device is not None:
            policy.to(device)
        return policy.eval()


register_format(FORMAT, DirigentPolicy)
