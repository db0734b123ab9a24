"""Prove that the real lerobot loads a fresh `dirigent sim record` dataset (LeRobotDataset v3.0).

    .venv/bin/python benchmarks/lerobot_interop.py            # builds .venv-lerobot once (~1 min, PyPI)
    .venv/bin/python benchmarks/lerobot_interop.py --python /path/to/python3.12 --lerobot 0.7.1

1. Builds a separate virtual environment (`--env`, default .venv-lerobot, or .venv-lerobot-VERSION-pyX.Y for
   another `--lerobot` / `--python`) with lerobot (default 0.4.4, the newest that installs on Python 3.11)
   and its pure-Python dependencies, never PyPI's multi-GB CUDA build of torch:
   - with this project's Python (3.11), the environment sees the project's torch 2.13.0 CPU through a .pth
     file (compiled packages cannot be shared with another Python);
   - with another Python (`--python`; lerobot 0.5 and newer need 3.12), the project's torch build
     (torch==2.13.0+cpu) is installed first, from whatever index pip is configured with; where it is not
     there the build stops with pip's error, which the result (and a --record) keeps, and lerobot is not
     run; `--torch torch==2.13.0` opts into PyPI's CUDA build (several GB) instead. PyPI's torchvision
     0.28 is a CUDA build whose compiled ops do not load against CPU torch, so a second .pth skips its
     fake-op registrations (lerobot needs only torchvision's Python transforms).
   Either way the fields lerobot's `DatasetInfo` knows (read from its source, also when it could not be
   installed) are compared with the dataset's meta/info.json: lerobot 0.6+ warns `Unknown fields in
   DatasetInfo` for any other field and drops it when one of its tools rewrites the file.
2. Records a small simulated dataset with this project (`--participants` x `--seconds`, `--resolution` px)
   and checks it with `dirigent data check`.
3. In the lerobot environment, from another working directory, with HF_HUB_OFFLINE=1 and a scratch
   HF_DATASETS_CACHE: `LeRobotDataset("local/sim", root=DIR)`; every frame equals dirigent's decoded frame
   exactly; `task` is the task string; `delta_timestamps` gives the neighbouring frames' actions with padding
   at the episode's start; `episodes=[1]` selects one episode; a DataLoader batch of 64 (or of every frame,
   if fewer); the camera's stats; lerobot logs no `Unknown fields in DatasetInfo` warning.
4. `lerobot-dataset-viz --save 1` writes an .rrd, which rerun reads back (one row per frame).

Writes OUT/lerobot_interop.json (and --json, if given); exit code 1 if any check fails.
"""

from __future__ import annotations

import argparse
import ast
import importlib.metadata
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "0")

DEFAULT_LEROBOT = "0.4.4"
TORCHVISION = "torchvision==0.28.0"  # the release built against torch 2.13.0
DEPS = [  # lerobot 0.4.4's, pinned to what it was checked with (newer ones resolve their own)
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
import importlib.metadata, json, logging, sys, time
import numpy as np, torch
root, ref_path, out_path = sys.argv[1:4]
ref = np.load(ref_path)
class Catch(logging.Handler):  # what lerobot logs while it opens and reads the dataset
    def __init__(self):
        super().__init__(logging.WARNING)
        self.seen = []
    def emit(self, record):
        self.seen.append(record.getMessage())
catch = Catch()
logging.getLogger().addHandler(catch)
from lerobot.datasets.lerobot_dataset import LeRobotDataset
res = {"lerobot": importlib.metadata.version("lerobot"), "python": sys.version.split()[0], "checks": {}}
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
unknown = [m for m in catch.seen if "Unknown fields" in m]
res["checks"]["no_unknown_fields_warning"] = {"ok": not unknown, "warnings": unknown[:3]}
json.dump(res, open(out_path, "w"), indent=2)
"""

RRD_CHECK = r"""
import sys, json
import rerun as rr
if hasattr(rr, "dataframe"):  # rerun-sdk up to 0.2x
    rec = rr.dataframe.load_recording(sys.argv[1])
    rows = rec.view(index="frame_index", contents="/**").select().read_all().num_rows
else:  # rerun-sdk 0.4x: chunks (its DataFrame reader needs datafusion, which lerobot does not install)
    from rerun.chunk import RrdReader
    frames = set()
    for chunk in RrdReader(sys.argv[1]).stream():
        if "frame_index" in chunk.timeline_names:
            frames.update(chunk.to_record_batch().column("frame_index").to_pylist())
    rows = len(frames)
json.dump({"rows": rows, "rerun": rr.__version__}, open(sys.argv[2], "w"))
"""


class EnvError(RuntimeError):
    """The lerobot environment could not be built; the message holds the pip command and its error."""


def _python_version(python: str | Path) -> str:
    return subprocess.run(
        [str(python), "-c", "import sys; print('.'.join(map(str, sys.version_info[:3])))"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()


def _pip(py: Path, args: list[str]) -> None:
    cmd = [str(py), "-m", "pip", "install", "--disable-pip-version-check", *args]  # not -q: its explanations
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        out = (proc.stdout + "\n" + proc.stderr).splitlines()  # pip explains a conflict on stdout
        skip = ("WARNING: Location", "[notice]", "Looking in")  # where pip looks: machine-specific
        lines = [ln for ln in out if ln.strip() and not ln.startswith(skip)]
        raise EnvError(f"pip install {' '.join(args)}: exit {proc.returncode}: " + "\n".join(lines[-12:]))


def _make_venv(python: str | Path, env: Path) -> Path:
    """Create the environment; returns its site-packages folder."""
    subprocess.run([str(python), "-m", "venv", str(env)], check=True)
    site = subprocess.run(
        [str(env / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return Path(site)


def _versions(py: Path) -> dict[str, str]:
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
    code = f"import importlib.metadata as m, json; print(json.dumps({{p: m.version(p) for p in {names}}}))"
    return json.loads(
        subprocess.run([str(py), "-c", code], check=True, capture_output=True, text=True).stdout
    )


def build_env(
    env: Path, python: str | Path = sys.executable, lerobot: str = DEFAULT_LEROBOT, torch: str | None = None
) -> dict:
    """Create (once) the lerobot environment of `lerobot` on `python`; returns what it holds. `torch`: the
    pip requirement of torch on another Python (default: the project's own build). Raises EnvError where pip
    cannot install it (the environment is then left without its stamp)."""
    stamp = env / ".dirigent-interop.json"
    version = _python_version(python)
    if stamp.exists():
        info = json.loads(stamp.read_text())
        built = (
            info.get("lerobot", DEFAULT_LEROBOT),
            info.get("python", version),
            info.get("torch_requirement"),
        )
        if built != (lerobot, version, torch):
            raise EnvError(
                f"{env}: built for lerobot {built[0]} on Python {built[1]} (torch requirement {built[2]}); "
                "choose another --env"
            )
        return info
    t0 = time.perf_counter()
    site = _make_venv(python, env)
    py = env / "bin" / "python"
    if version.split(".")[:2] == [str(v) for v in sys.version_info[:2]]:
        if torch:
            raise EnvError(
                f"--torch {torch}: only for another --python (this one shares the project's torch)"
            )
        # the project's site-packages after the environment's own: torch, numpy, pyarrow come from there
        Path(site, "dirigent_project_site.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    else:
        # Another Python cannot share compiled packages: the project's own torch build first, so that
        # nothing below pulls PyPI's CUDA build (torch + nvidia-* libraries, several GB).
        _pip(py, [torch or f"torch=={importlib.metadata.version('torch')}"])
    if lerobot == DEFAULT_LEROBOT:
        _pip(py, ["--no-deps", f"lerobot=={lerobot}", TORCHVISION])
        _pip(py, DEPS)
    else:
        _pip(py, ["--no-deps", TORCHVISION])
        _pip(py, [f"lerobot[dataset,viz]=={lerobot}"])
    Path(site, "zz_torchvision_cpu_shim.pth").write_text(SHIM)
    info = {
        "lerobot": lerobot,
        "python": version,
        "torch_requirement": torch,
        "versions": _versions(py),
        "build_s": round(time.perf_counter() - t0, 1),
    }
    stamp.write_text(json.dumps(info, indent=2))
    return info


def info_fields(source: Path) -> list[str] | None:
    """The fields of lerobot's `DatasetInfo` (lerobot/datasets/utils.py) in an installed lerobot (a
    site-packages folder) or a lerobot wheel; None where it has no such class (lerobot 0.4 reads a dict)."""
    rel = "lerobot/datasets/utils.py"
    if source.suffix == ".whl":
        with zipfile.ZipFile(source) as z:
            text = z.read(rel).decode() if rel in z.namelist() else None
    else:
        text = (source / rel).read_text() if (source / rel).is_file() else None
    if text is None:
        return None
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef) and node.name == "DatasetInfo":
            return sorted(
                n.target.id
                for n in node.body
                if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
            )
    return None


def lerobot_source(env: Path, python: str | Path, lerobot: str, scratch: Path) -> Path | None:
    """Where lerobot's source is: the environment's site-packages, else (the build failed) its wheel,
    downloaded alone (`pip download --no-deps`, a few MB); None where neither is there."""
    for site in sorted(env.glob("lib/python*/site-packages")):
        if (site / "lerobot").is_dir():
            return site
    if (env / ".dirigent-interop.json").exists():  # built (or a stand-in) without lerobot's source
        return None
    cmd = [str(python), "-m", "pip", "download", "-q", "--no-deps", "-d", str(scratch), f"lerobot=={lerobot}"]
    if subprocess.run(cmd, capture_output=True, text=True).returncode:
        return None
    return next(iter(sorted(scratch.glob(f"lerobot-{lerobot}-*.whl"))), None)


def fields_check(fields: list[str], info_json: Path, lerobot: str) -> dict:
    """Our meta/info.json against the fields lerobot's DatasetInfo knows (the ones it does not know it warns
    about, and drops when it rewrites the file)."""
    ours = sorted(json.loads(info_json.read_text()))
    unknown = [k for k in ours if k not in fields]
    return {"ok": not unknown, "unknown": unknown, "fields": ours, "source": f"lerobot {lerobot} DatasetInfo"}


def run_lerobot(env: Path, data: Path, ref: Path, episode0_length: int, rrd_dir: Path) -> dict:
    """The lerobot side, from another working directory, offline: CHECK, then lerobot-dataset-viz and
    RRD_CHECK. Returns CHECK's result (or `lerobot_error`) with the viz check among its checks."""
    py = env / "bin" / "python"
    lr_env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result: dict = {}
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
        t0 = time.perf_counter()
        viz = subprocess.run(
            [
                str(env / "bin" / "lerobot-dataset-viz"),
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
                    ok=got["rows"] == episode0_length,
                    path=str(rrd),
                    megabytes=round(rrd.stat().st_size / 1e6, 2),
                )
            else:
                viz_res["error"] = rr_proc.stderr[-2000:]
        else:
            viz_res["error"] = viz.stderr[-2000:]
        result.setdefault("checks", {})["lerobot_dataset_viz_rrd"] = viz_res
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--env",
        type=Path,
        default=None,
        help="lerobot environment (built once; default .venv-lerobot, else .venv-lerobot-VERSION-pyX.Y)",
    )
    ap.add_argument(
        "--python", default=sys.executable, help="the interpreter the lerobot environment runs on"
    )
    ap.add_argument("--lerobot", default=DEFAULT_LEROBOT, help="the lerobot version to check")
    ap.add_argument(
        "--torch",
        default=None,
        help="with --python: the torch requirement to install there instead of the project's CPU build, e.g. "
        "torch==2.13.0 (PyPI's CUDA build with its nvidia-* libraries: several GB) where no CPU build exists",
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
    python_version = _python_version(args.python)
    default = args.lerobot == DEFAULT_LEROBOT and python_version.split(".")[:2] == list(
        map(str, sys.version_info[:2])
    )
    tag = f"lerobot-{args.lerobot}-py{'.'.join(python_version.split('.')[:2])}"
    env_dir = (args.env or Path(".venv-lerobot" if default else f".venv-{tag}")).resolve()
    env: dict | None = None
    env_error: str | None = None
    try:
        env = build_env(env_dir, args.python, args.lerobot, args.torch)
        print(f"lerobot environment {env_dir}: {env['versions']}")
    except EnvError as e:
        env_error = str(e)
        print(f"lerobot {args.lerobot} on Python {python_version} cannot be installed: {e}", file=sys.stderr)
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
    if env_error is not None:
        # lerobot cannot run: say so (nothing of it was checked) and what pip answered
        result.update(lerobot=args.lerobot, python=python_version, env_error=env_error, checks={})
    else:
        result.update(
            run_lerobot(env_dir, data, ref, meta.episodes[0]["length"], (args.out / "rrd").resolve())
        )
    with tempfile.TemporaryDirectory() as scratch:
        source = lerobot_source(env_dir, args.python, args.lerobot, Path(scratch))
        fields = info_fields(source) if source is not None else None
        if fields is not None:
            check = fields_check(fields, data / "meta" / "info.json", args.lerobot)
            result.setdefault("checks", {})["info_json_fields_known"] = check
    ok = (
        check_rc == 0
        and "lerobot_error" not in result
        and env_error is None
        and all(c["ok"] for c in result["checks"].values())
    )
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

        print(write_record("lerobot_interop", result, command_line(argv), name=None if default else tag))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
