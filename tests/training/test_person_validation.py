"""benchmarks/research/person_validation.py on a tiny run saved per epoch, trained without --val-person."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

from tinyrun import TINY

from dirigent.cli import main

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "research" / "person_validation.py"


def test_per_epoch_curve_without_a_validation_person(tiny_data: Path, tmp_path: Path, capsys):
    run = tmp_path / "run"
    args = ["train", "--data", str(tiny_data), "--out", str(run), "--split", "person=p2+random",
            "--epochs", "2", "--batch-size", "8", "--save-every-epoch", *TINY]  # fmt: skip
    assert main(args) == 0
    bench = runpy.run_path(str(BENCH))["main"]
    assert bench(["--run", str(run)]) == 0
    res = json.loads((run / "person_validation.json").read_text())
    assert res["validation_person"] is None and res["unseen"] == ["p2"]
    assert [e["epoch"] for e in res["epochs"]] == [1, 2] and "last" in res and "best" not in res
    assert set(res["mean_pose_mm"]) == {"seen people", "unseen person (p2)"}
    assert (run / "person_validation.png").stat().st_size > 1000
    random_run = tmp_path / "random"
    assert main(["train", "--data", str(tiny_data), "--out", str(random_run), "--epochs", "1", *TINY]) == 0
    assert bench(["--run", str(random_run)]) == 2  # nobody unseen: said, not a crash
    assert "holds no unseen person" in capsys.readouterr().err
