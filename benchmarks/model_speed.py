"""DIRIGENt model speed on this machine: inference latency and training throughput, against plain fp32 eager.

    .venv/bin/python benchmarks/model_speed.py              # paper preset: fp32 eager vs bf16+channels_last
    .venv/bin/python benchmarks/model_speed.py --presets paper fast predecessor --fused-adam --json speed.json

Measures, for each variant, in one process:
- single-step batch-1 inference latency, ms per frame (`policy.predict(batch, steps=1)`: condition path +
  one denoising pass + denormalise/clamp), median and min over `--iters` calls after warm-up;
- training samples/s at batch 6 (`compute_loss` with NICOL's FK loss + backward + Adam step), from the
  median step time.
The baseline is the same network in fp32, contiguous memory format. Because the machine may be shared,
the variants are timed round-robin (`--repeats` rounds, each variant one inference block and one training
block per round), so a slow spell hits all of them alike, and each variant keeps its least-disturbed block
(least CPU used by others, then the fastest: host load only ever slows a block down); the median over all
blocks is reported beside it as the typical figure.
Each block records the load average and the share of the machine's CPU time used by *other* processes while
it ran (from /proc/stat minus this process's CPU time; contention from outside a virtual machine does not
show there, which is why the rounds interleave). The process's own CPU time per call is recorded too.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import torch

from dirigent.models import DirigentConfig, DirigentPolicy
from dirigent.robots import load_robot
from dirigent.utils.device import cpu_has_amx_bf16, cpu_info


def _cpu_ticks() -> tuple[int, int]:
    """(busy, total) jiffies of the whole machine."""
    try:
        with open("/proc/stat") as fh:
            vals = [int(v) for v in fh.readline().split()[1:]]
    except OSError:
        return 0, 0
    idle = vals[3] + (vals[4] if len(vals) > 4 else 0)
    return sum(vals) - idle, sum(vals)


def _block(fn: Callable[[], Any], iters: int) -> dict[str, float]:
    busy0, total0 = _cpu_ticks()
    own0 = time.process_time()
    times = []
    for _ in range(iters):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    busy1, total1 = _cpu_ticks()
    own_s = time.process_time() - own0
    own = own_s * os.sysconf("SC_CLK_TCK")
    return {
        "cpu_s_per_call": own_s / iters,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "others_cpu_share": max(0.0, (busy1 - busy0 - own) / max(total1 - total0, 1)),
        "loadavg_1min": os.getloadavg()[0],
    }


def _best(blocks: list[dict[str, float]]) -> dict[str, float]:
    """The block in which other processes used the least CPU (ties: the faster one)."""
    best = min(blocks, key=lambda b: (round(b["others_cpu_share"], 1), b["median_s"]))
    return {**best, "clean_blocks": sum(b["others_cpu_share"] < 0.1 for b in blocks)}


class Variant:
    """One configuration: its policy, inputs and optimizer, timed one block at a time."""

    def __init__(self, name: str, cfg: DirigentConfig, robot: Any, batch: int, fused_adam: bool):
        self.name, self.cfg, self.fused_adam = name, cfg, fused_adam
        torch.manual_seed(0)
        self.policy = DirigentPolicy(cfg, robot)
        g = torch.Generator().manual_seed(0)
        self.one = {"image": torch.rand(1, 3, cfg.image_size, cfg.image_size, generator=g)}
        self.train_batch = {
            "image": torch.rand(batch, 3, cfg.image_size, cfg.image_size, generator=g),
            "action": robot.sample(batch, generator=g),
        }
        self.batch = batch
        self.opt = torch.optim.Adam(self.policy.parameters(), lr=1e-4, fused=fused_adam or None)
        self.inference: list[dict[str, float]] = []
        self.training: list[dict[str, float]] = []

    def _predict(self) -> None:
        self.policy.predict(self.one, steps=1)

    def _step(self) -> None:
        loss, _ = self.policy.compute_loss(self.train_batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()

    def run_round(self, warmup: int, iters: int) -> None:
        self.policy.eval()
        with torch.inference_mode():
            for _ in range(warmup):
                self._predict()
            self.inference.append(_block(self._predict, iters))
        self.policy.train()
        for _ in range(max(1, warmup // 2)):
            self._step()
        self.training.append(_block(self._step, max(2, iters // 2)))

    def result(self) -> dict:
        inf, tr = _best(self.inference), _best(self.training)
        cfg, policy, batch, fused_adam = self.cfg, self.policy, self.batch, self.fused_adam
        return {
            "variant": self.name,
            "precision": "bf16" if policy.bf16_enabled() else "fp32",
            "channels_last": cfg.channels_last,
            "fused_adam": fused_adam,
            "attention_32": cfg.attention_32,
            "attention_32_kv_pool": cfg.attention_32_kv_pool,
            "decoder_attention": cfg.decoder_attention,
            "up_block": cfg.up_block,
            "bottleneck_width": cfg.bottleneck_width,
            "parameters": sum(p.numel() for p in policy.network.parameters()),
            "inference_ms_per_frame": 1000 * inf["median_s"],
            "inference_ms_min": 1000 * inf["min_s"],
            "inference_others_cpu_share": inf["others_cpu_share"],
            "inference_clean_blocks": inf["clean_blocks"],
            "inference_cpu_ms_per_frame": 1000 * inf["cpu_s_per_call"],
            "train_samples_per_s": batch / tr["median_s"],
            "train_samples_per_s_best": batch / tr["min_s"],
            "train_samples_per_s_fastest_step": batch / min(b["min_s"] for b in self.training),
            "inference_ms_fastest_call": 1000 * min(b["min_s"] for b in self.inference),
            # Typical rather than least-disturbed: the median over all rounds' block medians.
            "train_samples_per_s_all_blocks": batch / statistics.median(b["median_s"] for b in self.training),
            "inference_ms_all_blocks": 1000 * statistics.median(b["median_s"] for b in self.inference),
            "train_samples_per_s_per_block": [round(batch / b["median_s"], 2) for b in self.training],
            "inference_ms_per_block": [round(1000 * b["median_s"], 2) for b in self.inference],
            "train_others_cpu_share": tr["others_cpu_share"],
            "train_clean_blocks": tr["clean_blocks"],
            "train_cpu_s_per_step": tr["cpu_s_per_call"],
            "loadavg_1min": tr["loadavg_1min"],
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--presets",
        nargs="+",
        default=["paper"],
        help="model presets to time (paper, fast, cpu, predecessor)",
    )
    parser.add_argument("--robot", default="nicol")
    parser.add_argument("--batch", type=int, default=6, help="training batch size")
    parser.add_argument("--iters", type=int, default=10, help="timed inference calls (training: half)")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="round-robin rounds (timing blocks per variant); the least "
        "disturbed block of each variant is kept",
    )
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the fp32 eager baseline")
    parser.add_argument(
        "--fused-adam", action="store_true", help="Adam(fused=True) for the optimised variants"
    )
    parser.add_argument("--json", default=None, help="also write the results here")
    parser.add_argument("--record", action="store_true", help="write a record: docs/results/model_speed/")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    robot = load_robot(args.robot)
    header = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "amx_bf16": cpu_has_amx_bf16(),
        "cpu": cpu_info(),
        "loadavg_at_start": os.getloadavg(),
        "repeats": args.repeats,
    }
    print(json.dumps(header), file=sys.stderr)
    variants: list[tuple[str, DirigentConfig]] = []
    for preset in args.presets:
        if not args.no_baseline:
            base = DirigentConfig.preset(preset, precision="fp32", channels_last=False)
            variants.append((f"{preset} fp32 eager (baseline)", base))
        variants.append((f"{preset} auto precision + channels_last", DirigentConfig.preset(preset)))
    runs = [
        Variant(name, cfg, robot, args.batch, args.fused_adam and "baseline" not in name)
        for name, cfg in variants
    ]
    for _ in range(args.repeats):
        for run in runs:
            run.run_round(args.warmup, args.iters)
    rows = []
    for run in runs:
        row, name, fused = run.result(), run.name, run.fused_adam
        rows.append(row)
        print(
            f"{name:<42} {row['precision']:>4}{' fusedAdam' if fused else ''}  "
            f"infer {row['inference_ms_per_frame']:7.1f} ms/frame "
            f"(min {row['inference_ms_min']:.1f}, all blocks {row['inference_ms_all_blocks']:.1f}, "
            f"others {row['inference_others_cpu_share']:.0%})  "
            f"train {row['train_samples_per_s']:5.1f} samples/s (best {row['train_samples_per_s_best']:.1f}, "
            f"all blocks {row['train_samples_per_s_all_blocks']:.1f}, "
            f"others {row['train_others_cpu_share']:.0%})  "
            f"cpu/frame {row['inference_cpu_ms_per_frame']:.1f} ms, "
            f"cpu/step {row['train_cpu_s_per_step']:.3f} s  load {row['loadavg_1min']:.2f}",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": header, "results": rows}, fh, indent=2)
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("model_speed", {"machine": header, "results": rows, "batch": args.batch},
        command_line(argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
