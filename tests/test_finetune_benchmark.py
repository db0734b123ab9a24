"""benchmarks/finetune.py at a tiny size: a tiny run fine-tuned two ways on a tiny recording of the ten
default people, each scored (seen, participant-09, new people) beside the run as it came."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "finetune.py"


@pytest.mark.slow
def test_finetune_tiny(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    from dirigent.cli import main

    data = tmp_path / "data"
    assert main(["sim", "record", "--out", str(data), "--participants", "10", "--recordings", "1",
                 "--seconds", "2", "--resolution", "64", "--camera-fps", "5"]) == 0  # fmt: skip
    run = tmp_path / "init"
    assert main(["train", "--data", str(data), "--out", str(run), "--preset", "tiny", "--max-steps", "2",
                 "--epochs", "1", "--no-calibrate", "--num-workers", "0",
                 "--val-frames", "0"]) == 0  # fmt: skip
    bench = runpy.run_path(str(BENCH))["main"]
    out = tmp_path / "ft"
    argv = ["--init-from", str(run), "--data", str(data), "--new", str(data), "--out", str(out),
            "--variants", "full,frozen", "--steps", "2", "--minutes", "1", "--record",
            "--", "--num-workers", "0", "--val-frames", "0"]  # fmt: skip
    assert bench(argv) == 0
    result = json.loads((out / "finetune.json").read_text())
    assert set(result["variants"]) == {"zero-shot", "full", "frozen"}
    for name in ("full", "frozen"):
        assert result["variants"][name]["steps"] == 2
    for v in result["variants"].values():
        s = v["scores"]
        assert s["participant-09"]["n_frames"] > 0 and s["new people (average)"]["n_people"] == 10
        assert set(s["seen people (held-out frames)"]["ratio"]) == {"x", "y", "z"}
    (record,) = (tmp_path / "results" / "finetune").glob("*.json")
    assert json.loads(record.read_text())["benchmark"] == "finetune"


@pytest.mark.slow
def test_wise_alpha_sweep_mixes_without_retraining_and_picks_by_its_rule(tmp_path, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    monkeypatch.setenv("DIRIGENT_RESULTS_DIR", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)  # the record's figure goes to docs/img/ of the working directory
    (tmp_path / "docs" / "img").mkdir(parents=True)
    from safetensors.torch import load_file

    from dirigent.cli import main

    data = tmp_path / "data"
    assert main(["sim", "record", "--out", str(data), "--participants", "10", "--recordings", "1",
                 "--seconds", "2", "--resolution", "64", "--camera-fps", "5"]) == 0  # fmt: skip
    tiny = ["--preset", "tiny", "--epochs", "1", "--no-calibrate", "--num-workers", "0", "--val-frames", "0"]
    init, run = tmp_path / "init", tmp_path / "ft"
    assert main(["train", "--data", str(data), "--out", str(init), "--max-steps", "2", *tiny]) == 0
    tune = ["--max-steps", "3", "--init-from", str(init), "--wise-ft", "0.5"]
    assert main(["train", "--data", str(data), "--out", str(run), *tune, *tiny]) == 0
    bench = runpy.run_path(str(BENCH.with_name("wise_alpha.py")))
    out = tmp_path / "sweep"
    argv = ["--run", str(run), "--init-from", str(init), "--data", str(data), "--new", str(data),
            "--alphas", "0.5,1", "--out", str(out), "--record"]  # fmt: skip
    assert bench["main"](argv) == 0
    weights = "checkpoints/last/pretrained_model/model.safetensors"
    half, saved = load_file(str(out / "alpha-0.5" / weights)), load_file(str(run / weights))
    assert all(bool((half[k] == saved[k]).all()) for k in saved)  # the mix training saved, bit for bit
    trained = load_file(str(run / "checkpoints/last/training_state/train_weights.safetensors"))  # no EMA
    full = load_file(str(out / "alpha-1" / weights))
    assert all(bool((full[k] == trained[k]).all()) for k in trained)
    assert any(bool((full[k] != saved[k]).any()) for k in saved)
    result = json.loads((out / "wise_alpha.json").read_text())
    assert result["alphas"]["0.5"] == json.loads(json.dumps(result["alphas"]["0.5"]))
    assert (out / "wise_alpha.png").stat().st_size > 0 and (tmp_path / "docs/img/wise_alpha.png").exists()
    (record,) = (tmp_path / "results" / "wise_alpha").glob("*.json")
    assert json.loads(record.read_text())["figures"]["chosen"] == result["chosen"]

    # the rule: the largest alpha within the tolerance of zero-shot on the new people, on every axis
    def scored(x: float) -> dict:
        return {"new people (average)": {"model_m": {"x": x, "y": 1.0, "z": 1.0}}}

    fake = {"zero-shot": scored(1.0), "alphas": {"0.3": scored(1.01), "0.6": scored(1.02), "1": scored(1.2)}}
    assert bench["choose"](fake, 0.03) == 0.6
    assert bench["choose"](fake, 0.0) is None
    with pytest.raises(FileNotFoundError, match="train_config.json: not there"):
        bench["mixed_run"](tmp_path / "data", init / "checkpoints" / "last", 0.5, tmp_path / "x")


def test_bodies_curve_reads_pretrain_summaries_and_draws_them(tmp_path, monkeypatch):
    bench = runpy.run_path(str(BENCH.with_name("bodies_curve.py")))

    def summary(folder: Path, bodies: int, depth: float) -> Path:
        row = {"model_m": {"x": depth, "y": 0.04, "z": 0.03}, "mean_pose_m": {"x": 0.07, "y": 0.13, "z": 0.1},
               "ratio": {"x": depth / 0.07, "y": 0.3, "z": 0.3}, "n_frames": 10}  # fmt: skip
        folder.mkdir()
        info = {"config": {"bodies": bodies, "seconds": 3000 / bodies, "recordings": 1, "batch_size": 16,
                           "preset": "small"}, "frames": 44000, "steps": 6000, "train_minutes": 36.0,
                "cpu": {"model": "test CPU", "isa": "AVX2"}, "date": "2026-12-21"}  # fmt: skip
        default = {f"participant-{i:02d}": row for i in range(10)}
        scores = {
            "default_people": default,
            "new_people_average": {**row, "n_people": 4},
            "new_people_seed": 13,
        }
        (folder / "summary.json").write_text(json.dumps({"info": info, "scores": scores}))
        return folder

    a, b = summary(tmp_path / "a", 150, 0.06), summary(tmp_path / "b", 400, 0.05)
    assert bench["main"]([str(b), str(a), "--png", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 0
    rows = bench["table"]([bench["point"](a), bench["point"](b)]).splitlines()
    assert rows[2].startswith("| 150 |") and "60 (0.86x)" in rows[2] and "50 (0.71x)" in rows[3]
    assert bench["main"]([str(tmp_path / "missing")]) == 2
