"""The registry and helpers of the results tables (`dirigent.docs_tables` renders the pages): `@table(name)`
registers a renderer, which gets every benchmark's records and uses the newest per CPU kind (`newest`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

Records = dict[str, list[dict[str, Any]]]
TABLES: dict[str, Callable[[Records], str]] = {}


def table(name: str) -> Callable[[Callable[[Records], str]], Callable[[Records], str]]:
    def register(fn: Callable[[Records], str]) -> Callable[[Records], str]:
        TABLES[name] = fn
        return fn

    return register


def _md(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _mm(axis: dict[str, float] | None) -> list[str]:
    if not axis:
        return ["", "", ""]
    return [f"{1000 * axis[a]:.1f}" for a in "xyz"]


def _num(v: Any, fmt: str = ".4f") -> str:
    return "" if v is None else format(v, fmt)


def _source(records: list[dict[str, Any]]) -> str:
    """Where a table's figures come from: record path, CPU, date, commit, command."""
    lines = []
    for r in records:
        cpu = f"{r['cpu'].get('model', '?')}, {r['cpu'].get('isa', '?')}"
        commit = f", commit `{r['git_commit']}`" if r.get("git_commit") else ""
        lines.append(f"`{r['path']}`: {cpu}; {r['date']}{commit}; `{r['command']}`")
    return "\n" + "".join(f"- {line}\n" for line in lines)


def _named(record: dict[str, Any]) -> str:
    stem = Path(record["path"]).stem
    return stem[len(f"{record['date']}_{record['cpu_kind']}") :].lstrip("_")


def newest(records: list[dict[str, Any]], by_name: bool = False) -> list[dict[str, Any]]:
    """The newest record per CPU kind (and per record name when `by_name`), in kind order."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in records:  # oldest first: later ones win
        out[(r["cpu_kind"], _named(r) if by_name else "")] = r
    return [out[k] for k in sorted(out)]


def _demo_records(records: Records) -> list[dict[str, Any]]:
    # make demo's own records (NICOL) only: named ones (demo --robot's robot-NAME) have their own table
    return newest([r for r in records.get("demo", []) if not _named(r)])


def _group(groups: dict[str, Any], prefix: str) -> tuple[str, dict[str, Any]] | None:
    return next(((k, v) for k, v in groups.items() if k.startswith(prefix)), None)
