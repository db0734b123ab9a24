"""benchmarks/research/depth_readout.py on a tiny run with an auxiliary depth head, and its refusal without
one."""

from __future__ import annotations

import json
import runpy
import shutil
from pathlib import Path

import numpy as np
from aux_training import TINY

from dirigent.cli import main

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "research" / "depth_readout.py"


def test_reads_the_persons_own_depths_against_two_references(tiny_dataset, tmp_path, capsys):
    data = tmp_path / "data"
    shutil.copytree(tiny_dataset[0], data)
    run = tmp_path / "run"
    split = ["--split", "person=participant-01+random"]
    aux = ["--model.aux-depth", "1"]
    assert main(["train", "--data", str(data), "--out", str(run), *TINY, *split, *aux]) == 0
    bench = runpy.run_path(str(BENCH))["main"]
    assert bench(["--run", str(run), "--frames", "40"]) == 0
    res = json.loads((run / "depth_readout.json").read_text())
    assert res["unseen"] == ["participant-01"]
    unseen = res["groups"]["unseen (participant-01)"]
    assert unseen["frames"] == 40
    methods = ("image network (aux head)", "MLP on exact 2D keypoints", "constant (training mean)")
    for how in methods:
        s = unseen[how]
        assert set(s["mae_mm"]) == {"left_elbow", "right_elbow", "left_wrist", "right_wrist"}
        assert np.isfinite(s["mean_mae_mm"]) and s["mean_mae_mm"] > 0
    assert unseen["constant (training mean)"]["mean_r"] == 0.0  # a constant does not track anything
    assert "| unseen (participant-01) | image network (aux head) |" in capsys.readouterr().out

    # --test-data: every person of that dataset the run did not train on (participant-00 is skipped);
    # the same frames read the same as without it
    other = tmp_path / "other"
    assert bench(["--run", str(run), "--frames", "40", "--test-data", str(data), "--out", str(other)]) == 0
    res2 = json.loads((other / "depth_readout.json").read_text())
    assert res2["unseen"] == ["participant-01"] and "skipping participant-00" in capsys.readouterr().err
    assert res2["groups"] == res["groups"]

    plain = tmp_path / "plain"
    assert main(["train", "--data", str(data), "--out", str(plain), *TINY, *split]) == 0
    assert bench(["--run", str(plain)]) == 2
    assert "no auxiliary depth head" in capsys.readouterr().err
