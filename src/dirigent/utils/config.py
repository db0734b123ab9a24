"""Typed dataclass configs whose field docstrings are the CLI help (cleanrl style, without a dependency).

    @dataclass
    class TrainConfig:
        epochs: int = 20
        \"\"\"Passes over the training split.\"\"\"

    add_dataclass_arguments(parser, TrainConfig)   # --epochs N, help from the docstring
    cfg = dataclass_from_args(TrainConfig, args)
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """Map each dataclass field to the string literal written right under it."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _base_type(tp: Any) -> tuple[Any, bool]:
    """Strip Optional; return (type, is_optional)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def _parse_bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def add_dataclass_arguments(
    parser: argparse.ArgumentParser, cls: type, prefix: str = "", skip: tuple[str, ...] = ()
) -> None:
    """Add one `--flag` per field of dataclass `cls` (nested dataclasses become `--outer.inner`)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.name.startswith("_"):
            continue
        tp, optional = _base_type(hints[f.name])
        flag = "--" + prefix + f.name.replace("_", "-")
        dest = (prefix + f.name).replace(".", "__")
        help_ = docs.get(f.name, "").replace("%", "%%")  # argparse %-formats help texts
        if dataclasses.is_dataclass(tp):
            add_dataclass_arguments(parser, tp, prefix=f"{prefix}{f.name}.")
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        shown = f" (default: {default})".replace("%", "%%") if default not in (None, "", ()) else ""
        kw: dict[str, Any] = {"dest": dest, "default": argparse.SUPPRESS, "help": help_ + shown}
        origin = typing.get_origin(tp)
        if tp is bool:
            kw.update(type=_parse_bool, nargs="?", const=True, metavar="BOOL")
        elif origin is typing.Literal:
            choices = typing.get_args(tp)
            kw.update(type=type(choices[0]), choices=choices)
        elif origin in (list, tuple):
            item = typing.get_args(tp)[0] if typing.get_args(tp) else str
            kw.update(type=item, nargs="+")
        elif tp in (int, float, str):
            kw.update(type=tp)
        elif tp is Path:
            kw.update(type=Path)
        else:
            kw.update(type=str)
        if "choices" not in kw and tp is not bool:
            kw.setdefault("metavar", f.name.upper())
        parser.add_argument(flag, **kw)


def dataclass_from_args(cls: type[T], args: argparse.Namespace, prefix: str = "", base: T | None = None) -> T:
    """Build `cls` from the flags that were given; the rest keep `base`'s (or the default) values."""
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        tp, _ = _base_type(hints[f.name])
        dest = (prefix + f.name).replace(".", "__")
        current = getattr(base, f.name) if base is not None else None
        if dataclasses.is_dataclass(tp):
            values[f.name] = dataclass_from_args(tp, args, prefix=f"{prefix}{f.name}.", base=current)
        elif hasattr(args, dest):
            val = getattr(args, dest)
            if typing.get_origin(tp) is tuple and val is not None:
                val = tuple(val)
            values[f.name] = val
        elif base is not None:
            values[f.name] = current
    return cls(**values)  # type: ignore[call-arg]


def to_dict(obj: Any) -> Any:
    """JSON-ready dict of a (nested) dataclass; Paths become strings."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def from_dict(cls: type[T], data: dict[str, Any], source: str = "config") -> T:
    """Inverse of `to_dict`. Unknown keys raise a ValueError naming them and `source`."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{source}: unknown field(s) {unknown} for {cls.__name__}")
    values: dict[str, Any] = {}
    for name, val in data.items():
        tp, _ = _base_type(hints[name])
        if dataclasses.is_dataclass(tp) and isinstance(val, dict):
            val = from_dict(tp, val, source=f"{source}.{name}")
        elif typing.get_origin(tp) is tuple and isinstance(val, list):
            val = tuple(val)
        elif tp is Path and isinstance(val, str):
            val = Path(val)
        values[name] = val
    return cls(**values)  # type: ignore[call-arg]


def dumps(obj: Any) -> str:
    return json.dumps(to_dict(obj), indent=2, sort_keys=True)
