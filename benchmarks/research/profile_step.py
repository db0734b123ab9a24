# Research diagnostic: docs/research/speed.md (where a training step's time goes).
"""Where a DIRIGENt training step (or a batch-1 inference call) spends its time, by kind of operator.

    .venv/bin/python benchmarks/research/profile_step.py  # paper preset, training step, batch 6
    .venv/bin/python benchmarks/research/profile_step.py --inference  # one single-step predict() at batch 1
    .venv/bin/python benchmarks/research/profile_step.py --shapes  # also the convolutions by input shape

torch.profiler over `--steps` steps after warm-up, the same step as benchmarks/model_speed.py (bf16 autocast +
channels_last where the CPU has AMX, fused Adam). Self CPU time of each `aten::` operator, summed into groups;
profiling itself adds some overhead, so the total is a little above the benchmark's step time.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict

import torch
from torch.profiler import profile

from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot

GROUPS: dict[str, tuple[str, ...]] = {
    "convolution": ("convolution", "conv2d"),
    "casts and copies": ("copy_", "_to_copy", "contiguous", "clone"),
    "GroupNorm / LayerNorm": ("group_norm", "layer_norm"),
    "GELU / SiLU": ("gelu", "silu"),
    "attention (matmul, softmax, SDPA)": ("bmm", "softmax", "scaled_dot_product", "flash_attention"),
    "linear layers": ("aten::mm", "addmm", "aten::linear"),
    "pooling / upsampling / concat": ("pool", "upsample", "aten::cat"),
    "optimizer": ("adam",),
}


def group_of(name: str) -> str:
    low = name.lower()
    for group, keys in GROUPS.items():
        if any(k.lower() in low for k in keys):
            return group
    return "other"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--robot", default="nicol")
    parser.add_argument("--batch", type=int, default=6)
    parser.add_argument("--steps", type=int, default=6, help="profiled steps (after 3 warm-up steps)")
    parser.add_argument("--inference", action="store_true", help="profile predict(steps=1) at batch 1")
    parser.add_argument("--shapes", action="store_true", help="also list convolutions by input shape")
    parser.add_argument("--top", type=int, default=15, help="operators listed individually")
    args = parser.parse_args(argv)
    robot = load_robot(args.robot)
    torch.manual_seed(0)
    policy = DirigentPolicy(DirigentConfig.preset(args.preset), robot)
    g = torch.Generator().manual_seed(0)
    size = policy.cfg.image_size
    if args.inference:
        policy.eval()
        one = {"image": torch.rand(1, 3, size, size, generator=g)}

        def step() -> None:
            with torch.inference_mode():
                policy.predict(one, steps=1)
    else:
        policy.train()
        batch = {
            "image": torch.rand(args.batch, 3, size, size, generator=g),
            "action": robot.sample(args.batch, generator=g),
        }
        opt = torch.optim.Adam(policy.parameters(), lr=1e-4, fused=True)

        def step() -> None:
            loss, _ = policy.compute_loss(batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

    for _ in range(3):
        step()
    with profile(record_shapes=args.shapes) as prof:
        for _ in range(args.steps):
            step()
    events = [e for e in prof.key_averages() if e.key.startswith("aten::")]
    per_step = {e.key: e.self_cpu_time_total / args.steps / 1000 for e in events}
    total = sum(per_step.values())
    what = "inference call (batch 1)" if args.inference else f"training step (batch {args.batch})"
    print(f"{args.preset}, {'bf16' if policy.bf16_enabled() else 'fp32'}: {total:.1f} ms of aten self time "
          f"per {what}, {args.steps} profiled")
    groups: dict[str, float] = defaultdict(float)
    for name, ms in per_step.items():
        groups[group_of(name)] += ms
    for name, ms in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<36} {ms:7.1f} ms  {100 * ms / total:4.0f}%")
    print("top operators:")
    for name, ms in sorted(per_step.items(), key=lambda kv: -kv[1])[: args.top]:
        print(f"  {name:<48} {ms:7.2f} ms")
    if args.shapes:
        print("convolutions by input shape:")
        rows = [
            e for e in prof.key_averages(group_by_input_shape=True)
            if e.key in ("aten::mkldnn_convolution", "aten::convolution_backward", "aten::_convolution")
        ]
        for e in sorted(rows, key=lambda e: -e.self_cpu_time_total):
            ms = e.self_cpu_time_total / args.steps / 1000
            if ms >= 0.05:
                print(f"  {e.key:<30} {ms:6.2f} ms  {str(e.input_shapes[:2])[:80]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
