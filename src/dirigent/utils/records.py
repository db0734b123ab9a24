"""Results records: one JSON file per benchmark run, from which the docs' results tables are generated.

A record is ``docs/results/<benchmark>/<date>_<cpu kind>[_<name>].json``::

    {"benchmark": "model_speed", "date": "2026-12-19", "cpu": {"model": ..., "isa": ..., "cores": ...},
     "cpu_kind": "zen4-avx512-bf16", "git_commit": "1a2b3c4",
     "command": "python benchmarks/model_speed.py ...",
     "figures": {...whatever the benchmark measured...}}

Usage, in a benchmark (run from the repository root)::

    from dirigent.utils.records import write_record
    if args.record:                      # opt in, so smoke tests and trial runs write nothing
        write_record("model_speed", figures, command=" ".join(sys.argv))

and for a JSON written by a command (e.g. the demo's metrics)::

    python -m dirigent.utils.records demo outputs/demo/report/metrics.json --command "make demo"

The CPU (model and ISA, via `dirigent.utils.device.cpu_info`), today's date (UTC) and the git commit are
filled in unless given. Then render the tables: add a renderer to `dirigent.docs_tables`
(``@table("name")``), put ``<!-- results:name -->`` ... ``<!-- /results:name -->`` in a page, and run
``python -m dirigent.docs_tables`` (``make results``); ``tests/test_docs.py`` fails while a page's table
differs from what the records give.
The tables use the newest record per benchmark and CPU kind; delete superseded records (git keeps them)
unless a research note cites them.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from dirigent.utils.io import write_json_atomic

RESULTS_DIR = Path("docs/results")
"""Where records live, relative to the repository root (override: DIRIGENT_RESULTS_DIR)."""

# (lscpu family, model) of the AMD EPYC generations these records were measured on; names read better than
# numbers in a table, and the VMs call every generation "AMD EPYC".
_AMD_GENERATIONS = {(23, 1): "zen1", (23, 49): "zen2", (25, 1): "zen3", (25, 17): "zen4", (26, 2): "zen5"}


def results_dir(root: str | Path | None = None) -> Path:
    if root is not None:
        return Path(root)
    return Path(os.environ.get("DIRIGENT_RESULTS_DIR", RESULTS_DIR))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def cpu_kind(cpu: dict[str, str]) -> str:
    """A short name of the CPU and the ISA its kernels used: 'zen3-avx2', 'xeon-amx-bf16', 'xeon-avx2' (an
    AMX Xeon capped with ONEDNN_MAX_CPU_ISA=AVX2). Records of one kind are comparable; the newest wins."""
    model = cpu.get("model", "unknown")
    isa = cpu.get("isa", "unknown").split(" (")[0]  # the effective ISA, before "(ONEDNN_MAX_CPU_ISA=...)"
    m = re.search(r"family (\d+), model (\d+)", model)
    if m and (int(m[1]), int(m[2])) in _AMD_GENERATIONS:
        name = _AMD_GENERATIONS[(int(m[1]), int(m[2]))]
    elif "xeon" in model.lower():
        name = "xeon"
    else:
        name = _slug(model.split("(")[0]) or "cpu"
    return f"{name}-{_slug(isa.replace('AVX-512', 'AVX512'))}"


def git_commit(cwd: str | Path | None = None) -> str | None:
    """The short commit of HEAD (with '+dirty' when tracked files differ), or None outside a git checkout."""
    try:
        run = dict(cwd=cwd, capture_output=True, text=True, timeout=10, check=True)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], **run).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")


def command_line(argv: list[str] | None = None) -> str:
    """The command as run, for a record: 'python benchmarks/x.py --flags' (`argv` when main got one)."""
    args = sys.argv[1:] if argv is None else argv
    return shlex.join(["python", sys.argv[0], *args]) if sys.argv[0].endswith(".py") else shlex.join(args)


def write_record(
    benchmark: str,
    figures: dict[str, Any],
    command: str,
    *,
    cpu: dict[str, str] | None = None,
    date: str | None = None,
    commit: str | None = None,
    name: str | None = None,
    notes: str | None = None,
    root: str | Path | None = None,
) -> Path:
    """Write one record to ``<root>/<benchmark>/<date>_<cpu kind>[_<name>].json`` and return its path.

    `figures` is the benchmark's own JSON-able result; `cpu` defaults to this machine's `cpu_info()`, `date`
    to today (UTC, YYYY-MM-DD), `commit` to `git_commit()`. `name` tells apart records of one benchmark, day
    and CPU that measure different things (e.g. 'batch16'); a record with the same file name is replaced."""
    if not re.fullmatch(r"[a-z0-9_]+", benchmark):
        raise ValueError(f"benchmark name {benchmark!r}: use lower case, digits and '_'")
    if cpu is None:
        from dirigent.utils.device import cpu_info  # imports torch: only when the caller has no CPU record

        cpu = cpu_info()
    date = date or dt.datetime.now(dt.UTC).strftime("%Y-%m-%d")
    kind = cpu_kind(cpu)
    record: dict[str, Any] = {
        "benchmark": benchmark,
        "date": date,
        "cpu": cpu,
        "cpu_kind": kind,
        "git_commit": commit if commit is not None else git_commit(),
        "command": command,
    }
    if notes:
        record["notes"] = notes
    record["figures"] = figures
    stem = f"{date}_{kind}" + (f"_{_slug(name)}" if name else "")
    path = results_dir(root) / benchmark / f"{stem}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, record)
    return path


def read_records(root: str | Path | None = None) -> dict[str, list[dict[str, Any]]]:
    """benchmark -> its records, oldest first (by date, then file name); each has ``path`` added
    (docs/results/<benchmark>/<file>)."""
    out: dict[str, list[dict[str, Any]]] = {}
    base = results_dir(root)
    for path in sorted(base.glob("*/*.json")):
        record = json.loads(path.read_text(encoding="utf-8"))
        for key in ("benchmark", "date", "cpu", "cpu_kind", "command", "figures"):
            if key not in record:
                raise ValueError(f"{path}: not a results record (no {key!r})")
        record["path"] = (RESULTS_DIR / path.relative_to(base)).as_posix()  # as the pages cite it
        out.setdefault(record["benchmark"], []).append(record)
    for records in out.values():
        records.sort(key=lambda r: (r["date"], str(r["path"])))
    return out


def newest_per_kind(records: list[dict[str, Any]], name: str | None = None) -> dict[str, dict[str, Any]]:
    """cpu kind -> the newest record of that kind (only records whose file name ends in `_<name>` when
    given, else only unnamed ones)."""
    out: dict[str, dict[str, Any]] = {}
    for r in records:
        stem = Path(r["path"]).stem
        own = stem[len(f"{r['date']}_{r['cpu_kind']}") :].lstrip("_") or None
        if own == (_slug(name) if name else None):
            out[r["cpu_kind"]] = r  # records are sorted oldest first
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m dirigent.utils.records",
        description="Store a JSON that a command wrote as a results record (docs/results/BENCHMARK/).",
    )
    p.add_argument("benchmark", help="e.g. demo, model_speed, new_person")
    p.add_argument("json", type=Path, help="the command's JSON output (its figures)")
    p.add_argument("--command", required=True, help="the command that produced it, as run")
    p.add_argument("--cpu-key", default=None, help="dotted key of a CPU record inside the JSON (plan.cpu)")
    p.add_argument("--date", default=None, help="YYYY-MM-DD (default: today, UTC)")
    p.add_argument("--name", default=None, help="suffix that tells apart records of one day and CPU")
    p.add_argument("--root", default=None, help="records folder (default docs/results)")
    args = p.parse_args(argv)
    figures = json.loads(args.json.read_text(encoding="utf-8"))
    cpu = None
    if args.cpu_key:
        cpu = figures
        for part in args.cpu_key.split("."):
            cpu = cpu[part]
    path = write_record(
        args.benchmark, figures, args.command, cpu=cpu, date=args.date, name=args.name, root=args.root
    )
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
