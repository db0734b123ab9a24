"""Prove that the real lerobot loads a fresh `dirigent sim record` dataset (LeRobotDataset v3.0).

    .venv/bin/python benchmarks/lerobot_interop.py            # builds .venv-lerobot once (~1 min, PyPI)

1. Builds a separate virtual environment (`--env`, default .venv-lerobot) with lerobot 0.4.4 (the newest that
   installs on Python 3.11) and its pure-Python dependencies. It sees this project's torch 2.13.0 CPU through
   a .pth file instead of pulling a CUDA build; PyPI's torchvision 0.28 is a CUDA build whose compiled ops
   do not load against CPU torch, so a second .pth skips its fake-op registrations (lerobot needs only
   torchvision's Python transforms, which work).
2. Records a small simulated dataset with this project (`--participants` x `--seconds`, `--resolution` px)
   and checks it with `dirigent data check`.
3. In the lerobot environment, from another working directory, with HF_HUB_OFFLINE=1 and a scratch
   HF_DATASETS_CACHE: `LeRobotDataset("local/sim", root=DIR)`; every frame equals dirigent's decoded frame
   exactly; `task` is the task string; `delta_timestamps` gives the neighbouring frames' actions with padding
   at the episode's start; `episodes=[1]` selects one episode; a DataLoader batch of 64 (or of every frame,
   if fewer); the camera's stats.
4. `lerobot-dataset-viz --save 1` writes an .rrd, which rerun reads back (one row per frame).

Writes OUT/lerobot_interop.json (and --json, if given); exit code 1 if any check fails.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")

LEROBOT = "lerobot==0.4.4"
TORCHVISION = "torchvision==0.28.0"  # the release built against torch 2.13.0
DEPS = [
    "datasets>=4.4,<4.5",
    "huggingface_hub>=0.35,<0.36",
    "pandas",
    "av>=15,<16",
    "jsonlines",
    "draccus==0.10.0",
    "einops",
    "termcolor",
    "deepdiff",
    "rerun-sdk>=0.24,<0.27",
]
SHIM = (
    "import sys, types; "
    + "; ".join(
        f'sys.modules.setdefault("torchvision.{m}", types.ModuleType("torchvision.{m}"))'
        for m in ("_meta_registrations", "_autograd_registrations")
    )
    + "\n"
)

# Runs inside the lerobot environment: argv = dataset root, reference .npz, result .json.
CHECK = r"""
import json, sys, time
import numpy as np, torch
root, ref_path, out_path = sys.argv[1:4]
ref = np.load(ref_path)
from lerobot.datasets.lerobot_dataset import LeRobotDataset
import lerobot
res = {"lerobot": lerobot.__version__ if hasattr(lerobot, "__version__") else "0.4.4", "checks": {}}
t0 = time.perf_counter()
ds = LeRobotDataset("local/sim", root=root)
res["open_s"] = time.perf_counter() - t0
key = str(ref["key"])
n = len(ds)
res["frames"] = n
res["episodes"] = ds.num_episodes
t0 = time.perf_counter()
worst = 0
for i in range(n):
    item = ds[i]
    img = (item[key] * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
    worst = max(worst, int(np.abs(img.astype(int) - ref["frames"][i].astype(int)).max()))
res["read_all_s"] = time.perf_counter() - t0
res["checks"]["frames_equal"] = {"ok": worst == 0, "max_abs_diff": worst, "frames": n}
item = ds[0]
res["checks"]["task_is_string"] = {"ok": item["task"] == str(ref["task"]), "task": item["task"]}
res["checks"]["actions_equal"] = {
    "ok": bool(all(np.array_equal(ds[i]["action"].numpy(), ref["actions"][i]) for i in range(0, n, 7)))}
dt = 1.0 / ds.fps
first1 = int(ref["first1"])
ds1 = LeRobotDataset("local/sim", root=root, episodes=[1], delta_timestamps={"action": [-dt, 0.0, dt]})
it0, it5 = ds1[0], ds1[5]
ok = (len(ds1) == int(ref["len1"]) and it0["action_is_pad"].tolist() == [True, False, False]
      and np.array_equal(it5["action"].numpy(), ref["actions"][first1 + 4: first1 + 7])
      and int(it0["episode_index"]) == 1)
res["checks"]["delta_timestamps_and_episodes"] = {"ok": bool(ok), "episode_1_frames": len(ds1)}
batch = min(64, n)  # a dataset of fewer frames gives one smaller batch
dl = torch.utils.data.DataLoader(ds, batch_size=batch, shuffle=True, num_workers=0)
b = next(iter(dl))
res["checks"]["dataloader_batch"] = {"ok": tuple(b[key].shape) == (batch, 3, *ref["frames"].shape[1:3])
                                     and len(b["task"]) == batch, "shape": list(b[key].shape)}
st = ds.meta.stats[key]
res["checks"]["camera_stats"] = {"ok": tuple(st["mean"].shape) == (3, 1, 1),
                                 "mean": st["mean"].reshape(3).tolist()}
json.dump(res, open(out_path, "w"), indent=2)
"""

RRD_CHECK = r"""
import sys, json
import rerun as rr
rec = rr.dataframe.load_recording(sys.argv[1])
table = rec.view(index="frame_index", contents="/**").select().read_all()
json.dump({"rows": table.num_rows, "rerun": rr.__version__}, open(sys.argv[2], "w"))
"""


def build_env(env: Path) -> dict:
    """Create (once) the lerobot environment; returns what it holds."""
    stamp = env / ".dirigent-interop.json"
    if stamp.exists():
        return json.loads(stamp.read_text())
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", str(env)], check=True)
    py = env / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # the project's site-packages after the environment's own: torch, numpy, pyarrow come from there
    Path(site, "dirigent_project_site.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, "--no-deps", LEROBOT, TORCHVISION], check=True)
    subprocess.run([*pip, *DEPS], check=True)
    Path(site, "zz_torchvision_cpu_shim.pth").write_text(SHIM)
    names = [
        "lerobot",
        "torch",
        "torchvision",
        "datasets",
        "huggingface_hub",
        "pandas",
        "pyarrow",
        "rerun-sdk",
    ]
    versions = subprocess.run(
        [
            str(py),
            "-c",
            f"import importlib.metadata as m, json; print(json.dumps({{p: m.version(p) for p in {names}}}))",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    info = {"versions": json.loads(versions), "build_s": round(time.perf_counter() - t0, 1)}
    stamp.write_text(json.dumps(info, indent=2))
    return info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--env", type=Path, default=Path(".venv-lerobot"), help="lerobot environment (built once)"
    )
    ap.add_argument("--out", type=Path, default=Path("outputs/lerobot_interop"))
    ap.add_argument("--json", type=Path, default=None, help="also copy the result here")
    ap.add_argument("--participants", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/lerobot_interop/")
    args = ap.parse_args(argv)
    if args.participants < 2:
        ap.error("--participants: at least 2 (the checks select episode 1 and read its neighbours)")

    from dirigent.cli import main as cli
    from dirigent.data import load_meta
    from dirigent.utils.device import cpu_info

    args.out.mkdir(parents=True, exist_ok=True)
    env = build_env(args.env.resolve())
    print(f"lerobot environment {args.env}: {env['versions']}")
    data = (args.out / "sim").resolve()
    if not (data / "meta" / "info.json").exists():
        rc = cli(
            [
                "sim",
                "record",
                "--out",
                str(data),
                "--participants",
                str(args.participants),
                "--recordings",
                "1",
                "--seconds",
                str(args.seconds),
                "--resolution",
                str(args.resolution),
            ]
        )
        if rc:
            return rc
    check_rc = cli(["data", "check", str(data)])
    meta = load_meta(data)
    frames = np.stack([meta.image(i) for i in range(meta.n_frames)])
    ref = args.out / "reference.npz"
    np.savez(
        ref,
        frames=frames,
        actions=meta.read_column("action"),
        key=meta.image_key,
        task=meta.tasks[0],
        first1=meta.episodes[1]["dataset_from_index"],
        len1=meta.episodes[1]["length"],
    )

    py = args.env.resolve() / "bin" / "python"
    lr_env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result: dict = {
        "dataset": str(data),
        "frames": meta.n_frames,
        "episodes": meta.n_episodes,
        "resolution": args.resolution,
        "env": env,
        "cpu": cpu_info(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "data_check_ok": check_rc == 0,
    }
    with tempfile.TemporaryDirectory() as elsewhere:  # not the dataset's folder, not the repo
        lr_env["HF_DATASETS_CACHE"] = str(Path(elsewhere, "hf_datasets_cache"))
        lr_env["HF_LEROBOT_HOME"] = str(Path(elsewhere, "lerobot_home"))
        check_py, out_json = Path(elsewhere, "check.py"), Path(elsewhere, "check.json")
        check_py.write_text(CHECK)
        proc = subprocess.run(
            [str(py), str(check_py), str(data), str(ref.resolve()), str(out_json)],
            cwd=elsewhere,
            env=lr_env,
            capture_output=True,
            text=True,
        )
        if proc.returncode:
            print(proc.stdout[-3000:], proc.stderr[-6000:], file=sys.stderr)
            result["lerobot_error"] = proc.stderr[-2000:]
        else:
            result.update(json.loads(out_json.read_text()))
        rrd_dir = (args.out / "rrd").resolve()
        t0 = time.perf_counter()
        viz = subprocess.run(
            [
                str(args.env.resolve() / "bin" / "lerobot-dataset-viz"),
                "--repo-id",
                "local/sim",
                "--root",
                str(data),
                "--episode-index",
                "0",
                "--save",
                "1",
                "--output-dir",
                str(rrd_dir),
                "--num-workers",
                "0",
            ],
            cwd=elsewhere,
            env=lr_env,
            capture_output=True,
            text=True,
        )
        rrd = rrd_dir / "local_sim_episode_0.rrd"
        viz_res: dict = {"ok": False, "seconds": round(time.perf_counter() - t0, 1), "rc": viz.returncode}
        if viz.returncode == 0 and rrd.exists():
            rrd_json = Path(elsewhere, "rrd.json")
            Path(elsewhere, "rrd.py").write_text(RRD_CHECK)
            rr_proc = subprocess.run(
                [str(py), str(Path(elsewhere, "rrd.py")), str(rrd), str(rrd_json)],
                cwd=elsewhere,
                env=lr_env,
                capture_output=True,
                text=True,
            )
            if rr_proc.returncode == 0:
                got = json.loads(rrd_json.read_text())
                viz_res.update(
                    got,
                    ok=got["rows"] == meta.episodes[0]["length"],
                    path=str(rrd),
                    megabytes=round(rrd.stat().st_size / 1e6, 2),
                )
            else:
                viz_res["error"] = rr_proc.stderr[-2000:]
        else:
            viz_res["error"] = viz.stderr[-2000:]
        result.setdefault("checks", {})["lerobot_dataset_viz_rrd"] = viz_res
    ok = check_rc == 0 and "lerobot_error" not in result and all(c["ok"] for c in result["checks"].values())
    result["ok"] = ok
    text = json.dumps(result, indent=2, default=str)
    (args.out / "lerobot_interop.json").write_text(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    for name, c in result["checks"].items():
        print(f"  {'ok  ' if c['ok'] else 'FAIL'} {name}")
    print(f"{'all checks passed' if ok else 'SOME CHECKS FAILED'}: {args.out / 'lerobot_interop.json'}")
    if args.record:  # the docs' results tables are generated from these records
        from dirigent.utils.records import command_line, write_record

        print(write_record("lerobot_interop", result, command_line(argv)))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
