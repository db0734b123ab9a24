"""`dirigent imitate` and `dirigent.inference.stream`: a video or frame folder in, safe commands out."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from PIL import Image

from dirigent.cli import main
from dirigent.inference import Imitator, SafeCommand
from dirigent.inference.stream import SourceError, StreamStats, imitate, open_source


def _write_video(path, frames: int = 12, fps: float = 10.0, size=(40, 30)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    assert writer.isOpened()
    rng = np.random.default_rng(0)
    for i in range(frames):
        img = rng.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)
        img[: 5 + i] = 255  # a moving band, so frames differ
        writer.write(img)
    writer.release()
    return path


@pytest.fixture()
def video(tmp_path):
    return _write_video(tmp_path / "person.mp4")


def test_video_source_reads_every_frame_on_the_video_clock(video):
    with open_source(video=video) as source:
        frames = list(source)
    assert source.fps == pytest.approx(10.0) and not source.live
    assert [f.index for f in frames] == list(range(12))
    assert [f.time_s for f in frames] == pytest.approx([i / 10 for i in range(12)])
    assert frames[0].rgb.shape == (30, 40, 3) and frames[0].rgb.dtype == np.uint8


def test_stream_commands_stay_in_limits_and_rate_limits(run_dir, video, nicol):
    imitator = Imitator.from_pretrained(run_dir)
    start = np.zeros(26)
    low, high = (x.numpy() for x in nicol.limits)
    start = np.clip(start, low, high)
    with open_source(video=video) as source:
        safe = SafeCommand.for_robot(nicol, max_velocity=0.5, dt=1 / source.fps, initial=start)
        stats = StreamStats()
        records = list(imitate(imitator, source, safe, max_frames=8, stats=stats))
    assert len(records) == 8 == stats.frames
    cmds = np.stack([start.astype(np.float32)] + [r.command for r in records])
    assert (cmds >= low).all() and (cmds <= high).all()
    assert np.abs(np.diff(cmds, axis=0)).max() <= 0.5 / 10 + 1e-6
    # The raw outputs are the imitator's own answers for those frames.
    first = cv2.VideoCapture(str(video)).read()[1][:, :, ::-1]
    np.testing.assert_allclose(records[0].raw, imitator(first), atol=1e-6)
    assert stats.summary()["latency_ms_median"] > 0


def test_imitate_cli_writes_commands_summary_and_plot(run_dir, video, tmp_path, nicol, capsys):
    out = tmp_path / "imitation"
    initial = tmp_path / "state.json"
    low, high = (x.numpy() for x in nicol.limits)
    state = dict(zip(nicol.action_names, ((low + high) / 2).tolist(), strict=True))
    initial.write_text(json.dumps(state))
    args = ["imitate", "--run", str(run_dir), "--video", str(video), "--out", str(out)]
    assert main([*args, "--initial", str(initial), "--max-velocity", "0.2", "--stdout"]) == 0
    lines = (out / "commands.jsonl").read_text().splitlines()
    assert len(lines) == 12
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    rows = [json.loads(line) for line in lines]
    assert printed == rows
    assert list(rows[0]["command"]) == nicol.action_names
    mid = np.array(list(state.values()))
    first = np.array(list(rows[0]["command"].values()))
    assert np.abs(first - mid).max() <= 0.2 / 10 + 1e-6  # rate limited from the measured state
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 12 and summary["dropped"] == 0 and summary["rejected_commands"] == 0
    with Image.open(out / "trajectory.png") as img:
        assert img.size[0] > 500


def test_frame_folder_source(run_dir, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(1)
    for i in range(3):
        Image.fromarray(rng.integers(0, 256, (20, 24, 3), dtype=np.uint8)).save(folder / f"f{i:03d}.png")
    (folder / "notes.txt").write_text("not a frame")
    out = tmp_path / "o"
    args = ["imitate", "--run", str(run_dir), "--frames", str(folder), "--fps", "5", "--out", str(out)]
    assert main(args) == 0
    rows = [json.loads(x) for x in (out / "commands.jsonl").read_text().splitlines()]
    assert [r["time_s"] for r in rows] == [0.0, 0.2, 0.4]


def test_bad_sources_are_named(run_dir, tmp_path, capsys):
    bad = tmp_path / "broken.mp4"
    bad.write_text("not a video")
    assert main(["imitate", "--run", str(run_dir), "--video", str(bad)]) == 2
    assert "broken.mp4" in capsys.readouterr().err
    assert main(["imitate", "--run", str(run_dir), "--video", str(tmp_path / "missing.mp4")]) == 2
    assert "missing.mp4: video file not found" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["imitate", "--run", str(run_dir), "--frames", str(empty)]) == 2
    assert "no image files" in capsys.readouterr().err
    state = tmp_path / "state.json"
    state.write_text(json.dumps({"r_joint1": 0.0}))
    folder = tmp_path / "frames"
    folder.mkdir()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(folder / "a.png")
    assert main(["imitate", "--run", str(run_dir), "--frames", str(folder), "--initial", str(state)]) == 2
    assert "state.json: no value for" in capsys.readouterr().err
    assert main(["imitate", "--run", str(run_dir), "--frames", str(folder), "--fps", "-1"]) == 2
    assert "--fps must be > 0" in capsys.readouterr().err
    with pytest.raises(SourceError, match="exactly one"):
        open_source()


class _BufferedCamera:
    """A live source whose frames are all already buffered (each read returns at once)."""

    live, fps, name = True, 2.0, "fake camera"

    def __iter__(self):
        from dirigent.inference.stream import Frame

        for i in range(20):
            yield Frame(i, i / 30, np.full((8, 8, 3), i, np.uint8))


def test_live_source_drops_buffered_frames(nicol):
    from dirigent.inference.stream import STALE_FRAMES

    seen = []

    def model(rgb):
        seen.append(int(rgb[0, 0, 0]))
        return np.zeros(26, np.float32)

    safe = SafeCommand.for_robot(nicol, max_velocity=1.0, dt=0.5)
    stats = StreamStats()
    records = list(imitate(model, _BufferedCamera(), safe, stats=stats))
    step = STALE_FRAMES + 1
    assert seen == [r.frame for r in records] == [0, *range(step, 20, step)]
    assert stats.dropped == sum(r.dropped for r in records) == 20 - len(records) - (20 - 1) % step


def test_imitate_speed_benchmark_runs_an_episode(run_dir, tmp_path, capsys):
    import importlib.util
    import runpy
    from pathlib import Path

    tests = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("tinyrun_for_imitate", tests / "training" / "tinyrun.py")
    tinyrun = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tinyrun)
    data = tinyrun.write_learnable_dataset(tmp_path / "ds")
    bench = runpy.run_path(str(tests.parent / "benchmarks" / "imitate_speed.py"))["main"]
    out = tmp_path / "speed"
    argv = ["--run", str(run_dir), "--data", str(data), "--episode", "1", "--max-frames", "6"]
    argv += ["--out", str(out)]
    assert bench(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 6 and summary["fps"] == pytest.approx(10.0)
    assert len((out / "imitation" / "commands.jsonl").read_text().splitlines()) == 6


def test_stream_stats_keep_a_bounded_window_of_latencies(monkeypatch):
    from dirigent.inference import stream

    monkeypatch.setattr(stream, "LATENCY_WINDOW", 5)
    stats = StreamStats()
    for ms in [100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]:
        stats.add_latency(ms)
    assert list(stats.latencies_ms) == [2.0, 3.0, 4.0, 5.0, 6.0]  # the newest five only
    summary = stats.summary()
    assert summary["latency_ms_median"] == 4.0 and summary["latency_ms_max"] == 100.0  # max over all
