"""`dirigent demo` end to end at a tiny budget: record, train, evaluate, report; a rerun reuses everything."""

from __future__ import annotations

import json

from dirigent.cli import main


def test_demo_writes_the_report_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--participants", "2", "--seconds", "4", "--resolution", "64",
            "--preset", "tiny", "--epochs", "1", "--train-minutes", "5", "--report-frames", "2"]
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

    # A rerun finds the recording and the finished training and only re-evaluates.
    weights = out / "run" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    mtime = weights.stat().st_mtime
    assert main(argv) == 0
    assert weights.stat().st_mtime == mtime
