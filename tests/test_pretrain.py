"""`dirigent pretrain` at a tiny size: every stage runs, an interruption at each stage resumes without
redoing what was finished, and the packaged folder loads by path with its model card checked."""

from __future__ import annotations

import dataclasses
import json

import pytest

from dirigent import pretrain as pt


@pytest.fixture
def fake_anny(monkeypatch):
    """Bodies without Anny: each 'built' person is a shipped one under the new name (counts the builds)."""
    from dirigent.sim import anny_build
    from dirigent.sim.participants import load_participants

    base = load_participants(None, 3)
    built: list[str] = []

    def build(spec, model=None):
        built.append(spec.name)
        return dataclasses.replace(base[len(built) % 3], name=spec.name)

    monkeypatch.setattr(anny_build, "load_anny", lambda: object())
    monkeypatch.setattr(anny_build, "build_participant", build)
    return built


def test_check_refuses_leaking_seeds():
    for bad in (
        pt.PretrainConfig(body_seed=0),
        pt.PretrainConfig(body_seed=7),
        pt.PretrainConfig(eval_body_seed=9),
        pt.PretrainConfig(body_seed=13, eval_body_seed=13),
        pt.PretrainConfig(seed=0),
        pt.PretrainConfig(robot="nico"),
    ):
        with pytest.raises(ValueError):
            pt.check(bad)
    pt.check(pt.PretrainConfig())


def test_bodies_resume_after_an_interruption(tmp_path, fake_anny, monkeypatch):
    from dirigent.sim import anny_build

    real = anny_build.build_participant

    def dies_on_third(spec, model=None):
        if len(fake_anny) == 2:
            raise KeyboardInterrupt
        return real(spec, model)

    monkeypatch.setattr(anny_build, "build_participant", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        pt.build_bodies(tmp_path, 4, 21, "b")
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["b-00.npz", "b-01.npz"]
    monkeypatch.setattr(anny_build, "build_participant", real)
    paths = pt.build_bodies(tmp_path, 4, 21, "b")
    assert [p.name for p in paths] == ["b-00.npz", "b-01.npz", "b-02.npz", "b-03.npz"]
    assert fake_anny == ["b-00", "b-01", "b-02", "b-03"]  # the first two were not built again


@pytest.mark.slow
def test_pretrain_tiny_resumes_at_every_stage(tmp_path, fake_anny, monkeypatch):
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    from dirigent.cli import main

    out = tmp_path / "pre"
    argv = ["pretrain", "--out", str(out), "--bodies", "2", "--seconds", "2", "--resolution", "64",
            "--preset", "tiny", "--steps", "3", "--batch-size", "4", "--eval-bodies", "1",
            "--eval-seconds", "2", "--body-seed", "21", "--eval-body-seed", "22"]  # fmt: skip
    real_cli, calls = pt._cli, []

    def interrupt_at(stop):
        def cli(args):
            if stop(args):
                raise KeyboardInterrupt
            calls.append(" ".join(args[:2]) if args[0] == "sim" else args[0])
            real_cli(args)

        return cli

    # bodies are built, then the recording is interrupted before it starts
    monkeypatch.setattr(pt, "_cli", interrupt_at(lambda a: a[:2] == ["sim", "record"]))
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    assert len(list((out / "bodies").glob("*.npz"))) == 2 and not (out / "data").exists()
    # the recording is made, the training is interrupted
    monkeypatch.setattr(pt, "_cli", interrupt_at(lambda a: a[0] == "train"))
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    assert calls == ["sim record"] and len(fake_anny) == 2

    def stamps(folder):  # the recorded frames and labels (sim record rewrites its metadata on every call)
        return {p: p.stat().st_mtime for p in sorted((folder / "data").rglob("*.parquet"))}

    data_stamp = stamps(out / "data")
    assert data_stamp

    # training is done; the scoring is interrupted at its first recording
    def scoring(a):
        return "--out" in a and a[a.index("--out") + 1].startswith(str(out / "eval"))

    monkeypatch.setattr(pt, "_cli", interrupt_at(scoring))
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    assert calls[:2] == ["sim record", "train"]
    weights = out / "run" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    w_stamp = weights.stat().st_mtime
    # the rest: nothing finished is redone
    monkeypatch.setattr(pt, "_cli", interrupt_at(lambda a: False))
    calls.clear()
    assert main(argv) == 0
    assert stamps(out / "data") == data_stamp
    assert weights.stat().st_mtime == w_stamp
    assert "train" not in calls and len(fake_anny) == 3  # + the one new person scored

    model = out / "model"
    from dirigent.pretrained import card_metadata

    meta = card_metadata(model / "README.md")
    assert meta["library_name"] == "dirigent" and len(meta["weights_sha256"]) == 64
    scores = json.loads((out / "eval" / "zero_shot.json").read_text())
    assert len(scores["default_people"]) == 10 and len(scores["new_people"]) == 1
    for row in scores["default_people"].values():
        assert row["ratio"]["x"] == pytest.approx(row["model_m"]["x"] / row["mean_pose_m"]["x"])
    text = (model / "README.md").read_text()
    assert "participant-09 (make demo's unseen person)" in text and meta["regression"]["n_frames"] > 0

    from dirigent.inference import Imitator

    imitator = Imitator.from_pretrained(model)
    assert len(imitator.action_names) == 26
    # the packaged model keeps its bodies for a fine-tune's replay, with the pretraining protocol
    from dirigent.pretrained.replay import replay_record_argv, replay_source

    source = replay_source(model)
    assert source["names"] == sorted(p.name for p in (out / "bodies").glob("*.npz"))
    argv_replay = replay_record_argv(source, tmp_path / "replay")
    assert argv_replay[argv_replay.index("--seconds") + 1] == "2"
    assert argv_replay[argv_replay.index("--participants") + 1] == "2"


def test_replay_bodies_are_checked_against_their_sha256(tmp_path):
    from dirigent.pretrained.replay import replay_source, write_replay

    bodies = []
    for name in ("b-1.npz", "b-0.npz"):
        (tmp_path / name).write_bytes(name.encode())
        bodies.append(tmp_path / name)
    with pytest.raises(ValueError, match="--participants"):
        write_replay(tmp_path / "m", bodies, ["--participants", "3"])
    write_replay(tmp_path / "m", bodies, ["--seed", "5"])
    assert replay_source(tmp_path / "m")["names"] == ["b-0.npz", "b-1.npz"]
    (tmp_path / "m" / "replay" / "bodies" / "b-1.npz").write_bytes(b"other")
    with pytest.raises(ValueError, match="b-1.npz: sha256 differs"):
        replay_source(tmp_path / "m")
    assert replay_source(tmp_path / "none") is None


def test_the_shipped_model_has_its_replay_bodies():
    from dirigent.pretrained import resolve_run
    from dirigent.pretrained.replay import REPLAY_BODIES, replay_source

    source = replay_source(resolve_run("nicol-sim"))
    assert len(source["names"]) == REPLAY_BODIES and source["record_flags"][-2:] == ["--seed", "5"]


def test_replay_records_with_the_fine_tunes_own_robot():
    """The pretraining's --robot (a path of its machine) gives way to the fine-tune's robot."""
    from pathlib import Path

    from dirigent.pretrained.replay import replay_record_argv

    source = {"names": ["b.npz"], "bodies": Path("B"), "record_flags": ["--seed", "5", "--robot", "/x/g1"]}
    tail = ["--participants-dir", "B"]
    assert replay_record_argv(source, Path("O"))[-5:] == ["5", "--robot", "/x/g1", *tail]  # as recorded
    assert replay_record_argv(source, Path("O"), "here/g1")[-5:] == ["5", "--robot", "here/g1", *tail]
    assert replay_record_argv(source, Path("O"), "nicol")[-3:] == ["5", *tail]
    source["record_flags"] = ["--robot=/x/g1", "--seed", "5"]
    assert replay_record_argv(source, Path("O"), "nicol")[-3:] == ["5", *tail]
    source["record_flags"] = ["--seed", "5"]
    assert replay_record_argv(source, Path("O"), "here/g1")[-5:] == ["5", "--robot", "here/g1", *tail]
