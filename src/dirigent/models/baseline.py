"""HoRoPose-style baseline: a CNN joint regressor with an FK keypoint loss (no diffusion).

The paper compares DIRIGENt with HoRoPose (Ban et al., ECCV 2024), trained from scratch. This is the
simplified version of research/model-reference.md section 2.5, with the camera-pose parts dropped (our
targets are robot-frame joint values, so FK runs in the robot's base frame):

- Backbone: a ResNet (18/34/50 layout, BatchNorm, random init: no pretrained weights are downloaded) on the
  RGB frame, global average pooling.
- Head (HoRoPose's JointNet): iterative residual regression, `iterations` times
  q <- q + MLP(concat(feature, q)) with MLP = Linear(F + n, 1024), Dropout(0.5), Linear(1024, 1024),
  Dropout(0.5), Linear(1024, n) (no nonlinearity, shared over iterations, last layer xavier gain 0.01),
  starting from the middle of the joint ranges, or (`init="mean"`, HoRoPose) from the training frames' mean
  pose, which travels with the checkpoint. q is in normalised units ([-1, 1] over each joint's limits).
  Preset `horopose`: ResNet-50 at 256 px from the mean pose (with `--recipe horopose`: gradient clip 5,
  augmentation, cosine LR decay), the closest to HoRoPose; `paper` stays the lighter ResNet-18 at 128 px.
- Loss: w_joint * MSE(normalised joints) + w_keypoint * mean distance (metres) between the FK keypoints of the
  predicted and target joints (the robot's `fk.keypoints`, link origins along both arms); HoRoPose's 1 : 10.

`BaselinePolicy` has the `DirigentPolicy` interface (compute_loss, predict, save_pretrained, from_pretrained;
`steps` and `generator` are accepted and ignored), and its info also reports `cartesian_mse` (end-effector
positions, m^2) so both are compared on the same numbers.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from dirigent.models.checkpoint import check_robot, load_weights, read_meta, register_format, save_checkpoint
from dirigent.utils.config import from_dict, to_dict
from dirigent.utils.device import use_bf16

BASELINE_FORMAT = "dirigent-baseline"


@dataclass
class BaselineConfig:
    image_size: int = 128
    """Side of the square input image (HoRoPose uses 256x256 crops; 128 keeps CPU training affordable)."""
    backbone: Literal["resnet18", "resnet34", "resnet50"] = "resnet18"
    """ResNet layout of the backbone."""
    base_width: int = 64
    """Channels of the first ResNet stage (64 in the standard ResNets)."""
    hidden: int = 1024
    """Width of the iterative regression MLP."""
    iterations: int = 4
    """Residual regression iterations."""
    dropout: float = 0.5
    """Dropout between the regression MLP's layers."""
    w_joint: float = 1.0
    """Weight of the joint MSE (normalised units)."""
    w_keypoint: float = 10.0
    """Weight of the mean FK keypoint distance (metres)."""
    channels_last: bool = True
    """channels_last memory format for the backbone."""
    precision: Literal["auto", "bf16", "fp32"] = "auto"
    """auto: bf16 autocast on GPUs and on CPUs with AMX-BF16 or AVX-512 BF16, fp32 elsewhere; or force bf16 /
    fp32."""
    init: Literal["middle", "mean"] = "middle"
    """Where the iterative refinement starts: the middle of the joint ranges, or the training frames' mean
    pose (HoRoPose)."""
    condition: Literal["rgb"] = "rgb"
    """The baseline sees RGB frames only."""
    past_frames: int = 0
    """Kept at 0 (no past frames); present so data loading treats both models alike."""

    def __post_init__(self) -> None:
        if self.backbone not in _LAYOUTS:
            raise ValueError(
                f"BaselineConfig: backbone must be one of {sorted(_LAYOUTS)}, got {self.backbone!r}"
            )
        if self.image_size < 32 or self.base_width < 1 or self.iterations < 1:
            raise ValueError("BaselineConfig: image_size >= 32, base_width >= 1 and iterations >= 1 required")
        if self.condition != "rgb" or self.past_frames != 0:
            raise ValueError("BaselineConfig: the baseline supports condition='rgb' with past_frames=0 only")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> BaselineConfig:
        presets = {
            "paper": {},
            "horopose": {"backbone": "resnet50", "image_size": 256, "init": "mean"},
            "tiny": {"image_size": 32, "base_width": 8, "hidden": 32},
        }
        if name not in presets:
            raise ValueError(f"unknown baseline preset {name!r}; choose one of {sorted(presets)}")
        return dataclasses.replace(cls(**presets[name]), **overrides)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, width: int, stride: int):
        super().__init__()
        cout = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(cin, width, 3, stride, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, cout, 3, 1, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = _shortcut(cin, cout, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + self.skip(x))


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, width: int, stride: int):
        super().__init__()
        cout = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(cin, width, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 3, stride, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = _shortcut(cin, cout, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + self.skip(x))


def _shortcut(cin: int, cout: int, stride: int) -> nn.Module:
    if stride == 1 and cin == cout:
        return nn.Identity()
    return nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))


_LAYOUTS: dict[str, tuple[type, tuple[int, int, int, int]]] = {
    "resnet18": (BasicBlock, (2, 2, 2, 2)),
    "resnet34": (BasicBlock, (3, 4, 6, 3)),
    "resnet50": (Bottleneck, (3, 4, 6, 3)),
}


class ResNetBackbone(nn.Module):
    """torchvision's ResNet layout (conv7x7/2, max-pool, 4 stages), globally average-pooled to [B, F]."""

    def __init__(self, backbone: str, base: int):
        super().__init__()
        block, counts = _LAYOUTS[backbone]
        self.stem = nn.Sequential(
            nn.Conv2d(3, base, 7, 2, 3, bias=False),
            nn.BatchNorm2d(base),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        layers, cin = [], base
        for i, n in enumerate(counts):
            width = base * 2**i
            for j in range(n):
                layers.append(block(cin, width, 2 if (j == 0 and i > 0) else 1))
                cin = width * block.expansion
        self.stages = nn.Sequential(*layers)
        self.features = cin
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.stages(self.stem(x)).mean(dim=(2, 3))


class BaselineNetwork(nn.Module):
    def __init__(self, cfg: BaselineConfig, n_actions: int):
        super().__init__()
        self.cfg = cfg
        self.backbone = ResNetBackbone(cfg.backbone, cfg.base_width)
        f = self.backbone.features
        last = nn.Linear(cfg.hidden, n_actions)
        nn.init.xavier_uniform_(last.weight, gain=0.01)
        nn.init.zeros_(last.bias)
        self.regressor = nn.Sequential(
            nn.Linear(f + n_actions, cfg.hidden),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.hidden),
            nn.Dropout(cfg.dropout),
            last,
        )
        self.n_actions = n_actions
        # the refinement's start (normalised); not a weight: it travels in the checkpoint's config
        self.register_buffer("q_init", torch.zeros(n_actions), persistent=False)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Image [B, 3, S, S] in [0, 1] -> normalised joints [B, n] (0 = the middle of each range)."""
        if self.cfg.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        feat = self.backbone(image).float()
        q = self.q_init.float().expand(feat.shape[0], self.n_actions)
        with torch.autocast(device_type=feat.device.type, enabled=False):
            for _ in range(self.cfg.iterations):
                q = q + self.regressor(torch.cat([feat, q], dim=1))
        return q


class BaselinePolicy(nn.Module):
    """HoRoPose-style regressor with the `DirigentPolicy` interface (see the module docstring)."""

    def __init__(self, cfg: BaselineConfig, robot: Any, normalization: dict[str, Any] | None = None):
        super().__init__()
        self.cfg = cfg
        self.robot = robot
        self.action_names = list(robot.action_names)
        self.n_actions = len(self.action_names)
        self.network = BaselineNetwork(cfg, self.n_actions)
        if cfg.channels_last:
            self.network.to(memory_format=torch.channels_last)
        low, high = robot.limits
        self.normalization = normalization or {
            "action_low": [float(v) for v in low],
            "action_high": [float(v) for v in high],
        }
        self.register_buffer("action_low", torch.tensor(self.normalization["action_low"]), persistent=False)
        self.register_buffer("action_high", torch.tensor(self.normalization["action_high"]), persistent=False)
        if self.action_low.shape != (self.n_actions,):
            raise ValueError(f"normalization limits must have {self.n_actions} values")
        if "init_q" in self.normalization:
            self.set_init(torch.tensor(self.normalization["init_q"], dtype=torch.float32))
        self.precision: str = cfg.precision

    def set_init(self, q_norm: torch.Tensor) -> None:
        """Start the refinement at q_norm [n] (normalised; e.g. the training frames' mean pose)."""
        if q_norm.shape != (self.n_actions,):
            raise ValueError(f"init pose must have {self.n_actions} values, got {list(q_norm.shape)}")
        self.network.q_init.copy_(q_norm.to(self.network.q_init.device))
        self.normalization = {**self.normalization, "init_q": [float(v) for v in q_norm]}

    @property
    def device(self) -> torch.device:
        return next(self.network.parameters()).device

    def bf16_enabled(self) -> bool:
        return self.precision == "bf16" or (self.precision == "auto" and use_bf16(self.device))

    def autocast(self) -> contextlib.AbstractContextManager:
        if self.bf16_enabled():
            return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def normalize_actions(self, q: torch.Tensor) -> torch.Tensor:
        return 2 * (q - self.action_low) / (self.action_high - self.action_low) - 1

    def denormalize_actions(self, x: torch.Tensor) -> torch.Tensor:
        return self.action_low + (x + 1) * (self.action_high - self.action_low) / 2

    def _image(self, batch: dict[str, Any]) -> torch.Tensor:
        if "image" not in batch:
            raise KeyError(f"the batch has no 'image' (keys: {sorted(batch)})")
        img = torch.as_tensor(batch["image"]).to(self.device)
        if img.ndim != 4 or img.shape[1] != 3:
            raise ValueError(f"batch['image'] must be [B, 3, H, W], got {list(img.shape)}")
        img = img.float() / 255.0 if img.dtype == torch.uint8 else img.float()
        s = self.cfg.image_size
        if img.shape[-2:] != (s, s):
            img = F.interpolate(img, size=(s, s), mode="bilinear", align_corners=False, antialias=True)
        return img

    def _fk(self, q: torch.Tensor) -> Any:
        with torch.autocast(device_type=q.device.type, enabled=False):
            return self.robot.forward_kinematics(q.float())

    def compute_loss(
        self, batch: dict[str, Any], generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """w_joint * joint MSE (normalised) + w_keypoint * mean FK keypoint distance (m)."""
        q = torch.as_tensor(batch["action"]).to(device=self.device, dtype=torch.float32)
        if q.ndim != 2 or q.shape[1] != self.n_actions:
            raise ValueError(f"batch['action'] must be [B, {self.n_actions}], got {list(q.shape)}")
        with self.autocast():
            pred = self.network(self._image(batch)).float()
        target = self.normalize_actions(q).clamp(-1.0, 1.0)
        joint_mse = F.mse_loss(pred, target)
        fk_pred = self._fk(self.denormalize_actions(pred))
        with torch.no_grad():
            fk_true = self._fk(q)
        keypoint_error = (fk_pred.keypoints - fk_true.keypoints).norm(dim=-1).mean()
        cartesian_mse = F.mse_loss(fk_pred.position, fk_true.position)
        loss = self.cfg.w_joint * joint_mse + self.cfg.w_keypoint * keypoint_error
        return loss, {
            "loss": float(loss.detach()),
            "joint_mse": float(joint_mse.detach()),
            "cartesian_mse": float(cartesian_mse.detach()),
            "keypoint_error_m": float(keypoint_error.detach()),
        }

    def forward(self, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        return self.compute_loss(batch)

    @torch.no_grad()
    def predict(
        self,
        batch: dict[str, Any],
        steps: int | None = None,
        generator: torch.Generator | None = None,
        eta: float | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Actions [B, n] in radians, inside the robot's limits (the diffusion arguments are ignored)."""
        with self.autocast():
            pred = self.network(self._image(batch)).float()
        return self.robot.clamp(self.denormalize_actions(pred.clamp(-1.0, 1.0)))

    def save_pretrained(self, directory: str | Path) -> Path:
        meta = {
            "format": BASELINE_FORMAT,
            "model": to_dict(self.cfg),
            "robot": {"name": self.robot.name, "action_names": self.action_names},
            "normalization": self.normalization,
        }
        return save_checkpoint(directory, self.network, meta, robot=self.robot)

    @classmethod
    def from_pretrained(
        cls,
        directory: str | Path,
        robot: Any = None,
        device: torch.device | str | None = None,
        precision: str | None = None,
    ) -> BaselinePolicy:
        config_path, meta = read_meta(directory, (BASELINE_FORMAT,))
        cfg = from_dict(BaselineConfig, meta["model"], source=f"{config_path} model")
        if precision is not None:
            cfg = dataclasses.replace(cfg, precision=precision)
        robot = check_robot(config_path, meta["robot"], robot)
        policy = cls(cfg, robot, normalization=meta["normalization"])
        load_weights(directory, meta, policy.network)
        if device is not None:
            policy.to(device)
        return policy.eval()


register_format(BASELINE_FORMAT, BaselinePolicy)
