"""The shipped `nicol-sim` model: it loads by name, its sha256 is what the model card says, and it reproduces
the card's regression figure on a short recording of a new body made here; a damaged copy is refused."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from dirigent import pretrained
from dirigent.models.checkpoint import WEIGHTS_NAME, sha256

SHIPPED = pretrained.ROOT / "nicol-sim"
FIXTURE_BODIES = Path(__file__).parent / "fixtures" / "bodies"


def test_the_shipped_weights_match_the_model_card():
    meta = pretrained.card_metadata(SHIPPED / pretrained.CARD)
    weights = SHIPPED / pretrained.POLICY / WEIGHTS_NAME
    assert sha256(weights) == meta["weights_sha256"]
    files = [p for p in SHIPPED.rglob("*") if p.is_file()]
    model = sum(p.stat().st_size for p in files if "replay" not in p.relative_to(SHIPPED).parts)
    replay = sum(p.stat().st_size for p in files) - model
    assert model < 10.5e6, model  # about 10 MB: weights, hold statistics and card
    assert replay < 4e6, replay  # + 20 bodies for a fine-tune's replay
    assert meta["library_name"] == "dirigent" and "robotics" in meta["tags"]
    assert (SHIPPED / "confidence" / "calibration.json").is_file()  # the hold travels with it
    assert pretrained.resolve_run("nicol-sim") == SHIPPED.resolve()


def test_a_damaged_copy_is_refused(tmp_path, monkeypatch):
    copy = tmp_path / "nicol-sim"
    shutil.copytree(SHIPPED, copy)
    monkeypatch.setattr(pretrained, "ROOT", tmp_path)
    monkeypatch.setattr(pretrained, "_verified", set())
    weights = copy / pretrained.POLICY / WEIGHTS_NAME
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="sha256"):
        pretrained.resolve_run("nicol-sim")
    (copy / pretrained.CARD).unlink()
    with pytest.raises(FileNotFoundError, match="README.md"):
        pretrained.resolve_run("nicol-sim")


def test_a_folder_of_that_name_wins_over_the_shipped_model(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "nicol-sim").mkdir()
    assert pretrained.resolve_run("nicol-sim") == Path("nicol-sim")


@pytest.mark.slow
def test_the_shipped_model_reproduces_its_regression_figure(tmp_path, monkeypatch):
    """One new body (tests/fixtures/bodies, a phenotype seed nothing trains on), recorded as the card says,
    scored through `Imitator.from_pretrained("nicol-sim")`'s weights in fp32."""
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    from dirigent.cli import main
    from dirigent.evaluation.zero_shot import person_scores

    reg = pretrained.card_metadata(SHIPPED / pretrained.CARD)["regression"]
    bodies = tmp_path / "bodies"
    bodies.mkdir()
    shutil.copy2(FIXTURE_BODIES / reg["body"], bodies / reg["body"])
    argv = reg["command"].split()[1:]
    argv[argv.index("DATA")], argv[argv.index("BODIES")] = str(tmp_path / "data"), str(bodies)
    assert main(argv) == 0
    (row,) = person_scores("nicol-sim", tmp_path / "data", np.zeros((2, 3)), precision="fp32").values()
    assert row["n_frames"] == reg["n_frames"]
    for axis in "xyz":  # a few tenths of a mm across CPUs and GL rasterisers
        assert row["model_m"][axis] == pytest.approx(reg["model_m"][axis], rel=0.02, abs=5e-4), axis
