"""`DirigentConfig`: every switch of the DIRIGENt network, its diffusion and its loss, with presets.

Presets (`DirigentConfig.preset(name)`):

- ``paper``: the paper's configuration (widths 64/128/128, multi-head attention in the encoding blocks at
  32x32 and 16x16, U-Net up blocks, 1-step inference; 7.89 M parameters).
- ``fast``: the same network without the 32x32 self-attention.
- ``predecessor``: the block internals of the perspective-taking code the paper builds on (full 1024-token
  attention at 32x32, attention after the first up block, its heavier up blocks; 8.10 M parameters), about
  half as fast on CPU (see the benchmark).
- ``cpu``: for CPUs without AMX: the noisy vector enters by FiLM instead of its own contracting path,
  widths 32/64/128, bottleneck 256, no 32x32 attention (see `network.py`; FLOPs and speed in the README).
- ``small``: ``cpu`` at half the widths (16/32/64, bottleneck 128): 3x the ``cpu`` preset's training samples
  per second on the slowest 2-core CPUs (the study's `--study-preset cpu`).
- ``small128``: ``small`` reading 128 x 128 frames through a 2 x 2 space-to-depth fold (feature maps stay
  64 x 64): twice the pixels per centimetre of the depth cue at almost the same cost.
- ``small-spatial``: ``small`` with the spatial-softmax read-out (``head="spatial"``) instead of the linear
  layer over every pixel of the 64 x 64 features.
- ``tiny``: widths 8/16/16 on 32x32 images, for tests and smoke runs.

The ablations of the paper map to fields: ``condition`` (pose 2D / 3D), ``past_frames`` (overlaid past
frames), ``noisy_input=False`` (no noisy input in training), ``w_joint`` / ``w_cartesian`` (loss ablations),
``cartesian_in_diffusion`` (direct Cartesian generation), ``cartesian_consistency``, ``inference_steps=50``
(iterative denoising).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

ConditionKind = Literal["rgb", "pose2d", "pose3d"]
Precision = Literal["auto", "bf16", "fp32"]


@dataclass
class DirigentConfig:
    image_size: int = 64
    """Side of the square condition image (and of the lifted action map), pixels."""
    space_to_depth: int = 1
    """Fold each f x f block of the condition image into channels (PixelUnshuffle) before the contracting
    path: the network reads image_size pixels with feature maps of image_size / f (the ``small128`` preset:
    128 px read at the cost of 64, for the depth cue that 64 px blurs)."""
    widths: tuple[int, int, int] = (64, 128, 128)
    """Channels of the contracting paths at full, 1/2 and 1/4 resolution (the paper: 64, 128, 128)."""
    bottleneck_width: int = 512
    """Channels inside the bottleneck double convolutions (16x16 in the paper configuration)."""
    head_channels: int = 6
    """Channels of the 1x1 convolution before the linear head to the action vector."""
    head: Literal["linear", "spatial"] = "linear"
    """Read-out of the full-resolution features: linear = Conv1x1(head_channels) + one Linear over every
    pixel (the paper); spatial = a spatial softmax giving the expected image coordinates of
    ``spatial_keypoints`` learned feature maps, then an MLP with the noise-level embedding (Levine et al.
    2016; Diffusion Policy's image encoder): a read-out of where things are, not of which pixels."""
    head_dropout: float = 0.0
    """Training only: dropout on the read-out's input features (the 6 x 64 x 64 values of the linear head,
    which can memorise the training people pixel by pixel); 0 = off (the paper)."""
    spatial_keypoints: int = 32
    """Learned keypoints of the spatial-softmax read-out (head = spatial)."""
    aux_keypoints: float = 0.0
    """Training only (head = spatial): weight of an auxiliary loss pulling the read-out's first six
    keypoints to the person's shoulders, elbows and wrists in the image (MSE in [-1, 1] image units; the
    keypoints that ``keypoints`` names); 0 = off. Inference needs no keypoints."""
    attention_heads: int = 4
    """Heads of every multi-head self-attention block."""
    attention_32: bool = True
    """Self-attention at half resolution (32x32 in the paper configuration); the CPU hot spot."""
    attention_16: bool = True
    """Self-attention at quarter resolution (16x16)."""
    attention_32_kv_pool: int = 4
    """Average-pool the keys and values of the half-resolution attention by this factor (spatial-reduction
    attention as in PVT, whose second stage uses 4: at 32x32, 1024 queries attend to 8x8 pooled tokens);
    1 = full attention."""
    decoder_attention: bool = False
    """Self-attention after the first up block, as in the predecessor code (the paper puts attention only in
    the contracting paths)."""
    up_block: Literal["unet", "predecessor"] = "unet"
    """Up block after upsample + concat: unet = one DoubleConv(in -> out), as in the U-Net; predecessor =
    residual DoubleConv(in) + DoubleConv(in -> out, mid in/2), 2-5x the compute at full resolution."""
    time_embedding_dim: int = 256
    """Size of the sinusoidal noise-level embedding."""
    legacy_time_embedding: bool = False
    """Reproduce the predecessor code's embedding bug (frequencies 10000^-k, k = 0, 2, ..), for ablation."""
    noisy_path: Literal["conv", "film"] = "conv"
    """How the noisy action vector enters: conv = its own contracting path on the vector lifted to 3xSxS
    (the paper), film = an MLP embedding that modulates the fusion (FiLM; the cpu preset)."""
    lift: Literal["linear", "repeat"] = "linear"
    """How the noisy action vector becomes a 3xSxS map: a learned linear layer or repeat-and-zero-pad."""
    condition: ConditionKind = "rgb"
    """Condition image: the RGB frame, or an image drawn from COCO-17 keypoints (2D, or coloured by depth)."""
    keypoints: Literal["exact", "detected"] = "exact"
    """Which keypoints the pose conditions draw and the auxiliary depth loss reads: the simulator's exact
    ones, or a real detector's (`dirigent data detect-poses`: BlazePose)."""
    aux_depth: float = 0.0
    """Training only: weight of an auxiliary loss in which a linear head on the condition path's 1/4
    features predicts how far the person's elbows and wrists are in front of their shoulders (the
    keypoints' depths, see ``keypoints``); 0 = off (the paper). Inference never uses the head."""
    past_frames: int = 0
    """Number of past frames blended into the condition image (the paper's 'time' ablation uses 10)."""
    past_opacity: float = 0.5
    """Opacity of the past frames' mean laid over the current frame."""
    keypoint_radius: float = 1.5
    """Radius of a drawn keypoint for pose conditions, in model pixels (limbs are half as thick)."""
    noisy_input: bool = True
    """Train on noisy copies of the target (diffusion); False always trains at the highest noise level."""
    top_noise_fraction: float = 0.0
    """Training only: this fraction of samples is drawn at the highest noise level (the one one-step
    inference starts from), the rest uniformly (0: uniform, as in the paper)."""
    cartesian_in_diffusion: bool = False
    """Add each arm's end-effector position + quaternion (7 values) to the diffused vector (direct
    Cartesian generation)."""
    cartesian_consistency: bool = False
    """Add a loss between the directly generated end-effector positions and FK of the predicted joints."""
    w_joint: float = 1.0
    """Weight of the joint MSE (normalised action units)."""
    w_cartesian: float = 1.0
    """Weight of the end-effector position MSE from forward kinematics (metres squared)."""
    w_direct_cartesian: float = 1.0
    """Weight of the MSE of the directly generated Cartesian values (normalised units; direct Cartesian
    generation only)."""
    w_consistency: float = 1.0
    """Weight of the consistency MSE (metres squared; needs cartesian_consistency)."""
    num_train_timesteps: int = 1000
    """Noise levels of the diffusion."""
    beta_schedule: str = "squaredcos_cap_v2"
    """diffusers beta schedule (the cosine schedule of Nichol and Dhariwal)."""
    inference_steps: int = 1
    """Default denoising steps at inference: 1 (the paper: x0 straight from pure noise) or e.g. 50 (DDIM)."""
    ddim_eta: float = 0.0
    """DDIM eta for iterative sampling (0 = deterministic)."""
    channels_last: bool = True
    """Run convolutions in channels_last memory format (faster with oneDNN and on GPUs)."""
    precision: Precision = "auto"
    """auto: bf16 autocast on GPUs and on CPUs with AMX-BF16 or AVX-512 BF16, fp32 elsewhere; or force bf16 /
    fp32."""

    def __post_init__(self) -> None:
        self.widths = tuple(int(w) for w in self.widths)  # type: ignore[assignment]
        errors = []
        if len(self.widths) != 3 or min(self.widths) < 1:
            errors.append(f"widths must be 3 positive ints, got {self.widths}")
        if self.image_size < 8 or self.image_size % 4:
            errors.append(f"image_size must be a multiple of 4 and >= 8, got {self.image_size}")
        if self.space_to_depth < 1 or self.image_size % (4 * self.space_to_depth):
            errors.append(
                f"space_to_depth must be >= 1 with image_size a multiple of 4 x space_to_depth, got "
                f"{self.space_to_depth} for image_size {self.image_size}"
            )
        if (self.attention_32 or self.attention_16) and any(w % self.attention_heads for w in self.widths):
            errors.append(f"widths {self.widths} must be divisible by attention_heads={self.attention_heads}")
        if self.condition != "rgb" and self.past_frames:
            errors.append("past_frames needs condition='rgb' (past frames are RGB images)")
        if self.time_embedding_dim % 2:
            errors.append(f"time_embedding_dim must be even, got {self.time_embedding_dim}")
        if self.condition not in ("rgb", "pose2d", "pose3d"):
            errors.append(f"condition must be rgb, pose2d or pose3d, got {self.condition!r}")
        if self.noisy_path not in ("conv", "film"):
            errors.append(f"noisy_path must be conv or film, got {self.noisy_path!r}")
        if self.lift not in ("linear", "repeat"):
            errors.append(f"lift must be linear or repeat, got {self.lift!r}")
        if self.up_block not in ("unet", "predecessor"):
            errors.append(f"up_block must be unet or predecessor, got {self.up_block!r}")
        if self.attention_32_kv_pool < 1:
            errors.append(f"attention_32_kv_pool must be >= 1, got {self.attention_32_kv_pool}")
        if self.precision not in ("auto", "bf16", "fp32"):
            errors.append(f"precision must be auto, bf16 or fp32, got {self.precision!r}")
        if not 0.0 <= self.top_noise_fraction <= 1.0:
            errors.append(f"top_noise_fraction must be in [0, 1], got {self.top_noise_fraction}")
        if self.past_frames < 0 or not 0.0 <= self.past_opacity <= 1.0:
            errors.append("past_frames must be >= 0 and past_opacity in [0, 1]")
        if self.cartesian_consistency and not self.cartesian_in_diffusion:
            errors.append("cartesian_consistency needs cartesian_in_diffusion=True")
        if self.inference_steps < 1 or self.inference_steps > self.num_train_timesteps:
            errors.append(f"inference_steps must be in 1..{self.num_train_timesteps}")
        if not 0.0 <= self.head_dropout < 1.0:
            errors.append(f"head_dropout must be in [0, 1), got {self.head_dropout}")
        if self.head not in ("linear", "spatial") or self.spatial_keypoints < 1:
            errors.append(f"head must be linear or spatial with spatial_keypoints >= 1, got {self.head!r}")
        if self.aux_keypoints > 0 and (self.head != "spatial" or self.spatial_keypoints < 6):
            errors.append("aux_keypoints needs head='spatial' with spatial_keypoints >= 6")
        if self.keypoints not in ("exact", "detected"):
            errors.append(f"keypoints must be exact or detected, got {self.keypoints!r}")
        weights = (self.w_joint, self.w_cartesian, self.w_direct_cartesian, self.w_consistency)
        if min(*weights, self.aux_depth, self.aux_keypoints) < 0:
            errors.append("loss weights must be >= 0")
        if errors:
            raise ValueError("DirigentConfig: " + "; ".join(errors))

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> DirigentConfig:
        """A named preset (`paper`, `fast`, `tiny`) with optional field overrides."""
        if name not in PRESETS:
            raise ValueError(f"unknown model preset {name!r}; choose one of {sorted(PRESETS)}")
        return dataclasses.replace(cls(**PRESETS[name]), **overrides)


PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "fast": {"attention_32": False},
    "predecessor": {
        "bottleneck_width": 384,
        "attention_32_kv_pool": 1,
        "decoder_attention": True,
        "up_block": "predecessor",
    },
    "cpu": {
        "noisy_path": "film",
        "widths": (32, 64, 128),
        "bottleneck_width": 256,
        "attention_32": False,
    },
    "small": {
        "noisy_path": "film",
        "widths": (16, 32, 64),
        "bottleneck_width": 128,
        "attention_32": False,
    },
    "small128": {
        "noisy_path": "film",
        "widths": (16, 32, 64),
        "bottleneck_width": 128,
        "attention_32": False,
        "image_size": 128,
        "space_to_depth": 2,
    },
    "small-spatial": {
        "noisy_path": "film",
        "widths": (16, 32, 64),
        "bottleneck_width": 128,
        "attention_32": False,
        "head": "spatial",
    },
    "tiny": {
        "image_size": 32,
        "widths": (8, 16, 16),
        "bottleneck_width": 16,
        "head_channels": 2,
        "time_embedding_dim": 32,
    },
}


def upgrade_model_dict(data: dict[str, Any]) -> dict[str, Any]:
    """A saved model config with the fields that configs written before they existed (dirigent 0.1
    checkpoints and runs) left out, filled in with the values those versions used."""
    legacy = {
        "attention_32_kv_pool": 1,
        "decoder_attention": bool(data.get("attention_32", True)),
        "up_block": "predecessor",
    }
    return {**legacy, **data} if "up_block" not in data else dict(data)
