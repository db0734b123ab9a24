"""The shipped models (`nicol-sim`, `g1-sim`): each loads by name, its sha256 is what the model card says, it
reproduces the card's regression figure on a short recording of a new body made here, and `dirigent demo`
picks it for its robot; a damaged copy is refused."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from dirigent import pretrained
from dirigent.models.checkpoint import WEIGHTS_NAME, sha256

SHIPPED = pretrained.ROOT / "nicol-sim"
NAMES = sorted(pretrained.NAMES)
FIXTURE_BODIES = Path(__file__).parent / "fixtures" / "bodies"


@pytest.mark.parametrize("name", NAMES)
def test_the_shipped_weights_match_the_model_card(name):
    shipped = pretrained.ROOT / pretrained.NAMES[name]
    meta = pretrained.card_metadata(shipped / pretrained.CARD)
    weights = shipped / pretrained.POLICY / WEIGHTS_NAME
    assert sha256(weights) == meta["weights_sha256"]
    files = [p for p in shipped.rglob("*") if p.is_file()]
    robot = sum(p.stat().st_size for p in files if "robot" in p.relative_to(shipped).parts)
    model = sum(p.stat().st_size for p in files if "replay" not in p.relative_to(shipped).parts) - robot
    replay = sum(p.stat().st_size for p in files) - model - robot
    assert model < 10.5e6, model  # about 10 MB: weights, hold statistics and card
    assert replay < 4e6, replay  # + 20 bodies for a fine-tune's replay
    assert robot < 5e6, robot  # + the robot's copy where it is not built in (G1: URDF and STL meshes)
    assert meta["library_name"] == "dirigent" and "robotics" in meta["tags"]
    assert (shipped / "confidence" / "calibration.json").is_file()  # the hold travels with it
    assert pretrained.resolve_run(name) == shipped.resolve()
    assert pretrained.name_of(shipped) == name


def test_the_demo_picks_the_shipped_model_of_its_robot(tmp_path):
    assert pretrained.for_robot("nicol") == "nicol-sim"
    assert pretrained.for_robot("nico") is None
    g1 = pretrained.ROOT / "g1-sim" / pretrained.POLICY / "robot"
    assert pretrained.for_robot(g1) == "g1-sim"
    copy = tmp_path / "g1"
    shutil.copytree(g1, copy)
    assert pretrained.for_robot(copy) == "g1-sim"  # a copy anywhere, byte for byte
    spec = copy / "robot.yaml"
    text = spec.read_text()
    box = re.search(r"- (0\.\d{12,})\n", text.split("boxes:")[1]).group(1)  # a sim box's first corner

    def with_box(value: float) -> str:
        return text.replace(f"- {box}\n", f"- {value!r}\n", 1)

    spec.write_text(with_box(float(box) + 1e-12))  # another CPU kind's last digits: the same robot
    assert pretrained.for_robot(copy) == "g1-sim"
    spec.write_text(with_box(float(box) + 1e-6))
    assert pretrained.for_robot(copy) is None
    spec.write_text(text)
    urdf = copy / "robot.urdf"
    urdf.write_text(urdf.read_text().replace("</robot>", "<!-- changed -->\n</robot>"))
    assert pretrained.for_robot(copy) is None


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
@pytest.mark.parametrize("name", NAMES)
def test_the_shipped_model_reproduces_its_regression_figure(tmp_path, monkeypatch, name):
    """One new body (tests/fixtures/bodies, a phenotype seed nothing trains on), recorded as the card says
    (ROBOT: the model's own robot copy), scored through `Imitator.from_pretrained(name)`'s weights in fp32."""
    monkeypatch.setenv("DIRIGENT_PROGRESS", "0")
    from dirigent.cli import main
    from dirigent.evaluation.zero_shot import person_scores

    shipped = pretrained.ROOT / pretrained.NAMES[name]
    reg = pretrained.card_metadata(shipped / pretrained.CARD)["regression"]
    bodies = tmp_path / "bodies"
    bodies.mkdir()
    shutil.copy2(FIXTURE_BODIES / reg["body"], bodies / reg["body"])
    argv = reg["command"].split()[1:]
    argv[argv.index("DATA")], argv[argv.index("BODIES")] = str(tmp_path / "data"), str(bodies)
    if "ROBOT" in argv:
        argv[argv.index("ROBOT")] = str(shipped / pretrained.POLICY / "robot")
    assert main(argv) == 0
    (row,) = person_scores(name, tmp_path / "data", np.zeros((2, 3)), precision="fp32").values()
    assert row["n_frames"] == reg["n_frames"]
    for axis in "xyz":  # a few tenths of a mm across CPUs and GL rasterisers
        assert row["model_m"][axis] == pytest.approx(reg["model_m"][axis], rel=0.02, abs=5e-4), axis
