"""benchmarks/research/oracle_per_arm.py on a recorded dataset: one person left out, or every person of
another."""

from __future__ import annotations

import dataclasses
import json
import runpy
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "research" / "oracle_per_arm.py"


def test_test_data_scores_every_person_with_the_same_oracles(tiny_dataset, tmp_path):
    root, _ = tiny_dataset
    main = runpy.run_path(str(BENCH))["main"]
    one, every = tmp_path / "one", tmp_path / "every"
    assert main(["--data", str(root), "--participant", "participant-01", "--out", str(one)]) == 0
    assert main(["--data", str(root), "--participant", "participant-01", "--test-data", str(root),
                 "--out", str(every)]) == 0  # fmt: skip
    a = json.loads((one / "oracle_per_arm.json").read_text())
    b = json.loads((every / "oracle_per_arm.json").read_text())
    assert list(a["people"]) == ["participant-01"] and b["test_data"] == [str(root)]
    assert sorted(b["people"]) == ["participant-00", "participant-01"]
    # both modes fit the oracles on the same people: the person left out gets the same scores either way
    assert b["people"]["participant-01"] == a["people"]["participant-01"]
    assert b["people"]["participant-00"]["in_training"] is True  # flagged: not a new body
    r = a["people"]["participant-01"]
    assert r["frames"] > 0 and set(r) == {"frames", "mean_pose", "oracle_2d", "oracle_2d_depth"}
    assert set(r["oracle_2d_depth"]) == {"left", "right", "both_arms_mae_mm"}


def test_extra_train_joins_the_training_frames_and_keeps_the_mean_pose(tiny_dataset, tmp_path):
    from dirigent.sim.difficulty import OracleConfig, load_labels

    root, _ = tiny_dataset
    mod = runpy.run_path(str(BENCH))
    with pytest.raises(SystemExit, match="share participant names"):  # same people twice: refused
        mod["main"](
            [
                "--data",
                str(root),
                "--participant",
                "participant-01",
                "--extra-train",
                str(root),
                "--out",
                str(tmp_path / "x"),
            ]
        )
    labels = load_labels(root)
    other = dataclasses.replace(labels, participant=np.char.add("body-", labels.participant.astype(str)))
    both = mod["concat"]([labels, other])
    assert len(both.participant) == 2 * len(labels.participant) and both.ee.shape[1:] == labels.ee.shape[1:]
    train = np.flatnonzero(labels.participant != "participant-01")
    test = np.flatnonzero(labels.participant == "participant-01")
    wide = np.flatnonzero(both.participant != "participant-01")
    assert len(wide) == len(train) + len(labels.participant)
    cfg = OracleConfig(steps=50)
    mean = labels.ee[train].mean(0)
    got = mod["predict"](both, wide, labels, test, cfg, mean)
    assert np.allclose(got["mean_pose"], mean)  # the reference stays that of DATA's training people
    alone = mod["predict"](labels, train, labels, test, cfg)
    assert not np.allclose(got["oracle_2d_depth"], alone["oracle_2d_depth"])  # the extra frames were used
