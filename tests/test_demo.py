"""`dirigent demo` end to end at a tiny budget: record, train, evaluate, report; a rerun reuses everything."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dirigent.cli import main


def test_demo_writes_the_report_and_resumes(tmp_path, monkeypatch, capsys):
    import numpy as np

    import dirigent.data.detect_poses as dp

    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    detected = []

    def fake_blazepose(env=dp.DEFAULT_ENV):  # BlazePose's outputs, varying with the frames
        def detect(frames):
            detected.append(len(frames))
            rng = np.random.default_rng(len(frames))
            kp = rng.uniform(0.2, 0.8, (len(frames), 17, 3)).astype(np.float32)
            world = rng.normal(0.0, 0.1, (len(frames), 17, 3)).astype(np.float32)
            return kp, world + frames.reshape(len(frames), -1).mean(axis=1)[:, None, None] / 2550.0

        return detect

    monkeypatch.setattr(dp, "blazepose", fake_blazepose)
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--participants", "2", "--recordings", "2", "--seconds", "4",
            "--camera-fps", "10", "--resolution", "64", "--retarget", "on",
            "--preset", "tiny", "--epochs", "1", "--train-minutes", "5", "--report-frames", "2",
            "--steps", "12", "--init-from", "none"]  # fmt: skip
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
    floor = groups["reference, pose-oracle floor (MLP): unseen person (participant-01)"]
    flat = groups["reference, pose oracle on 2D keypoints only (MLP): unseen person (participant-01)"]
    assert flat["n_frames"] == floor["n_frames"] == unseen["n_frames"] and flat != floor
    page = (report / "index.html").read_text()
    assert "unseen person (participant-01)" in page and "paper: DIRI fold 10" in page
    # the fair retargeting: fitted on participant-00's first recording, every frame of participant-01 scored
    fair = groups["retarget (fair, fitted on the one training people): unseen person (participant-01)"]
    assert fair["n_frames"] == unseen["n_frames"] and fair["joint_mse"] > 0
    assert json.loads((out / "retarget" / "fit.json").read_text())["people"] == ["participant-00"]
    assert len(detected) == 3 and "ours vs fair retargeting: x (depth)" in page  # 1 + 2 recordings
    assert "report:" in capsys.readouterr().out
    recorded = json.loads((out / "data/meta/sim_record.json").read_text())
    assert (recorded["recordings"], recorded["streams"]["camera_fps"]) == (2, 10.0)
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
    assert len(detected) == 3  # the retargeting row is cached too

    # --init-from: a demo fine-tunes that run; `auto` then means the run's preset (tiny), not a timed one.
    tuned = tmp_path / "tuned"
    argv2 = [a for a in argv[:-2] if a not in ("--preset", "tiny")]
    argv2[argv2.index(str(out))] = str(tuned)
    argv2[argv2.index("--steps") + 1] = "2"
    assert main([*argv2, "--init-from", str(out / "run"), "--freeze-image-encoder"]) == 0
    assert json.loads((tuned / "plan.json").read_text())["preset"] == "tiny"
    saved = json.loads((tuned / "run/train_config.json").read_text())
    assert saved["init_from"] == str(out / "run") and saved["freeze_image_encoder"] is True
    # the report scores the starting model as it came, on the same held-out frames, beside the fine-tune
    tuned_groups = json.loads((tuned / "report" / "metrics.json").read_text())["groups"]
    before = tuned_groups["pretrained, zero-shot: unseen person (participant-01)"]
    after = tuned_groups["ours: unseen person (participant-01)"]
    assert before["n_frames"] == after["n_frames"] == unseen["n_frames"]
    # the starting run scored on the tuned demo's split is the first demo's own evaluation
    assert before["axis_error_m"] == pytest.approx(unseen["axis_error_m"], rel=1e-5)


def test_calibration_times_the_chosen_preset_and_recipe():
    from dirigent.demo import calibrate, choose_preset

    plan = calibrate("tiny", "cpu", None, seconds=0.5)
    assert plan["batch_size"] == 16 and plan["samples_per_s"] > 0 and plan["cpu"]["model"]
    assert choose_preset("paper") == "paper" and choose_preset("auto") in ("cpu", "paper")


def test_auto_preset_takes_small_where_cpu_gets_too_few_epochs(monkeypatch):
    """`--preset auto` on a CPU: the cpu preset when its measured rate buys MIN_EPOCHS in the budget, else
    small (timed too); the plan records both timings and what was asked."""
    import dirigent.demo as demo

    monkeypatch.setattr("torch.cuda.is_available", lambda: False)
    timed = []

    def fake_calibrate(preset, recipe, batch_size, seconds=20.0, robot="nicol"):
        timed.append(preset)
        rate = rates[preset]
        return {"preset": preset, "recipe": recipe, "batch_size": 16, "samples_per_s": rate, "cpu": {}}

    monkeypatch.setattr(demo, "calibrate", fake_calibrate)
    cfg = demo.DemoConfig(train_minutes=22.0)
    n_train = 4786
    rates = {"cpu": 10.5, "small": 29.9}  # a first-generation Zen EPYC (README, "Speed")
    plan = demo.make_plan(cfg, n_train)
    assert plan["preset"] == "small" and timed == ["cpu", "small"] and plan["requested"] == "auto"
    assert plan["tried"][0]["epochs"] < demo.MIN_EPOCHS <= plan["epochs"]
    assert plan["steps"] == int(0.85 * 29.9 * 60 * 22 / 16)
    timed.clear()
    rates = {"cpu": 40.0, "small": 120.0}
    plan = demo.make_plan(cfg, n_train)
    assert plan["preset"] == "cpu" and timed == ["cpu"]
    timed.clear()
    plan = demo.make_plan(demo.DemoConfig(preset="cpu", train_minutes=1.0), n_train)
    assert plan["preset"] == "cpu" and timed == ["cpu"]  # a named preset is never swapped


def test_init_from_a_folder_without_a_preset_fails_before_recording(tmp_path):
    import pytest

    from dirigent.demo import DemoConfig, demo

    with pytest.raises(FileNotFoundError, match="train_config.json: not found.*--preset"):
        demo(DemoConfig(out=tmp_path / "demo", init_from=str(tmp_path / "nothing")))
    assert not (tmp_path / "demo" / "data").exists()


def test_the_demo_fine_tunes_the_shipped_model_of_its_robot(tmp_path, capsys):
    """`--init-from auto` (the default): nicol-sim for NICOL, g1-sim for its G1 (anywhere, and within
    FLOAT_TOLERANCE: then the model's own copy records), scratch for a robot no shipped model has; a model
    of another robot fails before anything is recorded."""
    import re
    import shutil

    import pytest

    from dirigent import pretrained
    from dirigent.demo import DemoConfig, _model_for_robot, _robot_of_model, demo

    assert _model_for_robot(DemoConfig()).init_from == "nicol-sim"
    assert _model_for_robot(DemoConfig(robot="nico")).init_from is None
    err = capsys.readouterr().err
    assert "no shipped model is pretrained for robot nico" in err and "pretrain --robot" not in err  # EMIL's
    g1 = tmp_path / "g1"
    shutil.copytree(pretrained.robot_copy("g1-sim"), g1)
    cfg = _model_for_robot(DemoConfig(robot=str(g1)))
    assert cfg.init_from == "g1-sim" and _robot_of_model(cfg).robot == str(g1)
    spec = g1 / "robot.yaml"
    text = spec.read_text()
    box = re.search(r"- (0\.\d{12,})\n", text.split("boxes:")[1]).group(1)  # a sim box's first corner
    spec.write_text(text.replace(f"- {box}\n", f"- {float(box) + 1e-12!r}\n", 1))
    assert _robot_of_model(cfg).robot == str(pretrained.robot_copy("g1-sim"))  # only the last digits differ
    spec.write_text(text.replace(f"- {box}\n", f"- {float(box) + 1e-3!r}\n", 1))  # another box: scratch
    assert _model_for_robot(DemoConfig(robot=str(g1))).init_from is None
    err = capsys.readouterr().err
    assert "g1-sim's robot 'g1'" in err and "differs in robot.yaml" in err  # says which file
    with pytest.raises(ValueError, match="--init-from nicol-sim was trained for another robot"):
        demo(DemoConfig(out=tmp_path / "demo", robot=str(g1), init_from="nicol-sim"))
    assert not (tmp_path / "demo" / "data").exists()


def test_a_fine_tune_records_and_replays_the_models_own_bodies(tmp_path, monkeypatch):
    import shutil

    from dirigent import demo as demo_module
    from dirigent.demo import DemoConfig, _method, _replay_flags
    from dirigent.pretrained.replay import write_replay

    body = Path(__file__).parent / "fixtures" / "bodies" / "new-s13-00.npz"
    model = tmp_path / "model"
    write_replay(model, [body], ["--seconds", "2", "--seed", "5"])
    calls = []
    monkeypatch.setattr(demo_module, "_cli", calls.append)
    cfg = DemoConfig(out=tmp_path / "demo", init_from=str(model))
    flags = _replay_flags(cfg)
    assert flags == ["--replay", str(tmp_path / "demo" / "replay-data"), "--replay-fraction", "0.5"]
    (argv,) = calls
    assert argv[:2] == ["sim", "record"] and argv[argv.index("--participants") + 1] == "1"
    assert argv[argv.index("--participants-dir") + 1] == str(model / "replay" / "bodies")
    assert _method([*flags, "--wise-ft", "0.5"]) == " (replaying its own bodies, WiSE-FT 0.5)"
    # off when asked, and for a model without bodies (it says so)
    assert _replay_flags(DemoConfig(out=tmp_path / "d2", init_from=str(model), replay=False)) == []
    shutil.rmtree(model / "replay")
    assert _replay_flags(cfg) == [] and len(calls) == 1


def test_the_demos_wise_ft_share_is_what_its_sweep_chose():
    """`make demo`'s alpha is the one benchmarks/wise_alpha.py's rule chose in its newest record."""
    from dirigent.demo import DemoConfig

    records = sorted((Path(__file__).resolve().parents[1] / "docs" / "results" / "wise_alpha").glob("*.json"))
    newest = max(records, key=lambda p: json.loads(p.read_text())["date"])
    assert json.loads(newest.read_text())["figures"]["chosen"] == DemoConfig().wise_ft
