"""`dirigent export --run RUN --format onnx|openvino [--out DIR]`: the network for runtimes without PyTorch.

Writes two graphs, so that K samples of one frame run the image path once:

    encoder.onnx    image float32 [B, 3, S, S] in [0, 1] -> c1, c2, c3 (features at S, S/2, S/4)
    denoiser.onnx   x [N, D] noisy vector, t int64 [N], c1, c2, c3 (batch N) -> x0 [N, D] in model units

and `deploy.json` with what turns x0 into joint commands without the package (action names, the
normalisation's low/high, the robot's float32 limits, the top noise level, the starting noise rows the
PyTorch `Imitator` uses) plus the checkpoint's `config.json` and its copy of the robot, `robot/` (spec, URDF,
meshes; `deploy.json` "robot_bundle" holds its path and sha256), so the folder alone drives the robot. The
export is checked against PyTorch on random inputs (the largest difference goes into deploy.json).
`--format openvino` also converts both graphs to OpenVINO IR (`*.xml` + `*.bin`) where the `openvino`
package is installed.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dirigent.inference.imitator import resolve_checkpoint, starting_noise
from dirigent.models.checkpoint import CONFIG_NAME, ROBOT_DIR, load_pretrained
from dirigent.utils.io import write_json_atomic

DEPLOY_FORMAT = "dirigent-onnx/1"
DEPLOY_NAME = "deploy.json"
NOISE_ROWS = 32  # starting-noise rows kept for K-sample confidence (row 0: what Imitator(seed) uses)
OPSET = 18


class _Encoder(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.net.encode_condition(image))


class _Denoiser(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor, t: torch.Tensor, c1: torch.Tensor, c2: torch.Tensor, c3: torch.Tensor):
        return self.net.denoise(x, t, [c1, c2, c3])


def export_onnx(run: str | Path, out: str | Path | None = None, seed: int = 0, check: bool = True) -> Path:
    """Export RUN's pretrained model (see the module docstring); returns the output folder."""
    ckpt = resolve_checkpoint(run)
    policy = load_pretrained(ckpt, device="cpu", precision="fp32").eval()
    cfg = policy.cfg
    if not hasattr(policy, "diffusion"):
        raise ValueError(f"{ckpt}: only DIRIGENt diffusion models export (not {type(policy).__name__})")
    if cfg.condition != "rgb" or cfg.past_frames:
        raise ValueError(
            f"{ckpt}: export supports RGB models without past frames (condition {cfg.condition!r}, "
            f"past_frames {cfg.past_frames})"
        )
    out = Path(out) if out is not None else Path(run) / "export" / "onnx"
    out.mkdir(parents=True, exist_ok=True)
    net = policy.network.eval()
    s, dim = cfg.image_size, net.vector_dim
    image = torch.rand(2, 3, s, s, generator=torch.Generator().manual_seed(1))
    feats = net.encode_condition(image)
    x = torch.randn(2, dim, generator=torch.Generator().manual_seed(2))
    t = torch.full((2,), policy.diffusion.num_train_timesteps - 1, dtype=torch.long)
    batch = torch.export.Dim.DYNAMIC
    t0 = time.perf_counter()
    quiet = logging.getLogger("torch.onnx")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # the exporter's notes on ops this network does not use
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            _Encoder(net),
            (image,),
            str(out / "encoder.onnx"),
            dynamo=True,
            opset_version=OPSET,
            input_names=["image"],
            output_names=["c1", "c2", "c3"],
            dynamic_shapes={"image": {0: batch}},
            external_data=False,
            verbose=False,
        )
        names = ["x", "t", "c1", "c2", "c3"]
        torch.onnx.export(
            _Denoiser(net),
            (x, t, *feats),
            str(out / "denoiser.onnx"),
            dynamo=True,
            opset_version=OPSET,
            input_names=names,
            output_names=["x0"],
            dynamic_shapes={n: {0: batch} for n in names},
            external_data=False,
            verbose=False,
        )
    quiet.setLevel(level)
    low32 = policy.robot.clamp(torch.full((1, policy.n_actions), -1e9))[0]
    high32 = policy.robot.clamp(torch.full((1, policy.n_actions), 1e9))[0]
    deploy: dict[str, Any] = {
        "format": DEPLOY_FORMAT,
        "source": str(ckpt),
        "robot": policy.robot.name,
        "action_names": list(policy.action_names),
        "image_size": s,
        "vector_dim": dim,
        "n_actions": policy.n_actions,
        "top_timestep": int(policy.diffusion.num_train_timesteps - 1),
        "normalization": {"low": policy.action_low.cpu().tolist(), "high": policy.action_high.cpu().tolist()},
        "limits": {"low": low32.tolist(), "high": high32.tolist()},
        "seed": seed,
        "noise": starting_noise(dim, seed, NOISE_ROWS).tolist(),
        "opset": OPSET,
        "torch": torch.__version__,
        "export_s": round(time.perf_counter() - t0, 2),
    }
    shutil.copyfile(ckpt / CONFIG_NAME, out / CONFIG_NAME)
    record = json.loads((ckpt / CONFIG_NAME).read_text())["robot"]
    if (out / ROBOT_DIR).exists():  # an earlier export's
        shutil.rmtree(out / ROBOT_DIR)
    if record.get("bundle"):  # the robot's copy travels with the export (limits, FK, rendering)
        shutil.copytree(ckpt / record["bundle"], out / record["bundle"])
        deploy["robot_bundle"] = {"path": record["bundle"], "sha256": record["sha256"]}
    write_json_atomic(out / DEPLOY_NAME, deploy)
    if check:
        deploy["max_abs_diff_vs_torch"] = check_export(out, policy)
        write_json_atomic(out / DEPLOY_NAME, deploy)
    return out


def check_export(out: Path, policy: Any, frames: int = 4) -> float:
    """Largest |ONNX Runtime - PyTorch| over the actions of random frames (radians)."""
    from dirigent.inference.onnx_backend import OnnxImitator

    onnx = OnnxImitator.from_pretrained(out)
    rng = np.random.default_rng(3)
    images = [
        rng.integers(0, 256, (policy.cfg.image_size,) * 2 + (3,), dtype=np.uint8) for _ in range(frames)
    ]
    got = onnx.predict_batch(images)
    from dirigent.inference.imitator import Imitator

    ref = Imitator(policy, seed=onnx.seed).predict_batch(images)
    return float(np.abs(got - ref).max())


def export_openvino(onnx_dir: Path) -> list[Path]:
    try:
        import openvino as ov
    except ImportError:
        raise ValueError("--format openvino needs the openvino package: pip install openvino") from None
    written = []
    for name in ("encoder", "denoiser"):
        model = ov.convert_model(str(onnx_dir / f"{name}.onnx"))
        ov.save_model(model, str(onnx_dir / f"{name}.xml"), compress_to_fp16=False)  # the exact weights
        written.append(onnx_dir / f"{name}.xml")
    return written


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", required=True, type=Path, help="a run folder or a pretrained_model folder")
    parser.add_argument("--format", choices=("onnx", "openvino"), default="onnx")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: RUN/export/onnx)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the stored starting noise")


def run(args: argparse.Namespace) -> int:
    try:
        out = export_onnx(args.run, args.out, seed=args.seed)
        extra = export_openvino(out) if args.format == "openvino" else []
    except (FileNotFoundError, ValueError) as e:
        print(f"dirigent export: error: {e}", file=sys.stderr)
        return 2
    info = json.loads((out / DEPLOY_NAME).read_text())
    print(
        f"exported {info['source']} -> {out} (encoder.onnx, denoiser.onnx, {DEPLOY_NAME}, {CONFIG_NAME}"
        + "".join(f", {p.name}" for p in extra)
        + f"); ONNX Runtime vs PyTorch: max |diff| "
        f"{info['max_abs_diff_vs_torch']:.2e} rad"
    )
    return 0
