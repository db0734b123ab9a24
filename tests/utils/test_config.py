import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from dirigent.utils.config import add_dataclass_arguments, dataclass_from_args, from_dict, to_dict
from dirigent.utils.io import atomic_path, read_json, write_json_atomic


@dataclass
class Inner:
    width: int = 8
    """Channels of the first block."""


@dataclass
class Outer:
    epochs: int = 20
    """Passes over the data."""
    lr: float = 1e-4
    """Adam learning rate."""
    out: Path | None = None
    """Run folder."""
    kind: Literal["rgb", "pose2d"] = "rgb"
    """Condition kind."""
    bf16: bool = True
    """Use bf16 autocast."""
    sizes: tuple[int, ...] = (1, 2)
    """Sizes."""
    inner: Inner = field(default_factory=Inner)


def parse(argv):
    p = argparse.ArgumentParser()
    add_dataclass_arguments(p, Outer)
    return p, dataclass_from_args(Outer, p.parse_args(argv))


def test_defaults_and_overrides():
    _, cfg = parse([])
    assert cfg == Outer()
    _, cfg = parse(["--epochs", "3", "--kind", "pose2d", "--bf16", "false", "--inner.width", "4",
                    "--sizes", "3", "4", "5", "--out", "r"])
    assert cfg.epochs == 3 and cfg.kind == "pose2d" and cfg.bf16 is False
    assert cfg.inner.width == 4 and cfg.sizes == (3, 4, 5) and cfg.out == Path("r")


def test_field_docstrings_are_help():
    p, _ = parse([])
    text = p.format_help()
    assert "Passes over the data." in text and "Channels of the first block." in text


def test_bad_choice_is_refused():
    with pytest.raises(SystemExit):
        parse(["--kind", "depth"])


def test_dict_round_trip_and_unknown_keys():
    cfg = Outer(epochs=2, inner=Inner(width=3), out=Path("x"))
    assert from_dict(Outer, to_dict(cfg)) == cfg
    with pytest.raises(ValueError, match="unknown field.*'bogus'"):
        from_dict(Outer, {"bogus": 1}, source="run/config.json")


def test_atomic_write_keeps_old_file_on_error(tmp_path):
    target = tmp_path / "a.json"
    write_json_atomic(target, {"v": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert read_json(target) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_read_json_names_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(ValueError, match="bad.json"):
        read_json(bad)


@dataclass
class Percent:
    share: float = 0.3
    """Within 3 % of the pretrained model (a literal per-cent sign, not a format)."""
    label: str = "50%"
    """A default with a per-cent sign."""


def test_a_per_cent_sign_in_a_docstring_or_default_is_help_text():
    p = argparse.ArgumentParser()
    add_dataclass_arguments(p, Percent)
    text = p.format_help()
    assert "Within 3 % of" in text and "(default: 50%)" in text
