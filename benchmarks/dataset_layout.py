"""Frames embedded in the data files vs. frames as files: disk size, cache build and training speed.

    .venv/bin/python benchmarks/dataset_layout.py --baseline 32b5adf

Checks out `--baseline` (the last commit that wrote frames as files under images/) in a git worktree and
records the same simulated dataset with it and with this checkout (same seed: the same frames, byte for
byte). Then, for each layout and with each layout's own code: bytes on disk (data/ + images/ + meta/), the
JPEG bytes, the seconds to build the 64 px training cache, DataLoader samples/s over the cache, and the
wall-clock seconds of `dirigent train --max-steps STEPS` (cpu preset and recipe), the layouts interleaved
`--rounds` times. Writes OUT/dataset_layout.json with the CPU model and ISA.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("DIRIGENT_PROGRESS", "0")
REPO = Path(__file__).resolve().parents[1]

# Run with each layout's own code: argv = dataset, image size; prints {"cache_s": .., "loader_sps": ..}.
LOADER = r"""
import json, sys, time, shutil
from pathlib import Path
import torch
from dirigent.data import DiriDataset
root, size = Path(sys.argv[1]), int(sys.argv[2])
shutil.rmtree(root / "cache", ignore_errors=True)
t0 = time.perf_counter()
ds = DiriDataset(root, image_size=size, cache=True)
cache_s = time.perf_counter() - t0
dl = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, num_workers=0)
n, t0 = 0, time.perf_counter()
for _ in range(3):
    for b in dl:
        n += len(b["index"])
print(json.dumps({"cache_s": cache_s, "loader_sps": n / (time.perf_counter() - t0)}))
"""


def du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default="32b5adf", help="commit of the frames-as-files layout")
    ap.add_argument("--out", type=Path, default=Path("outputs/dataset_layout"))
    ap.add_argument("--participants", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--steps", type=int, default=100, help="training steps per timed run")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/dataset_layout/")
    args = ap.parse_args(argv)
    from dirigent.utils.device import cpu_info

    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    tree = out / "baseline_src"
    if not tree.exists():
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), args.baseline], check=True
        )
    code = {"files": tree / "src", "embedded": REPO / "src"}
    record = [
        "sim",
        "record",
        "--participants",
        str(args.participants),
        "--recordings",
        "1",
        "--seconds",
        str(args.seconds),
        "--resolution",
        str(args.resolution),
        "--seed",
        "0",
    ]

    def dirigent(layout: str, *cmd: str) -> subprocess.CompletedProcess:
        env = {**os.environ, "PYTHONPATH": str(code[layout])}  # this layout's code before the installed one
        run = [sys.executable, "-c", "import sys; from dirigent.cli import main; sys.exit(main())", *cmd]
        return subprocess.run(run, env=env, check=True, capture_output=True, text=True)

    result: dict = {
        "cpu": cpu_info(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "baseline": args.baseline,
        "args": {k: str(v) for k, v in vars(args).items()},
        "layouts": {},
    }
    for layout in code:
        data = out / f"data_{layout}"
        if not (data / "meta" / "stats.json").exists():
            shutil.rmtree(data, ignore_errors=True)
            dirigent(layout, *record, "--out", str(data))
        r = {
            "data_bytes": du(data / "data"),
            "images_bytes": du(data / "images"),
            "meta_bytes": du(data / "meta"),
        }
        r["total_bytes"] = r["data_bytes"] + r["images_bytes"] + r["meta_bytes"]
        r["timings"] = []
        result["layouts"][layout] = r
    # the same frames: the JPEG bytes of the files equal those embedded
    sys.path.insert(0, str(REPO / "src"))
    from dirigent.data import load_meta

    meta = load_meta(out / "data_embedded")
    embedded = [b for e in range(meta.n_episodes) for b in meta.episode_images(e)]
    files = sorted((out / "data_files" / "images").rglob("*.jpg"))
    same = len(files) == len(embedded) and all(
        f.read_bytes() == b for f, b in zip(files, embedded, strict=True)
    )
    result["jpeg_bytes"] = sum(len(b) for b in embedded)
    result["frames"] = len(embedded)
    result["same_frames"] = same
    for rnd in range(args.rounds):
        for layout in code:
            data = out / f"data_{layout}"
            env = {**os.environ, "PYTHONPATH": str(code[layout])}
            loader = subprocess.run(
                [sys.executable, "-c", LOADER, str(data), "64"],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            timing = json.loads(loader.stdout.strip().splitlines()[-1])
            run = out / f"run_{layout}_{rnd}"
            shutil.rmtree(run, ignore_errors=True)
            t0 = time.perf_counter()
            dirigent(
                layout,
                "train",
                "--data",
                str(data),
                "--out",
                str(run),
                "--preset",
                "cpu",
                "--recipe",
                "cpu",
                "--split",
                "random",
                "--max-steps",
                str(args.steps),
                "--val-frames",
                "64",
                "--epochs",
                "100",
            )
            timing["train_s"] = time.perf_counter() - t0
            timing["train_samples_per_s"] = args.steps * 16 / timing["train_s"]
            result["layouts"][layout]["timings"].append(timing)
            print(f"round {rnd} {layout}: {timing}", flush=True)
    for r in result["layouts"].values():
        for k in ("cache_s", "loader_sps", "train_s", "train_samples_per_s"):
            r[f"median_{k}"] = float(sorted(t[k] for t in r["timings"])[len(r["timings"]) // 2])
    f, e = result["layouts"]["files"], result["layouts"]["embedded"]
    result["growth_bytes"] = e["total_bytes"] - f["total_bytes"]
    (out / "dataset_layout.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "layouts"}, indent=2))
    for name, r in result["layouts"].items():
        print(
            f"{name:9s} disk {r['total_bytes'] / 1e6:7.2f} MB  cache {r['median_cache_s']:.2f} s  "
            f"loader {r['median_loader_sps']:.0f} samples/s  "
            f"train {r['median_train_samples_per_s']:.1f} samples/s"
        )
    subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False)
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("dataset_layout", result, command_line(argv)))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
