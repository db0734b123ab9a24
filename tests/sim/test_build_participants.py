import sys

import numpy as np
import pytest

from dirigent.cli import main
from dirigent.sim.anny_build import random_specs
from dirigent.sim.participants import load_participant


def test_random_specs_are_varied_and_reproducible():
    a, b = random_specs(6, seed=1), random_specs(6, seed=1)
    assert a == b
    assert random_specs(6, seed=2) != a
    assert len({s.skin for s in a}) == 6
    assert np.ptp([s.height_m for s in a]) > 0.05


def test_missing_extra_gives_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "anny", None)  # import anny -> ImportError
    assert main(["sim", "build-participants", "--out", str(tmp_path), "--count", "1"]) == 2
    assert "pip install" in capsys.readouterr().err


def test_build_one_participant(tmp_path, capsys):
    pytest.importorskip("anny")
    pytest.importorskip("warp")
    assert main(["sim", "build-participants", "--out", str(tmp_path), "--count", "1", "--seed", "7"]) == 0
    (path,) = tmp_path.glob("*.npz")
    assert path.stat().st_size < 400_000
    p = load_participant(path)
    assert 1.45 < p.height < 2.0
    assert p.reach("l") == pytest.approx(p.reach("r"), rel=0.02)
