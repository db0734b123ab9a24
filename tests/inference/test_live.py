"""Live imitation a lab would run: hold on unfamiliar frames, side-by-side video, ZMQ sink, ONNX backend."""

from __future__ import annotations

import json
import shutil
import threading

import cv2
import numpy as np
import pytest
from PIL import Image

from dirigent.cli import main
from dirigent.inference import Imitator
from dirigent.inference.confidence import Familiarity, HoldMonitor, fit, fit_familiarity, pool_features
from dirigent.sim.empty_rooms import empty_rooms


@pytest.fixture(scope="module")
def scenes(tmp_path_factory, nicol):
    """Frames of simulated people (a tiny recording) and of the same kind of rooms with nobody in them."""
    import os

    from dirigent.data import load_meta
    from dirigent.sim.recorder import RecordSettings, record

    os.environ["DIRIGENT_PROGRESS"] = "0"
    root = tmp_path_factory.mktemp("scenes")
    record(
        root / "sim",
        RecordSettings(participants=3, recordings=1, seconds=3.0, seed=7, resolution=64),
        robot=nicol,
        progress_bar=False,
    )
    meta = load_meta(root / "sim")
    people = [meta.image(i) for i in range(meta.n_frames)]
    return people, meta.frame_participant, empty_rooms(4, 64)


@pytest.fixture(scope="module")
def calibrated_run(run_dir, scenes, tmp_path_factory):
    """A copy of the tiny run with familiarity statistics fitted on the people's frames."""
    run = tmp_path_factory.mktemp("calibrated") / "run"
    shutil.copytree(run_dir, run)
    imitator = Imitator.from_pretrained(run)
    people, who, _ = scenes
    pooled = pool_features(imitator.condition_features(people))
    fam = fit_familiarity(pooled, who)
    # This network is untrained, so its features say little about people; the threshold is set from the
    # people's own frames to test the mechanism (the README shows the trained demo's calibration).
    fam.threshold = 1.5 * float(fam.distance(pooled).max())
    fam.save(run / "confidence")
    return run


def test_familiarity_math():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5)) @ np.diag([1, 2, 3, 4, 5.0])
    fam = fit(x)
    d = fam.distance(x)
    assert np.mean(d**2) == pytest.approx(5.0, rel=0.15)  # chi-square with 5 degrees of freedom
    assert fam.distance(np.full((1, 5), 40.0))[0] > 10 * np.median(d)
    people = np.repeat(np.array(["a", "b", "c", "d"]), 100)
    fam2 = fit_familiarity(x, people)
    assert fam2.info["left_out_people"] == ["a", "b", "c", "d"] and np.isfinite(fam2.threshold)
    with pytest.raises(ValueError, match="at least 2 people"):
        fit_familiarity(x, np.full(400, "a"))


def test_monitor_hysteresis():
    fam = Familiarity(mean=np.zeros(2), precision=np.eye(2), threshold=1.0, info={})
    monitor = HoldMonitor(fam, resume_frames=3)
    near, far = np.zeros(2), np.full(2, 5.0)
    states = [monitor(v, None)[0] for v in (near, far, near, near, near, near)]
    assert states[0] is None and states[1].startswith("unfamiliar scene")
    assert states[2].startswith("resuming (1/3") and states[3].startswith("resuming (2/3")
    assert states[4] is None and states[5] is None
    spread = HoldMonitor(None, max_spread=0.05)
    assert spread(None, np.array([0.01, 0.2]))[0].startswith("uncertain (arm spread 0.200 m")


def test_save_load_roundtrip(tmp_path):
    fam = Familiarity(mean=np.arange(3.0), precision=np.eye(3) * 2, threshold=7.5, info={"features": 3})
    fam.save(tmp_path)
    back = Familiarity.load(tmp_path)
    assert back.threshold == 7.5 and np.allclose(back.precision, fam.precision)
    with pytest.raises(FileNotFoundError, match="dirigent calibrate"):
        Familiarity.load(tmp_path / "nothing")


def _frames_dir(tmp_path, images):
    d = tmp_path / "frames"
    d.mkdir()
    for k, img in enumerate(images):
        Image.fromarray(img).save(d / f"{k:04d}.png")
    return d


def test_empty_scene_is_held_and_people_followed(calibrated_run, scenes, tmp_path, capsys):
    people, _, empty = scenes
    seq = people[:6] + empty[:3] + people[6:14]
    frames = _frames_dir(tmp_path, seq)
    out = tmp_path / "imitation"
    code = main(
        [
            "imitate",
            "--run",
            str(calibrated_run),
            "--frames",
            str(frames),
            "--out",
            str(out),
            "--fps",
            "10",
            "--max-velocity",
            "2.0",
        ]
    )
    assert code == 0, capsys.readouterr().err
    rows = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    states = [r["state"] for r in rows]
    assert states[:6] == ["following"] * 6
    assert states[6:9] == ["holding"] * 3 and all("unfamiliar scene" in r["event"] for r in rows[6:9])
    assert states[9:12] == ["holding"] * 2 + ["following"]  # resumes after 3 familiar frames
    assert all(s == "following" for s in states[11:])
    held = [np.array(list(r["command"].values())) for r in rows[5:11]]
    assert all(np.array_equal(h, held[0]) for h in held)  # the robot stays where it was
    summary = json.loads((out / "summary.json").read_text())
    assert summary["held"] == 5 and summary["collision_check"] is True
    # the side-by-side video has one picture per input frame
    cap = cv2.VideoCapture(str(out / "side_by_side.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(seq)
    ok, picture = cap.read()
    assert ok and picture.shape[0] == 240 and picture.shape[1] == 480


def test_real_photo_and_waiting_without_a_command(calibrated_run, tmp_path):
    """The first frame unfamiliar and no initial position: nothing is sent (waiting), then it follows."""
    from matplotlib import cbook

    with cbook.get_sample_data("grace_hopper.jpg") as fh:
        photo = np.asarray(Image.open(fh).convert("RGB").resize((64, 64)))
    frames = _frames_dir(tmp_path, [photo, photo])
    out = tmp_path / "imitation"
    assert (
        main(
            [
                "imitate",
                "--run",
                str(calibrated_run),
                "--frames",
                str(frames),
                "--out",
                str(out),
                "--no-video",
            ]
        )
        == 0
    )
    rows = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    assert [r["state"] for r in rows] == ["waiting", "waiting"] and rows[0]["command"] is None
    assert not (out / "side_by_side.mp4").exists()


def test_zmq_subscriber_receives_every_command(run_dir, scenes, tmp_path):
    zmq = pytest.importorskip("zmq")
    people = scenes[0][:10]
    frames = _frames_dir(tmp_path, people)
    sock = zmq.Context.instance().socket(zmq.SUB)
    port = sock.bind_to_random_port("tcp://127.0.0.1")  # reserve a free port, then hand it over
    sock.unbind(f"tcp://127.0.0.1:{port}")
    sock.close()
    address = f"tcp://127.0.0.1:{port}"
    got: list[dict] = []

    def listen() -> None:
        sub = zmq.Context.instance().socket(zmq.SUB)
        sub.connect(address)
        sub.setsockopt_string(zmq.SUBSCRIBE, "")
        sub.setsockopt(zmq.RCVTIMEO, 20000)
        while True:
            msg = json.loads(sub.recv())
            got.append(msg)
            if msg["type"] == "end":
                break
        sub.close()

    thread = threading.Thread(target=listen)
    thread.start()
    code = main(
        [
            "imitate",
            "--run",
            str(run_dir),
            "--frames",
            str(frames),
            "--zmq",
            address,
            "--zmq-warmup",
            "1.0",
            "--hold",
            "off",
        ]
    )
    thread.join(30)
    assert code == 0
    commands = [m for m in got if m["type"] == "command"]
    assert [m["frame"] for m in commands] == list(range(10))
    assert got[-1]["type"] == "end" and got[-1]["summary"]["frames"] == 10
    assert len(commands[0]["command"]) == 26 and commands[0]["state"] == "following"


def test_onnx_backend_in_imitate(run_dir, scenes, tmp_path):
    from dirigent.inference.export import export_onnx

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    export_onnx(run)
    frames = _frames_dir(tmp_path, scenes[0][:5])
    rows = {}
    for backend in ("torch", "onnxruntime"):
        out = tmp_path / backend
        assert (
            main(
                [
                    "imitate",
                    "--run",
                    str(run),
                    "--frames",
                    str(frames),
                    "--out",
                    str(out),
                    "--backend",
                    backend,
                    "--no-video",
                ]
            )
            == 0
        )
        rows[backend] = [json.loads(line) for line in (out / "commands.jsonl").read_text().splitlines()]
    for a, b in zip(rows["torch"], rows["onnxruntime"], strict=True):
        np.testing.assert_allclose(list(a["raw"].values()), list(b["raw"].values()), atol=1e-4)
