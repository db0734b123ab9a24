"""`dirigent demo` end to end at a tiny budget: record, train, evaluate, report; a rerun reuses everything."""

from __future__ import annotations

import json

from dirigent.cli import main


def test_demo_writes_the_report_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--participants", "2", "--seconds", "4", "--resolution", "64",
            "--preset", "tiny", "--epochs", "1", "--train-minutes", "5", "--report-frames", "2",
            "--steps", "12"]
    assert main(argv) == 0
    report = out / "report"
    for name in ("index.html", "metrics.md", "metrics.json", "frames.png", "trajectory.png"):
        assert (report / name).stat().st_size > 0, name
    groups = json.loads((report / "metrics.json").read_text())["groups"]
    seen = groups["ours: held-out frames of seen people"]
    unseen = groups["ours: unseen person (participant-01)"]
    assert seen["n_frames"] > 0 and unseen["n_frames"] > 0
    for g in (seen, unseen):
        assert set(g["axis_error_m"]) == {"x", "y", "z"} and g["joint_mse"] >= 0
    page = (report / "index.html").read_text()
    assert "unseen person (participant-01)" in page and "paper: DIRI fold 10" in page
    assert "report:" in capsys.readouterr().out
    plan = json.loads((out / "plan.json").read_text())
    assert (plan["preset"], plan["recipe"], plan["steps"]) == ("tiny", "cpu", 12) and plan["cpu"]["isa"]
    state = json.loads((out / "run/checkpoints/last/training_state/training_state.json").read_text())
    steps = state["training_state"]["step"]  # one epoch of the few frames, at most the 12 steps asked
    assert 0 < steps <= 12 and state["ema_updates"] == steps  # the cpu recipe trains with EMA

    # A rerun finds the recording and the finished training and only re-evaluates.
    weights = out / "run" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    mtime = weights.stat().st_mtime
    assert main(argv) == 0
    assert weights.stat().st_mtime == mtime


def test_calibration_times_the_chosen_preset_and_recipe():
    from dirigent.demo import calibrate, choose_preset

    plan = calibrate("tiny", "cpu", None, seconds=0.5)
    assert plan["batch_size"] == 16 and plan["samples_per_s"] > 0 and plan["cpu"]["model"]
    assert choose_preset("paper") == "paper" and choose_preset("auto") in ("cpu", "paper")
