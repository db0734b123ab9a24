"""Hold on by default: `dirigent train` leaves the familiarity calibration in the run, `dirigent imitate` uses
it with no extra step, and a live camera or a robot sink refuses a run without it unless --no-hold."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from tinyrun import TINY

from dirigent.cli import main
from dirigent.data import load_meta

SHORT = ["--epochs", "1", "--batch-size", "8", "--lr", "2e-3"]
CHEAP = ["--calibrate-frames", "40", "--calibrate-empty", "2"]  # the end-of-run calibration at a tiny size


@pytest.fixture(scope="module")
def calibrated(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("cal") / "run"
    assert main(["train", "--data", str(tiny_data), "--out", str(run), *SHORT, *TINY, *CHEAP]) == 0
    return run


@pytest.fixture(scope="module")
def uncalibrated(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("uncal") / "run"
    assert main(["train", "--data", str(tiny_data), "--out", str(run), *SHORT, *TINY, "--no-calibrate"]) == 0
    return run


@pytest.fixture(scope="module")
def frames(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("frames")
    meta = load_meta(tiny_data)
    for i in range(4):
        Image.fromarray(meta.image(i)).save(folder / f"{i:03d}.png")
    return folder


def test_train_leaves_a_calibration(calibrated: Path):
    folder = calibrated / "confidence"
    for name in ("familiarity.safetensors", "familiarity.json", "calibration.json"):
        assert (folder / name).is_file(), name
    info = json.loads((folder / "familiarity.json").read_text())
    assert np.isfinite(info["threshold"]) and info["fit_frames"] <= 40 and info["weights_step"] > 0
    report = json.loads((folder / "calibration.json").read_text())
    assert report["groups"]["empty rooms (simulator)"]["frames"] == 2
    assert "calibrate" not in json.loads((calibrated / "train_config.json").read_text())


def test_imitate_holds_with_the_runs_calibration(calibrated: Path, frames: Path, tmp_path: Path):
    out = tmp_path / "o"
    assert (
        main(["imitate", "--run", str(calibrated), "--frames", str(frames), "--out", str(out), "--no-video"])
        == 0
    )
    hold = json.loads((out / "summary.json").read_text())["hold"]
    assert hold["on"] is True and hold["source"] == str(calibrated / "confidence" / "calibration.json")
    assert np.isfinite(hold["familiarity_threshold"]) and "stale" not in hold


def test_no_calibrate_leaves_none_and_offline_imitate_says_why(
    uncalibrated: Path, frames: Path, tmp_path: Path, capsys
):
    assert not (uncalibrated / "confidence").exists()
    out = tmp_path / "o"
    assert (
        main(
            ["imitate", "--run", str(uncalibrated), "--frames", str(frames), "--out", str(out), "--no-video"]
        )
        == 0
    )
    hold = json.loads((out / "summary.json").read_text())["hold"]
    assert hold["on"] is False and "dirigent calibrate --run" in hold["reason"]
    assert "the hold is off" in capsys.readouterr().err
    out2 = tmp_path / "o2"
    args = ["imitate", "--run", str(uncalibrated), "--frames", str(frames), "--out", str(out2), "--no-video"]
    assert main([*args, "--no-hold"]) == 0
    assert json.loads((out2 / "summary.json").read_text())["hold"] == {"on": False, "reason": "--no-hold"}


def test_live_and_zmq_refuse_an_uncalibrated_run(uncalibrated: Path, frames: Path, capsys):
    zmq = pytest.importorskip("zmq")
    for source in (["--camera", "0"], ["--frames", str(frames), "--zmq", "tcp://127.0.0.1:0"]):
        assert main(["imitate", "--run", str(uncalibrated), *source, "--no-video"]) == 2
        err = capsys.readouterr().err
        assert str(uncalibrated) in err and f"dirigent calibrate --run {uncalibrated}" in err
        assert "--no-hold" in err
    # with --no-hold a robot sink runs all the same
    sock = zmq.Context.instance().socket(zmq.SUB)
    port = sock.bind_to_random_port("tcp://127.0.0.1")
    sock.unbind(f"tcp://127.0.0.1:{port}")
    sock.close()
    args = [
        "imitate",
        "--run",
        str(uncalibrated),
        "--frames",
        str(frames),
        "--zmq",
        f"tcp://127.0.0.1:{port}",
    ]
    assert main([*args, "--zmq-warmup", "0", "--no-hold"]) == 0


def test_stale_calibration_is_flagged(
    calibrated: Path, tiny_data: Path, frames: Path, tmp_path: Path, capsys
):
    """Training on with --no-calibrate: the calibration of the earlier weights is named as such."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(calibrated, run)
    args = ["train", "--data", str(tiny_data), "--out", str(run), *TINY, "--epochs", "2", "--resume"]
    assert main([*args, "--no-calibrate"]) == 0
    assert "is from earlier weights" in capsys.readouterr().err
    out = tmp_path / "o"
    assert main(["imitate", "--run", str(run), "--frames", str(frames), "--out", str(out), "--no-video"]) == 0
    assert "fitted on the weights of step" in json.loads((out / "summary.json").read_text())["hold"]["stale"]
