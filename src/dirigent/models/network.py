"""The DIRIGENt network: a conditional U-Net mapping (noisy action vector, noise level, condition) to x0.

Wiring (paper section 3.2: "two contracting paths, one expanding path"), for image size S = 64 and widths
(64, 128, 128):

- Path A (noisy input): the diffused vector (normalised actions, optionally + Cartesian values) is lifted to
  3xSxS by ``Linear(D -> 3*S*S)`` (or a parameter-free repeat-and-zero-pad, ``lift="repeat"``) and encoded:
  DoubleConv(3->64) at 64x64, Down(64->128) + multi-head attention at 32x32, Down(128->128) + multi-head
  attention at 16x16 ("encoding blocks that consist of convolutional layers enhanced through multi-head
  attention ... down-sampled from 64 x 64 x 3 to 16 x 16 x 128 through max-pooling"). Its Down blocks receive
  the noise-level embedding.
- Path B (condition): the same encoder layout on the RGB (or pose) image. It does NOT see the noise level,
  so its features are computed once per frame and reused by every denoising step (`encode_condition`).
- Bottleneck: concat(A 16x16, B 16x16) = 256 ch -> DoubleConv(256->512) -> DoubleConv(512->128): path A
  "leads into two double convolutional blocks and then into the first up-sampling block".
- Expanding path: Up(128+128 -> 64) with B's 32x32 features, Up(64+64 -> 64) with B's 64x64 features (path B
  "connected between the self-attention blocks of the contracting path and the up-sampling blocks"), up to
  64 x 64 x 64. Both Up blocks receive the noise-level embedding.
- Head: Conv1x1(64 -> 6), flatten, Linear(6*64*64 -> D) (the linear layer runs in float32).

Blocks: DoubleConv = Conv3x3 (no bias), GroupNorm(1), GELU, Conv3x3, GroupNorm(1), and GELU(x + block(x))
when residual. Down = MaxPool2 + DoubleConv(residual) + DoubleConv, plus SiLU -> Linear(256 -> C) of the
embedding added over H, W. Up = bilinear x2 (align_corners) + concat [skip, x] + DoubleConv(in -> out), as in
the U-Net, + embedding. Self-attention = LayerNorm + 4-head attention (`SelfAttention.attend`) + residual,
then LayerNorm, Linear, GELU, Linear + residual. At 32x32 the keys and values are the 4x4 average-pooled
tokens (PVT's spatial-reduction attention with its second stage's ratio): each of the 1024 positions attends
to the whole image through 8x8 = 64 tokens, 1/16 of the attention cost.

Parameter count of the paper configuration with NICOL's 26 actions: **7,893,152** (the paper: "close to
eight million"; ``fast``, without the 32x32 attention: 7,693,984). The paper leaves the blocks' insides open.
``predecessor`` (8,103,840) takes them from the perspective-taking code instead (research/model-reference.md
section 1): full 1024-token attention at 32x32, attention after the first Up, and Up =
DoubleConv(in, residual) + DoubleConv(in -> out, mid in/2), which at 32x32 and 64x64 costs more than the whole
rest of the network; it runs at about half the speed on CPU (benchmarks/model_speed.py). Path B has no
time-embedding projections, so that it can run once per frame; path A's own skips are not used: the paper
connects only the condition path to the expanding path at several resolutions.

``noisy_path="film"`` (the ``cpu`` preset) replaces path A: an MLP maps [noisy vector, noise-level embedding]
to one 256-d embedding that modulates (FiLM: x * (1 + scale) + shift per channel) the condition's 16x16
features before the bottleneck and both Up blocks. The noisy vector has no spatial structure, so lifting it
to a 64x64 "image" and convolving it spends most of the paper network's FLOPs on nothing an MLP cannot do;
with narrower widths (32, 64, 128) the ``cpu`` preset needs 1.51 GFLOP per forward pass, the paper's 6.43.

``space_to_depth=f`` folds each f x f block of the condition image (and of the lifted map) into channels
before the first DoubleConv (PixelUnshuffle, no information lost): the ``small128`` preset reads 128 x 128
frames with 64 x 64 feature maps, because the depth cue (the arm's foreshortening, the hand's size) moves
only 0.1-0.2 px per cm at 64 px.

``aux_depth > 0`` adds a training-only head, Conv1x1(w2 -> head_channels) + Linear, on the condition's 1/4
features: the depths of the person's elbows and wrists relative to their shoulders, the cue of the robot's
x axis that the image shows least (policy.py computes the loss; inference does not run the head).

``head="spatial"`` (the ``small-spatial`` preset) replaces the linear read-out over all 64 x 64 x 6 values
with a spatial softmax: Conv1x1(w0 -> K) maps, a softmax over each map's pixels with a learned temperature,
and their expected (u, v) coordinates; an MLP maps the 2K coordinates and the noise-level embedding to x0
(Levine et al. 2016, and Diffusion Policy's image encoder). The linear head can tie an output to particular
pixels, which a new body of other proportions does not light up; coordinates are what a model of a pose reads.
With ``aux_keypoints > 0`` (training only) the first six of them are pulled towards the person's shoulders,
elbows and wrists in the image (policy.py), so the read-out starts from where the arms are.

Noise-level embedding: 256-d sinusoidal [sin(t f_i), cos(t f_i)], f_i = 10000^(-i/128), i = 0..127 (for
other sizes d: 10000^(-i/(d/2))). ``legacy_time_embedding=True`` reproduces the predecessor's bug,
f_k = 10000^(-k) for k = 0, 2, .., 254, which leaves the noise level almost invisible.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from dirigent.models.config import DirigentConfig


def timestep_embedding(t: torch.Tensor, dim: int, legacy: bool = False) -> torch.Tensor:
    """Sinusoidal embedding [B, dim] of integer noise levels t [B]."""
    half = dim // 2
    t = t.float().unsqueeze(1)
    if legacy:
        exponent = torch.arange(0, dim, 2, device=t.device, dtype=torch.float32)
        freqs = 1.0 / (10000.0**exponent)
    else:
        freqs = torch.exp(
            -math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half
        )
    args = t * freqs.unsqueeze(0)
    return torch.cat([torch.sin(args), torch.cos(args)], dim=1)


class DoubleConv(nn.Module):
    def __init__(self, cin: int, cout: int, cmid: int | None = None, residual: bool = False):
        super().__init__()
        cmid = cmid or cout
        self.residual = residual and cin == cout
        self.block = nn.Sequential(
            nn.Conv2d(cin, cmid, 3, padding=1, bias=False),
            nn.GroupNorm(1, cmid),
            nn.GELU(),
            nn.Conv2d(cmid, cout, 3, padding=1, bias=False),
            nn.GroupNorm(1, cout),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.gelu(x + self.block(x)) if self.residual else self.block(x)


SMALL_SCORES = 1024 * 256


class SelfAttention(nn.Module):
    """Token self-attention over the H*W positions (no positional encoding, as in the predecessor).

    With ``kv_pool`` > 1 the keys and values are the normalised map average-pooled by that factor (PVT's
    spatial-reduction attention): every position still attends to the whole image, at 1/kv_pool^2 the cost.
    """

    def __init__(self, channels: int, heads: int, kv_pool: int = 1):
        super().__init__()
        self.kv_pool = kv_pool
        self.norm = nn.LayerNorm(channels)
        self.mha = nn.MultiheadAttention(channels, heads, batch_first=True)
        self.ff = nn.Sequential(
            nn.LayerNorm(channels), nn.Linear(channels, channels), nn.GELU(), nn.Linear(channels, channels)
        )

    def attend(self, q_in: torch.Tensor, kv_in: torch.Tensor) -> torch.Tensor:
        """nn.MultiheadAttention's computation with its weights. Fused SDPA, except when training on CPU
        with a small score matrix (at most 1024 x 256 per head), where CPU flash attention's backward is
        slower than plain matmul + softmax (benchmarks/model_speed.py)."""
        mha, c = self.mha, q_in.shape[-1]
        weight, bias = mha.in_proj_weight, mha.in_proj_bias
        if kv_in is q_in:
            q, k, v = F.linear(q_in, weight, bias).chunk(3, dim=-1)
        else:
            q = F.linear(q_in, weight[:c], bias[:c])
            k, v = F.linear(kv_in, weight[c:], bias[c:]).chunk(2, dim=-1)
        heads = mha.num_heads

        def split(t: torch.Tensor) -> torch.Tensor:
            return t.unflatten(-1, (heads, c // heads)).transpose(1, 2)

        q, k, v = split(q), split(k), split(v)
        if q.device.type == "cpu" and torch.is_grad_enabled() and q.shape[-2] * k.shape[-2] <= SMALL_SCORES:
            scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-1, -2)
            out = torch.softmax(scores, dim=-1) @ v
        else:
            out = F.scaled_dot_product_attention(q, k, v)
        return mha.out_proj(out.transpose(1, 2).flatten(2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        tokens = x.flatten(2).transpose(1, 2)
        normed = self.norm(tokens)
        kv = normed
        if self.kv_pool > 1:
            kv_map = normed.transpose(1, 2).reshape(b, c, h, w)
            kv = F.avg_pool2d(kv_map, self.kv_pool, ceil_mode=True).flatten(2).transpose(1, 2)
        tokens = tokens + self.attend(normed, kv)
        tokens = tokens + self.ff(tokens)
        out = tokens.transpose(1, 2).reshape(b, c, h, w)
        if x.is_contiguous(memory_format=torch.channels_last):
            out = out.contiguous(memory_format=torch.channels_last)
        return out


class Down(nn.Module):
    def __init__(self, cin: int, cout: int, emb_dim: int | None):
        super().__init__()
        self.pool = nn.MaxPool2d(2)
        self.conv = nn.Sequential(DoubleConv(cin, cin, residual=True), DoubleConv(cin, cout))
        self.emb = nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, cout)) if emb_dim else None

    def forward(self, x: torch.Tensor, emb: torch.Tensor | None = None) -> torch.Tensor:
        x = self.conv(self.pool(x))
        if self.emb is not None:
            x = x + self.emb(emb)[:, :, None, None].to(x.dtype)
        return x


class FiLM(nn.Module):
    """x * (1 + scale) + shift, per channel, from an embedding (feature-wise linear modulation)."""

    def __init__(self, emb_dim: int, channels: int):
        super().__init__()
        self.proj = nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, 2 * channels))
        nn.init.zeros_(self.proj[1].weight)  # starts as the identity
        nn.init.zeros_(self.proj[1].bias)

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        scale, shift = self.proj(emb)[:, :, None, None].to(x.dtype).chunk(2, dim=1)
        return x * (1 + scale) + shift


class Up(nn.Module):
    def __init__(self, cin: int, cout: int, emb_dim: int, kind: str = "unet", film: bool = False):
        super().__init__()
        if kind == "predecessor":
            self.conv = nn.Sequential(
                DoubleConv(cin, cin, residual=True), DoubleConv(cin, cout, cmid=cin // 2)
            )
        else:
            self.conv = DoubleConv(cin, cout)
        self.film = FiLM(emb_dim, cout) if film else None
        self.emb = None if film else nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, cout))

    def forward(self, x: torch.Tensor, skip: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)
        x = self.conv(torch.cat([skip, x.to(skip.dtype)], dim=1))
        if self.film is not None:
            return self.film(x, emb)
        return x + self.emb(emb)[:, :, None, None].to(x.dtype)


class SpatialSoftmax(nn.Module):
    """[B, C, H, W] -> [B, 2K]: the expected (u, v) in [-1, 1] of K learned maps (softmax over pixels)."""

    def __init__(self, channels: int, keypoints: int, size: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, keypoints, 1)
        # sharp from the start: at temperature 1 a softmax over 4096 pixels is flat (expectation: the centre)
        self.log_temperature = nn.Parameter(torch.full((), math.log(0.1)))
        lin = torch.linspace(-1.0, 1.0, size)
        gv, gu = torch.meshgrid(lin, lin, indexing="ij")
        self.register_buffer("grid", torch.stack([gu.flatten(), gv.flatten()], dim=1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.conv(x).float().flatten(2) / self.log_temperature.float().exp()  # [B, K, H*W]
        return (torch.softmax(logits, dim=-1) @ self.grid.float()).flatten(1)  # fp32 also in a bf16 copy


class Encoder(nn.Module):
    """Contracting path: full -> 1/2 -> 1/4 resolution, self-attention after each Down."""

    def __init__(self, cfg: DirigentConfig, emb_dim: int | None):
        super().__init__()
        w0, w1, w2 = cfg.widths
        f = cfg.space_to_depth
        self.fold = nn.PixelUnshuffle(f) if f > 1 else nn.Identity()  # lossless: f x f pixels -> 3 f^2 ch
        self.inc = DoubleConv(3 * f * f, w0)
        self.down1 = Down(w0, w1, emb_dim)
        self.sa1 = (
            SelfAttention(w1, cfg.attention_heads, cfg.attention_32_kv_pool)
            if cfg.attention_32
            else nn.Identity()
        )
        self.down2 = Down(w1, w2, emb_dim)
        self.sa2 = SelfAttention(w2, cfg.attention_heads) if cfg.attention_16 else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor | None = None) -> list[torch.Tensor]:
        x1 = self.inc(self.fold(x))
        x2 = self.sa1(self.down1(x1, emb))
        x3 = self.sa2(self.down2(x2, emb))
        return [x1, x2, x3]


class DirigentNetwork(nn.Module):
    """x0-predicting conditional U-Net; `forward(x_t, t, c)` = `denoise(x_t, t, encode_condition(c))`."""

    def __init__(self, cfg: DirigentConfig, vector_dim: int):
        super().__init__()
        self.cfg = cfg
        self.vector_dim = vector_dim
        s, (w0, w1, w2) = cfg.image_size, cfg.widths
        emb = cfg.time_embedding_dim
        self.map_size = 3 * s * s
        self.film = cfg.noisy_path == "film"
        self.lift = None
        self.encoder_x: Encoder | None = None
        self.vector_mlp: nn.Module | None = None
        self.bottleneck_film: FiLM | None = None
        if self.film:  # the noisy vector and the noise level -> one embedding that modulates the fusion
            self.vector_mlp = nn.Sequential(
                nn.Linear(vector_dim + emb, 2 * emb), nn.SiLU(), nn.Linear(2 * emb, emb)
            )
            self.bottleneck_film = FiLM(emb, w2)
        elif cfg.lift == "linear":
            self.lift = nn.Linear(vector_dim, self.map_size)
        else:
            self.repeats = self.map_size // vector_dim
            if self.repeats < 1:
                raise ValueError(f"repeat lift: {vector_dim} values do not fit a 3x{s}x{s} map")
        if not self.film:
            self.encoder_x = Encoder(cfg, emb)
        self.encoder_c = Encoder(cfg, None)
        self.bottleneck = nn.Sequential(
            DoubleConv(w2 if self.film else 2 * w2, cfg.bottleneck_width),
            DoubleConv(cfg.bottleneck_width, w2),
        )
        self.up1 = Up(w2 + w1, w0, emb, cfg.up_block, film=self.film)
        self.sa_up = (
            SelfAttention(w0, cfg.attention_heads, cfg.attention_32_kv_pool)
            if cfg.decoder_attention
            else nn.Identity()
        )
        self.up2 = Up(w0 + w0, w0, emb, cfg.up_block, film=self.film)
        fs = s // cfg.space_to_depth  # side of the full-resolution feature maps
        self.head_dropout = nn.Dropout(cfg.head_dropout) if cfg.head_dropout > 0 else nn.Identity()
        self.head_conv: nn.Module
        if cfg.head == "spatial":
            self.head_conv = SpatialSoftmax(w0, cfg.spatial_keypoints, fs)
            self.head = nn.Sequential(
                nn.Linear(2 * cfg.spatial_keypoints + emb, 2 * emb), nn.SiLU(), nn.Linear(2 * emb, vector_dim)
            )
        else:
            self.head_conv = nn.Conv2d(w0, cfg.head_channels, 1)
            self.head = nn.Linear(cfg.head_channels * fs * fs, vector_dim)
        self.aux_head: nn.Module | None = None
        if cfg.aux_depth > 0:  # 4 relative depths (elbows, wrists) from the condition's 1/4 features
            q = fs // 4
            self.aux_head = nn.Sequential(
                nn.Conv2d(w2, cfg.head_channels, 1), nn.Flatten(), nn.Linear(cfg.head_channels * q * q, 4)
            )

    def _memory_format(self, x: torch.Tensor) -> torch.Tensor:
        return x.contiguous(memory_format=torch.channels_last) if self.cfg.channels_last else x.contiguous()

    def lift_vector(self, x: torch.Tensor) -> torch.Tensor:
        """[B, D] -> [B, 3, S, S] (the conv noisy path only)."""
        s = self.cfg.image_size
        if self.lift is not None:
            flat = self.lift(x)
        else:
            flat = x.repeat_interleave(self.repeats, dim=1)
            flat = F.pad(flat, (0, self.map_size - flat.shape[1]))
        return self._memory_format(flat.reshape(x.shape[0], 3, s, s))

    def encode_condition(self, cond: torch.Tensor) -> list[torch.Tensor]:
        """Features of the condition image [B, 3, S, S] at full, 1/2, 1/4 resolution (independent of t)."""
        s = self.cfg.image_size
        if cond.shape[1:] != (3, s, s):
            raise ValueError(f"condition image must be [B, 3, {s}, {s}], got {list(cond.shape)}")
        return self.encoder_c(self._memory_format(cond))

    def denoise(self, x_t: torch.Tensor, t: torch.Tensor, cond_feats: list[torch.Tensor]) -> torch.Tensor:
        """Predict x0 [B, D] from the noisy vector x_t [B, D], noise levels t [B] and condition features."""
        return self.denoise_with_keypoints(x_t, t, cond_feats)[0]

    def denoise_with_keypoints(
        self, x_t: torch.Tensor, t: torch.Tensor, cond_feats: list[torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """`denoise`, and the spatial read-out's keypoints [B, K, 2] (u, v in [-1, 1]; None for the linear
        head), which the auxiliary keypoint loss supervises."""
        if x_t.ndim != 2 or x_t.shape[1] != self.vector_dim:
            raise ValueError(f"noisy input must be [B, {self.vector_dim}], got {list(x_t.shape)}")
        emb = timestep_embedding(t, self.cfg.time_embedding_dim, self.cfg.legacy_time_embedding)
        c1, c2, c3 = cond_feats
        if self.vector_mlp is not None and self.bottleneck_film is not None:
            emb = self.vector_mlp(torch.cat([x_t.to(emb.dtype), emb], dim=1))
            h = self.bottleneck(self.bottleneck_film(c3, emb))
        else:
            assert self.encoder_x is not None
            x3 = self.encoder_x(self.lift_vector(x_t), emb)[2]
            h = self.bottleneck(torch.cat([x3, c3.to(x3.dtype)], dim=1))
        h = self.sa_up(self.up1(h, c2, emb))
        h = self.up2(h, c1, emb)
        spatial = self.cfg.head == "spatial"
        feats = self.head_conv(h) if spatial else self.head_conv(h).flatten(1)
        keypoints = feats.unflatten(1, (-1, 2)) if spatial else None
        # The output layers run in float32 even under autocast: bf16 would quantise actions to ~0.4% of range.
        with torch.autocast(device_type=h.device.type, enabled=False):
            if spatial:
                feats = torch.cat([feats, emb.float()], dim=1)
            return self.head(self.head_dropout(feats.float())), keypoints

    def predict_aux_depth(self, cond_feats: list[torch.Tensor]) -> torch.Tensor:
        """[B, 4] relative depths of the left / right elbow and wrist (training's auxiliary head)."""
        if self.aux_head is None:
            raise ValueError("this network has no auxiliary depth head (aux_depth = 0)")
        with torch.autocast(device_type=cond_feats[2].device.type, enabled=False):
            return self.aux_head(cond_feats[2].float())

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.denoise(x_t, t, self.encode_condition(cond))


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
