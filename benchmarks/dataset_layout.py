"""Frames embedded in the data files vs. frames as files: disk size, cache build and training speed.

    .venv/bin/python benchmarks/dataset_layout.py --baseline 32b5adf

Checks out `--baseline` (the last commit that wrote frames as files under images/) in a git worktree and
records a simulated dataset with it; a copy upgraded by this checkout's `dirigent data upgrade` holds the same
frames embedded (checked: the JPEG bytes are equal, byte for byte; the simulator changed since the baseline,
so recording again with this checkout would give other frames). Then, for each layout and with each layout's
own code: bytes on disk (data/ + images/ + meta/), the JPEG bytes, the seconds to build the 64 px training
cache, DataLoader samples/s over the cache, and the wall-clock seconds of `dirigent train --max-steps STEPS`
(cpu preset and recipe; this checkout's end-of-run calibration off, as the baseline has none), the layouts
interleaved `--rounds` times. Writes OUT/dataset_layout.json with the CPU model and ISA; the worktree is
removed at the end, also when a step fails.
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


# Flags of `dirigent train` that only one layout's code has: this checkout fits the hold's calibration at the
# end of a run (rendering empty rooms), which the baseline does not; off, so both time the training alone.
TRAIN_FLAGS = {"files": [], "embedded": ["--no-calibrate"]}


def measure(args: argparse.Namespace, out: Path, code: dict[str, Path]) -> dict:
    """The dataset in both layouts (`code`: layout -> the src/ folder whose code handles it) and their
    sizes, the same-frames check, and the timings of `--rounds` interleaved rounds."""

    def dirigent(layout: str, *cmd: str) -> subprocess.CompletedProcess:
        env = {**os.environ, "PYTHONPATH": str(code[layout])}  # this layout's code before the installed one
        run = [sys.executable, "-c", "import sys; from dirigent.cli import main; sys.exit(main())", *cmd]
        proc = subprocess.run(run, env=env, capture_output=True, text=True)
        if proc.returncode:
            raise RuntimeError(f"{layout} layout: dirigent {' '.join(cmd[:2])}: exit code {proc.returncode}\n"
                               + proc.stderr[-3000:])  # fmt: skip
        return proc

    files, embedded = out / "data_files", out / "data_embedded"
    if not (files / "meta" / "stats.json").exists():
        shutil.rmtree(files, ignore_errors=True)
        dirigent("files", "sim", "record", "--out", str(files), "--participants", str(args.participants),
                 "--recordings", "1", "--seconds", str(args.seconds), "--resolution", str(args.resolution),
                 "--seed", "0")  # fmt: skip
    shutil.rmtree(embedded, ignore_errors=True)  # always made afresh from data_files: seconds
    shutil.copytree(files, embedded)
    dirigent("embedded", "data", "upgrade", str(embedded))
    result: dict = {
        "baseline": args.baseline,
        "args": {k: str(v) for k, v in vars(args).items()},
        "layouts": {},
    }
    for layout, data in (("files", files), ("embedded", embedded)):
        r = {
            "data_bytes": du(data / "data"),
            "images_bytes": du(data / "images"),
            "meta_bytes": du(data / "meta"),
        }
        r["total_bytes"] = r["data_bytes"] + r["images_bytes"] + r["meta_bytes"]
        r["timings"] = []
        result["layouts"][layout] = r
    # the same frames: the JPEG bytes of the files equal those embedded
    sys.path.insert(0, str(code["embedded"]))
    from dirigent.data import load_meta

    meta = load_meta(embedded)
    frames = [b for e in range(meta.n_episodes) for b in meta.episode_images(e)]
    paths = sorted((files / "images").rglob("*.jpg"))
    result["jpeg_bytes"] = sum(len(b) for b in frames)
    result["frames"] = len(frames)
    result["same_frames"] = len(paths) == len(frames) and all(
        f.read_bytes() == b for f, b in zip(paths, frames, strict=True)
    )
    for rnd in range(args.rounds):
        for layout, data in (("files", files), ("embedded", embedded)):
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
            train = ["train", "--data", str(data), "--out", str(run), "--preset", "cpu", "--recipe", "cpu",
                     "--split", "random", "--max-steps", str(args.steps), "--val-frames", "64",
                     "--epochs", "100", *TRAIN_FLAGS[layout]]  # fmt: skip
            t0 = time.perf_counter()
            dirigent(layout, *train)
            timing["train_s"] = time.perf_counter() - t0
            timing["train_samples_per_s"] = args.steps * 16 / timing["train_s"]
            result["layouts"][layout]["timings"].append(timing)
            print(f"round {rnd} {layout}: {timing}", flush=True)
    for r in result["layouts"].values():
        for k in ("cache_s", "loader_sps", "train_s", "train_samples_per_s"):
            r[f"median_{k}"] = float(sorted(t[k] for t in r["timings"])[len(r["timings"]) // 2])
    f, e = result["layouts"]["files"], result["layouts"]["embedded"]
    result["growth_bytes"] = e["total_bytes"] - f["total_bytes"]
    return result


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
    try:
        result = measure(args, out, {"files": tree / "src", "embedded": REPO / "src"})
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=False)
    result = {"cpu": cpu_info(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), **result}
    (out / "dataset_layout.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "layouts"}, indent=2))
    for name, r in result["layouts"].items():
        print(
            f"{name:9s} disk {r['total_bytes'] / 1e6:7.2f} MB  cache {r['median_cache_s']:.2f} s  "
            f"loader {r['median_loader_sps']:.0f} samples/s  "
            f"train {r['median_train_samples_per_s']:.1f} samples/s"
        )
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("dataset_layout", result, command_line(argv)))
    return 0 if result["same_frames"] else 1


if __name__ == "__main__":
    sys.exit(main())
