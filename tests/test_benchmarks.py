"""benchmarks/: the top level holds only maintained benchmarks, each answers --help and can write a results
record (--record). Each runs its real code at a tiny size somewhere: sim_fps, learning_curve, new_person,
dataset_layout and lerobot_interop (its lerobot environment stubbed) here; model_speed in
tests/models/test_speed_benchmark.py, imitate_speed in tests/inference/test_imitate.py, finetune in
tests/test_finetune_benchmark.py, imitate_soak in tests/inference/test_stream_faults.py, `dirigent
pretrain` (which replaced pretrain_bodies) in tests/test_pretrain.py, and retarget_fair here (BlazePose
stubbed)."""

from __future__ import annotations

import json
import math
import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
MAINTAINED = {
    "sim_fps",
    "model_speed",
    "imitate_speed",
    "learning_curve",
    "lerobot_interop",
    "dataset_layout",
    "new_person",
    "imitate_soak",
    "finetune",
    "retarget_fair",
    "wise_alpha",
    "bodies_curve",
    "render_profile",
    "sim_floors",
    "deploy_check",
}
RECORDS = MAINTAINED - {"render_profile"}  # a profile printed for whoever works on the render, no record


def test_top_level_holds_only_maintained_benchmarks():
    assert {p.stem for p in BENCHMARKS.glob("*.py")} == MAINTAINED
    for p in (BENCHMARKS / "research").glob("*.py"):
        assert p.read_text().startswith("# Research diagnostic: docs/"), f"{p}: first line names its note"


@pytest.mark.parametrize("name", sorted(MAINTAINED))
def test_benchmark_help(name):
    run = subprocess.run(
        [sys.executable, str(BENCHMARKS / f"{name}.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert bool(re.search(r"--record\s", run.stdout)) == (name in RECORDS)


def test_sim_fps_tiny_writes_a_record(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)
    main = runpy.run_path(str(BENCHMARKS / "sim_fps.py"))["main"]
    assert main(["--participants", "1", "--seconds", "2", "--resolution", "64", "--record"]) == 0
    (path,) = (tmp_path / "results" / "sim_fps").glob("*.json")
    record = json.loads(path.read_text())
    assert record["benchmark"] == "sim_fps" and record["cpu"]["isa"] and record["figures"]
    assert "--participants 1" in record["command"]


def test_sim_floors_tiny_passes_against_itself_and_flags_a_moved_floor(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    mod = runpy.run_path(str(BENCHMARKS / "sim_floors.py"))
    tiny = ["--participants", "2", "--seconds", "3", "--resolution", "32", "--steps", "50"]
    tiny += ["--seeds", "0", "1"]
    assert mod["main"]([*tiny, "--out", str(tmp_path / "a"), "--record", "--record-name", "before"]) == 0
    (before,) = (tmp_path / "results" / "sim_floors").glob("*before.json")
    # The same code again (the datasets re-recorded in a new folder): every floor is where it was.
    assert mod["main"]([*tiny, "--out", str(tmp_path / "b"), "--against", str(before)]) == 0
    old = json.loads(before.read_text())["figures"]["seeds"]
    moved = json.loads(json.dumps(old))
    moved[0]["floors_mm"]["unseen_person"]["x"] += 1e4  # far outside any spread of two tiny seeds
    (bad,) = mod["check"](moved, old)
    assert bad.startswith("seed 0 unseen_person x")


# --- the benchmarks that train, score or record, at a tiny size -------------------------------------------


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One intra-op thread: on a busy 2-core CPU two spinning threads make tiny steps many times slower."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def quiet_results(tmp_path, monkeypatch) -> Path:
    """No progress bars; records go to tmp_path/results (the benchmarks' --record)."""
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")  # before the benchmark's own setdefault: undone afterwards
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)
    return tmp_path / "results"


@pytest.fixture(scope="module")
def sim_data(tmp_path_factory) -> Path:
    """Two simulated people, one 3 s recording each at 64 px (~80 frames)."""
    from dirigent.cli import main

    out = tmp_path_factory.mktemp("bench") / "data"
    mp = pytest.MonkeyPatch()
    mp.setenv("DIRIGENT_PROGRESS", "0")
    try:
        assert main(["sim", "record", "--out", str(out), "--participants", "2", "--recordings", "1",
                     "--seconds", "3", "--resolution", "64"]) == 0  # fmt: skip
    finally:
        mp.undo()
    return out


def _record(results: Path, benchmark: str) -> dict:
    from dirigent.utils.records import read_records

    (record,) = read_records(results)[benchmark]
    assert record["benchmark"] == benchmark and record["cpu"]["isa"] and "git_commit" in record
    return record


def _table(results: Path, name: str) -> str:
    """The docs' results table `name` rendered from the records under `results`."""
    from dirigent.docs_tables import TABLES
    from dirigent.utils.records import read_records

    return TABLES[name](read_records(results))


def _real(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def test_learning_curve_tiny(sim_data, quiet_results, tmp_path, monkeypatch):
    """Two chunks of one variant (the second resumes the first's run), each evaluated on every held-out frame
    of the seen people and of the unseen one; the mean-pose and pose-oracle references; a rerun finds the
    chunks done; --replot. The pose oracle (sim/difficulty's MLP, tested in tests/sim) fits 50 steps instead
    of 2000: its four fits would be most of this test's minute."""
    from dirigent.sim import difficulty

    real_oracle = difficulty.OracleConfig
    monkeypatch.setattr(difficulty, "OracleConfig", lambda: real_oracle(steps=50))
    main = runpy.run_path(str(BENCHMARKS / "learning_curve.py"))["main"]
    out = tmp_path / "lc"
    argv = ["--out", str(out), "--data", str(sim_data), "--variants", "small:2", "--chunks", "2",
            "--eval-frames", "1000", "--record"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "learning_curve.json").read_text())
    assert result["split"] == "person=participant-01+random" and result["cpu"]["isa"]
    assert result["definitions"]["small"] == {"preset": "small", "recipe": "cpu", "steps": 2}
    points = result["variants"]["small"]
    assert [p["step"] for p in points] == [1, 2]
    assert 0 < points[0]["minutes"] < points[1]["minutes"] and all(p["samples_per_s"] > 0 for p in points)
    for p in points:
        assert p["seen"]["n_frames"] > 0 and p["unseen"]["n_frames"] > p["seen"]["n_frames"]
        for group in (p["seen"], p["unseen"]):
            assert set(group["axis_mm"]) == set("xyz")
            assert all(_real(v) and v > 0 for v in group["axis_mm"].values())
            assert _real(group["joint_mse"]) and _real(group["arm_joint_mse"])
    refs = result["references"]
    assert set(refs) == {f"{k}: {g}" for k in ("mean pose", "pose-oracle floor") for g in ("seen", "unseen")}
    assert all(_real(v) and v >= 0 for ref in refs.values() for v in ref.values())
    # the unseen person's floor is the 2D + depth oracle's, not the 2D-only row the demo's report adds
    from dirigent.data import load_meta
    from dirigent.demo import _oracle_groups

    rows = _oracle_groups(sim_data, load_meta(sim_data), out / "runs" / "small", "participant-01")
    floor = rows["reference, pose-oracle floor (MLP): unseen person (participant-01)"]["axis_error_m"]
    assert refs["pose-oracle floor: unseen"] == pytest.approx({a: 1000 * floor[a] for a in "xyz"})
    assert (out / "learning_curve.png").stat().st_size > 10_000
    record = _record(quiet_results, "learning_curve")
    assert record["figures"]["variants"] == result["variants"] and "--variants small:2" in record["command"]
    # a rerun continues where it stopped: both chunks are done, nothing trains again
    assert main(argv) == 0
    again = json.loads((out / "learning_curve.json").read_text())["variants"]["small"]
    assert [p["step"] for p in again] == [1, 2]
    (out / "learning_curve.png").unlink()
    assert main(["--out", str(out), "--replot"]) == 0 and (out / "learning_curve.png").exists()


@pytest.fixture(scope="module")
def tiny_run(sim_data, tmp_path_factory) -> Path:
    """A tiny run trained two steps on sim_data (random split)."""
    from dirigent.cli import main

    run = tmp_path_factory.mktemp("bench") / "run"
    mp = pytest.MonkeyPatch()
    mp.setenv("DIRIGENT_PROGRESS", "0")
    try:
        assert main(["train", "--data", str(sim_data), "--out", str(run), "--preset", "tiny",
                     "--max-steps", "2", "--epochs", "1", "--no-calibrate", "--num-workers", "0",
                     "--val-frames", "0"]) == 0  # fmt: skip
    finally:
        mp.undo()
    return run


def test_new_person_tiny(tiny_run, quiet_results, tmp_path):
    """One new person built with Anny (a dependency; phenotype seed 7), recorded 2 s at 64 px, every frame
    predicted by `Imitator.from_pretrained(run)` and scored against the mean pose of the run's training
    frames. Anny's first use on a machine builds its cache (~90 s, once; tests/sim builds a person too)."""
    main = runpy.run_path(str(BENCHMARKS / "new_person.py"))["main"]
    out = tmp_path / "np"
    argv = ["--run", str(tiny_run), "--out", str(out), "--seed", "7", "--count", "1", "--recordings", "1",
            "--seconds", "2", "--resolution", "64", "--record"]  # fmt: skip
    assert main(argv) == 0
    from dirigent.data import load_meta

    meta = load_meta(out / "data")
    assert meta.image(0).shape == (64, 64, 3) and len(list((out / "participants").glob("*.npz"))) == 1
    result = json.loads((out / "new_person.json").read_text())
    assert result["run"] == str(tiny_run) and result["seed"] == 7 and result["frames_per_s"] > 0
    ((name, row),) = result["people"].items()
    assert name.startswith("newperson-s7") and row["frames"] == meta.n_frames > 10
    for key in ("ours_mm", "mean_pose_mm", "ratio"):
        assert set(row[key]) == set("xyz") and all(_real(v) and v > 0 for v in row[key].values())
    assert _real(row["arm_joint_mse"]) and row["arm_joint_mse"] > 0
    assert _record(quiet_results, "new_person")["figures"] == result
    assert name in _table(quiet_results, "new-person")


def _baseline_in_clone(commit: str) -> bool:
    git = ["git", "-C", str(BENCHMARKS.parent), "cat-file", "-e", f"{commit}^{{commit}}"]
    run = subprocess.run(git, capture_output=True)
    return run.returncode == 0


@pytest.mark.slow
def test_dataset_layout_tiny(quiet_results, tmp_path, monkeypatch):
    """The whole benchmark on one 2 s recording at 64 px, one round of one training step: the baseline
    commit is checked out in a git worktree of this clone (CI's fresh clone has the history) and records the
    frames as files; this checkout's `data upgrade` embeds them in a copy; the JPEG bytes are compared; each
    layout's code builds its cache, loads and trains; the worktree is gone afterwards. Six subprocesses (each
    imports torch) make most of its time."""
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # the subprocesses' torch: one thread, as in this process
    main = runpy.run_path(str(BENCHMARKS / "dataset_layout.py"))["main"]
    baseline = "32b5adf"
    if not _baseline_in_clone(baseline):
        pytest.skip(f"baseline commit {baseline} not in this clone (shallow?): git fetch --unshallow")
    out = tmp_path / "dl"
    argv = ["--baseline", baseline, "--out", str(out), "--participants", "1", "--seconds", "2",
            "--resolution", "64", "--steps", "1", "--rounds", "1", "--record"]  # fmt: skip
    assert main(argv) == 0
    git = ["git", "-C", str(BENCHMARKS.parent), "worktree", "list"]
    worktrees = subprocess.run(git, capture_output=True, text=True, check=True).stdout
    assert str(out) not in worktrees and not (out / "baseline_src").exists()
    result = json.loads((out / "dataset_layout.json").read_text())
    assert result["same_frames"] is True and result["frames"] > 10 and result["jpeg_bytes"] > 0
    files, embedded = result["layouts"]["files"], result["layouts"]["embedded"]
    assert files["images_bytes"] > 0 and embedded["images_bytes"] == 0
    assert embedded["data_bytes"] > files["data_bytes"] and result["jpeg_bytes"] > files["data_bytes"]
    assert result["growth_bytes"] == embedded["total_bytes"] - files["total_bytes"]
    for layout in (files, embedded):
        assert len(layout["timings"]) == 1
        for k in ("cache_s", "loader_sps", "train_s", "train_samples_per_s"):
            assert _real(layout[f"median_{k}"]) and layout[f"median_{k}"] > 0
    assert _record(quiet_results, "dataset_layout")["figures"] == result
    table = _table(quiet_results, "dataset-layout")
    assert "| embedded |" in table and "| files |" in table


# A stand-in for the lerobot environment (its python and lerobot-dataset-viz), used by the test below. The
# "checks" compare the reference with the dataset as dirigent reads it, so what our side prepares is checked.
STUB_PYTHON = r"""
import json, os, sys
from pathlib import Path
import numpy as np
from dirigent.data import load_meta
if os.environ.get("STUB_LEROBOT_FAILS"):
    sys.exit("lerobot: stub failure")
script = Path(sys.argv[1]).name
if script == "check.py":
    root, ref_path, out_path = sys.argv[2:5]
    assert Path.cwd() != Path(root) and os.environ["HF_HUB_OFFLINE"] == "1"
    meta, ref = load_meta(root), np.load(ref_path)
    frames = np.stack([meta.image(i) for i in range(meta.n_frames)])
    ep1 = meta.episodes[1]
    checks = {
        "frames_equal": {"ok": bool(np.array_equal(frames, ref["frames"]))},
        "task_is_string": {"ok": str(ref["task"]) == meta.tasks[0]},
        "actions_equal": {"ok": bool(np.array_equal(np.stack(meta.read_column("action")), ref["actions"]))},
        "delta_timestamps_and_episodes": {"ok": (int(ref["first1"]), int(ref["len1"]))
                                          == (ep1["dataset_from_index"], ep1["length"])},
        "dataloader_batch": {"ok": str(ref["key"]) == meta.image_key},
        "camera_stats": {"ok": True},
    }
    res = {"lerobot": "stub", "open_s": 0.25, "read_all_s": 0.5, "frames": meta.n_frames,
           "episodes": meta.n_episodes, "checks": checks}
    Path(out_path).write_text(json.dumps(res))
elif script == "rrd.py":
    Path(sys.argv[3]).write_text(json.dumps({"rows": int(Path(sys.argv[2]).read_text()), "rerun": "stub"}))
else:
    sys.exit(f"stub python: unexpected {sys.argv}")
"""
STUB_VIZ = r"""
import sys
from pathlib import Path
from dirigent.data import load_meta
a = sys.argv[1:]
root, out = Path(a[a.index("--root") + 1]), Path(a[a.index("--output-dir") + 1])
ep = a[a.index("--episode-index") + 1]
out.mkdir(parents=True, exist_ok=True)
(out / f"local_sim_episode_{ep}.rrd").write_text(str(load_meta(root).episodes[int(ep)]["length"]))
"""


def _stub_lerobot_env(env: Path) -> None:
    env.joinpath("bin").mkdir(parents=True)
    for name, code in (("python", STUB_PYTHON), ("lerobot-dataset-viz", STUB_VIZ)):
        (env / f"{name}.py").write_text(code)
        exe = env / "bin" / name
        exe.write_text(f'#!/bin/sh\nexec "{sys.executable}" "{env / f"{name}.py"}" "$@"\n')
        exe.chmod(0o755)
    # build_env finds its stamp and installs nothing
    (env / ".dirigent-interop.json").write_text(json.dumps({"versions": {"lerobot": "stub"}, "build_s": 0.0}))


def test_lerobot_interop_our_side_tiny(quiet_results, tmp_path, monkeypatch):
    """Everything on this project's side at a tiny size (2 people x 2 s, 64 px): the recording, `data
    check`, the reference the lerobot side compares with, the calls into the environment, the verdict, the
    JSON, the record and its docs table. Not in CI: the lerobot environment itself (`build_env` pip-installs
    lerobot 0.4.4 and its dependencies from PyPI, ~1 min and network), so its python and lerobot-dataset-viz
    are stubs here; the lerobot side (the CHECK and RRD_CHECK scripts) is only compiled. Run the benchmark
    itself for the real check."""
    ns = runpy.run_path(str(BENCHMARKS / "lerobot_interop.py"))
    for name in ("CHECK", "RRD_CHECK"):
        compile(ns[name], name, "exec")
    env = tmp_path / "lerobot-env"
    _stub_lerobot_env(env)
    out = tmp_path / "li"
    argv = ["--env", str(env), "--out", str(out), "--participants", "2", "--seconds", "2",
            "--resolution", "64", "--record"]  # fmt: skip
    assert ns["main"](argv) == 0
    result = json.loads((out / "lerobot_interop.json").read_text())
    assert result["ok"] is True and result["data_check_ok"] is True
    assert result["env"]["versions"]["lerobot"] == "stub"
    assert result["episodes"] == 2 and result["resolution"] == 64 and result["frames"] > 20
    assert set(result["checks"]) == {"frames_equal", "task_is_string", "actions_equal",
                                     "delta_timestamps_and_episodes", "dataloader_batch", "camera_stats",
                                     "lerobot_dataset_viz_rrd"}  # fmt: skip
    assert all(c["ok"] for c in result["checks"].values()), result["checks"]
    rrd = result["checks"]["lerobot_dataset_viz_rrd"]
    assert rrd["rows"] > 10 and rrd["path"] == str((out / "rrd" / "local_sim_episode_0.rrd").resolve())
    ref = np.load(out / "reference.npz")
    assert ref["frames"].shape == (result["frames"], 64, 64, 3) and ref["frames"].dtype == np.uint8
    assert _record(quiet_results, "lerobot_interop")["figures"] == result
    assert "| 7 of 7 |" in _table(quiet_results, "lerobot-interop")
    # a failure on the lerobot side fails the run (the dataset is kept: not recorded again)
    monkeypatch.setenv("STUB_LEROBOT_FAILS", "1")
    assert ns["main"](argv[:-1]) == 1
    failed = json.loads((out / "lerobot_interop.json").read_text())
    assert failed["ok"] is False and "stub failure" in failed["lerobot_error"]
    with pytest.raises(SystemExit):
        ns["main"](["--env", str(env), "--out", str(out), "--participants", "1"])


def test_retarget_fair_tiny(quiet_results, tmp_path, monkeypatch):
    """Fit on p1 of a tiny dataset, score its p2 and two people of another (a stubbed detector whose world
    landmarks follow the frames), cached detections, the record and its docs table."""
    import importlib.util

    import dirigent.data.detect_poses as dp

    spec = importlib.util.spec_from_file_location(
        "tinyrun_rf", Path(__file__).parent / "training" / "tinyrun.py"
    )
    tinyrun = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tinyrun)
    data = tinyrun.write_learnable_dataset(tmp_path / "data")
    new = tinyrun.write_learnable_dataset(tmp_path / "new", seed=1, people=("new-a", "new-b"))
    calls = []

    def fake_blazepose(env=dp.DEFAULT_ENV):
        def detect(frames):
            calls.append(len(frames))
            rng = np.random.default_rng(len(calls))
            kp = rng.uniform(0.2, 0.8, (len(frames), 17, 3)).astype(np.float32)
            world = rng.normal(0.0, 0.05, (len(frames), 17, 3)).astype(np.float32)
            return kp, world + frames.reshape(len(frames), -1).mean(axis=1)[:, None, None] / 2550.0

        return detect

    monkeypatch.setattr(dp, "blazepose", fake_blazepose)
    main = runpy.run_path(str(BENCHMARKS / "retarget_fair.py"))["main"]
    out = tmp_path / "rf"
    argv = ["--data", str(data), "--new", str(new), "--out", str(out), "--unseen", "p2", "--model", "none"]
    assert main([*argv, "--record"]) == 0
    assert len(calls) == 8  # every episode of both datasets once
    result = json.loads((out / "retarget_fair.json").read_text())
    fair = result["rows"]["retarget_fair"]
    assert set(fair) == {"p2", "new-a", "new-b", "new people (average)"} and fair["p2"]["n_frames"] == 40
    hist = result["rows"]["retarget (historic: one gain, first 3 s calibrate)"]
    assert hist["p2"]["n_frames"] == 20  # two recordings of 20 frames, each calibrates on its first half
    mean = result["rows"]["mean pose (training people)"]["p2"]
    assert mean["ratio"] == {"x": 1.0, "y": 1.0, "z": 1.0}
    assert fair["p2"]["mean_pose_m"] == pytest.approx(mean["model_m"])  # the same frames, the same reference
    for row in result["rows"].values():
        for g in row.values():
            assert all(_real(v) and v > 0 for k in ("model_m", "mean_pose_m") for v in g[k].values())
    assert result["fits"]["retarget_fair"]["people"] == ["p1"] and result["detection"]["frames"] == 160
    assert result["verdict"] == {}  # no model row: nothing to compare
    assert _record(quiet_results, "retarget_fair")["figures"] == result
    assert "retarget_fair" in _table(quiet_results, "retarget-fair")
    assert main(argv) == 0 and len(calls) == 8  # a rerun reads the cached detections


def test_render_profile_splits_a_frame_into_its_stages():
    profile = runpy.run_path(str(BENCHMARKS / "render_profile.py"))["profile"]
    out = profile(64, 3)
    assert out["skin_faces"] > 0 and out["skin_vertices"] > 0
    assert all(out[k] > 0 for k in ("scene update", "draw", "draw, no person", "render()"))


def test_deploy_check_tiny_imitates_exports_and_records(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    from dirigent.cli import main as cli

    data, run = tmp_path / "data", tmp_path / "run"
    assert cli(["sim", "record", "--out", str(data), "--participants", "2", "--recordings", "1",
                "--seconds", "2", "--resolution", "32", "--camera-fps", "5"]) == 0  # fmt: skip
    assert cli(["train", "--data", str(data), "--out", str(run), "--preset", "tiny", "--max-steps", "2",
                "--epochs", "1", "--no-calibrate", "--num-workers", "0",
                "--val-frames", "0"]) == 0  # fmt: skip
    bench = runpy.run_path(str(BENCHMARKS / "deploy_check.py"))["main"]
    out = tmp_path / "deploy"
    argv = ["--run", str(run), "--data", str(data), "--person", "participant-01", "--frames", "6",
            "--out", str(out), "--no-hold", "--record"]  # fmt: skip
    assert bench(argv) == 0
    (path,) = (tmp_path / "results" / "deploy_check").glob("*.json")
    f = json.loads(path.read_text())["figures"]
    assert f["video"]["frames"] == 6 and f["imitate"]["frames"] == 6 and f["imitate"]["collision_check"]
    assert f["side_by_side"]["frames"] == 6 and (out / "side_by_side.png").is_file()
    assert f["onnx"]["within_bar"] and f["onnx"]["max_abs_diff_vs_torch"] < 1e-4
    with pytest.raises(ValueError, match="no frames of 'nobody'"):
        bench([*argv[:4], "--person", "nobody", "--out", str(tmp_path / "d2")])
