"""The results tables of README.md and docs/, generated from the records in docs/results/.

    python -m dirigent.docs_tables           # rewrite every table between its markers (make results)
    python -m dirigent.docs_tables --check   # list pages whose tables differ from the records; exit 1 if any

A page asks for a table with a pair of markers; everything between them is replaced::

    <!-- results:demo -->
    <!-- /results:demo -->

Each name is a renderer registered with ``@table("name")`` (`dirigent.utils.tables`), here or in
`dirigent.docs_tables_pretrained`; it gets every benchmark's records (`read_records`) and uses the newest
per CPU kind (`newest`). Records are written by the benchmarks through
`dirigent.utils.records.write_record`; its docstring says how to add one. Figures in prose are not generated:
a page cites its record instead of copying a number.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from dirigent import docs_tables_pretrained  # noqa: F401  (its renderers register in TABLES)
from dirigent.utils.records import read_records
from dirigent.utils.tables import (
    TABLES,
    Records,
    _demo_records,
    _group,
    _md,
    _mm,
    _named,
    _num,
    _source,
    newest,
    table,
)

MARKER = re.compile(
    r"(<!-- results:(?P<name>[a-z0-9_-]+) -->\n)(?P<body>.*?)(<!-- /results:(?P=name) -->)", re.S
)


DEMO_ROWS = (
    ("ours: unseen person", "ours: unseen person"),
    ("ours: held-out frames of seen people", "ours: held-out frames of seen people"),
    ("pretrained, zero-shot: unseen person", "pretrained model as shipped (zero-shot): unseen person"),
    ("pretrained, zero-shot: held-out frames", "pretrained model as shipped (zero-shot): seen people"),
    ("reference, mean pose: unseen person", "mean pose: unseen person"),
    ("reference, mean pose: seen people", "mean pose: seen people"),
    (
        "reference, pose-oracle floor (MLP): unseen person",
        "pose-oracle floor (2D + depth, MLP): unseen person",
    ),
    ("reference, pose oracle on 2D keypoints only", "pose oracle, 2D keypoints only: unseen person"),
    ("reference, pose-oracle floor (3-NN): seen people", "pose-oracle floor (3-NN): seen people"),
    (
        "retarget (fair, fitted on",
        "retarget (fair, fitted on the training people): unseen person",
    ),
)
PAPER_ROWS = ("DIRI fold 10", "DIRI average from all folds", "DIRI random 90:10")


@table("demo")
def demo_table(records: Records) -> str:
    """`make demo`'s table: the newest demo record of any CPU kind, with the paper's rows (our axes)."""
    from dirigent.evaluation.paper_numbers import TABLE1

    demos = _demo_records(records)
    if not demos:
        return "_No demo record yet: run `make demo`, then `python -m dirigent.utils.records demo ...`._\n"
    rec = max(demos, key=lambda r: (r["date"], r["path"]))
    groups = rec["figures"]["groups"]
    rows = []
    for prefix, label in DEMO_ROWS:
        hit = _group(groups, prefix)
        if hit:
            g = hit[1]
            rows.append(
                [label, g.get("n_frames", ""), _num(g.get("joint_mse")), _num(g.get("cartesian_mse"))]
                + _mm(g.get("axis_error_m"))
            )
    paper = {row.configuration: row for row in TABLE1 if row.experiment.startswith("DIRIGENt (ours)")}
    for name in PAPER_ROWS:
        p = paper[name]
        rows.append(
            [f"paper: {name} (real DIRI, our axes)", "", _num(p.joint_loss), _num(p.cartesian_loss)]
            + [f"{1000 * v:.1f}" for v in p.base_frame]
        )
    plan = rec["figures"].get("plan", {})
    head = ["evaluation", "frames", "joint MSE", "Cartesian MSE", "x, depth (mm)", "y (mm)", "z, height (mm)"]
    note = (
        f"\nPreset `{plan.get('preset', '?')}`, {plan.get('steps', '?')} steps of batch "
        f"{plan.get('batch_size', '?')}; Cartesian MSE in m² (the paper's unit is not stated).\n"
    )
    return _md(head, rows) + note + _source([rec])


@table("demo-by-cpu")
def demo_by_cpu(records: Records) -> str:
    """The newest demo per CPU kind: what the unseen person, the mean pose and the seen people get."""
    rows, used = [], []
    for rec in _demo_records(records):
        groups, plan = rec["figures"]["groups"], rec["figures"].get("plan", {})
        cells = [
            _group(groups, p)
            for p in (
                "ours: unseen person",
                "reference, mean pose: unseen person",
                "ours: held-out frames of seen people",
            )
        ]
        mm = [" / ".join(_mm(c[1]["axis_error_m"])) if c else "" for c in cells]
        rows.append(
            [rec["cpu_kind"], rec["date"], f"`{plan.get('preset', '?')}`, {plan.get('steps', '?')}", *mm]
        )
        used.append(rec)
    head = [
        "CPU kind",
        "date",
        "preset, steps",
        "unseen person x / y / z (mm)",
        "mean pose (unseen)",
        "seen people",
    ]
    return _md(head, rows) + _source(used)


@table("demo-robots")
def demo_robots(records: Records) -> str:
    """`dirigent demo --robot` on imported robots (records robot-NAME[-VARIANT]), newest per name and CPU."""
    rows, used = [], []
    for rec in newest(records.get("demo", []), by_name=True):
        if not _named(rec).startswith("robot-"):
            continue
        f = rec["figures"]
        groups, plan = f["groups"], f.get("plan", {})
        cells = [
            _group(groups, p)
            for p in (
                "ours: unseen person",
                "reference, mean pose: unseen person",
                "reference, pose-oracle floor (MLP): unseen person",
                "ours: held-out frames of seen people",
            )
        ]
        mm = [" / ".join(_mm(c[1]["axis_error_m"])) if c else "" for c in cells]
        beats = ""
        if cells[0] and cells[1]:
            ours, mean = cells[0][1]["axis_error_m"], cells[1][1]["axis_error_m"]
            beats = ", ".join(f"{a} {ours[a] / mean[a]:.2f}x" for a in "xyz")
        rows.append(
            [_named(rec)[6:], rec["cpu_kind"], rec["date"],
             f"`{plan.get('preset', '?')}`, {plan.get('steps', '?')}", *mm, beats, f.get("minutes", "")]
        )  # fmt: skip
        used.append(rec)
    if not rows:
        return (
            "_No record yet: run `dirigent demo --robot DIR`, then "
            "`python -m dirigent.utils.records demo ... --name robot-NAME`._\n"
        )
    head = [
        "robot",
        "CPU kind",
        "date",
        "preset, steps",
        "unseen person x / y / z (mm)",
        "mean pose (unseen)",
        "pose-oracle floor (unseen)",
        "seen people",
        "unseen vs mean pose",
        "whole demo (min)",
    ]
    return _md(head, rows) + _source(used)


@table("deploy-check")
def deploy_check(records: Records) -> str:
    """`benchmarks/deploy_check.py`: a run imitating a video (side-by-side, collision check) and exported."""
    rows, used = [], []
    for rec in newest(records.get("deploy_check", []), by_name=True):
        f = rec["figures"]
        im, onnx, side = f["imitate"], f["onnx"], f["side_by_side"]
        rows.append(
            [_named(rec) or f["robot"], rec["cpu_kind"], rec["date"], f"{f['person']}, {im['frames']}",
             f"{im['frames_per_s']:.1f}", f"{im['latency_ms_median']:.1f}",
             "on" if im["collision_check"] else "**off**", im["self_collisions_stopped"], im["held"],
             f"{side['frames']} x {side['width']}x{side['height']}",
             f"{onnx['max_abs_diff_vs_torch']:.1e} (bar {onnx['bar']:g})"]
        )  # fmt: skip
        used.append(rec)
    if not rows:
        return "_No record yet: `python benchmarks/deploy_check.py --run RUN --data DATA --record`._\n"
    head = ["run", "CPU kind", "date", "video (person, frames)", "imitate frames/s",
            "model latency median (ms)", "collision check", "self-collisions stopped", "frames held",
            "side_by_side.mp4", "ONNX Runtime vs PyTorch (rad)"]  # fmt: skip
    return _md(head, rows) + _source(used)


@table("model-speed")
def model_speed(records: Records) -> str:
    """Inference latency and training throughput per preset and precision, newest per CPU kind and batch."""
    rows, used = [], []
    for rec in newest(records.get("model_speed", []), by_name=True):
        fig = rec["figures"]
        for r in fig["results"]:
            params = f"{r['parameters'] / 1e6:.2f} M" if r.get("parameters") else ""
            rows.append(
                [
                    rec["cpu_kind"],
                    r["variant"],
                    params,
                    f"{r['inference_ms_per_frame']:.1f}",
                    f"{r['train_samples_per_s']:.1f}",
                    fig.get("batch", 6),
                ]
            )
        used.append(rec)
    head = ["CPU kind", "variant", "parameters", "inference, batch 1 (ms)", "training (samples/s)", "batch"]
    return _md(head, rows) + _source(used)


@table("imitate-soak")
def imitate_soak(records: Records) -> str:
    """`benchmarks/imitate_soak.py`: memory and latency over a long stream, newest per CPU kind."""
    rows, used = [], []
    for rec in newest(records.get("imitate_soak", []), by_name=True):
        f = rec["figures"]
        rows.append(
            [
                rec["cpu_kind"],
                f["frames"],
                "on" if f.get("side_by_side_video") else "off",
                f"{f['rss_mb_after_warmup']:.0f} -> {f['rss_mb_end']:.0f} ({f['rss_growth_mb']:+.1f})",
                f"{f['latency_ms_median_first']:.1f} -> {f['latency_ms_median_last']:.1f} "
                f"({f['latency_drift']:.2f}x)",
                f"{f['loop_fps_first']:.1f} -> {f['loop_fps_last']:.1f}",
                "yes" if f.get("passed") else "no",
            ]
        )
        used.append(rec)
    if not rows:
        return "_No record yet: `python benchmarks/imitate_soak.py --run RUN --frames 10000 --record`._\n"
    head = [
        "CPU kind",
        "frames",
        "video",
        "RSS MB, after warm-up -> end (growth)",
        "median latency ms, first -> last window (drift)",
        "loop frames/s, first -> last",
        "flat and no drift",
    ]
    return _md(head, rows) + _source(used)


@table("imitate-speed")
def imitate_speed(records: Records) -> str:
    """`dirigent imitate` end to end, newest per CPU kind and setting."""
    rows, used = [], []
    for rec in newest(records.get("imitate_speed", []), by_name=True):
        f = rec["figures"]
        setting = " ".join(f.get("extra") or []) or "defaults"
        rows.append(
            [
                rec["cpu_kind"],
                f"`{setting}`",
                f.get("frames", ""),
                f"{f['frames_per_s']:.1f}",
                f"{f['latency_ms_median']:.1f} ({f['latency_ms_p95']:.1f})",
            ]
        )
        used.append(rec)
    head = ["CPU kind", "flags", "frames", "frames/s (whole loop)", "model latency, median (p95) ms"]
    return _md(head, rows) + _source(used)


@table("lerobot-interop")
def lerobot_interop(records: Records) -> str:
    """`benchmarks/lerobot_interop.py`: one row per CPU kind and lerobot version (records named
    lerobot-VERSION-pyX.Y for other versions than the default); a run whose lerobot could not be installed
    says so and why, with what lerobot's source says of our info.json fields."""
    rows, used = [], []
    for rec in newest(records.get("lerobot_interop", []), by_name=True):
        f = rec["figures"]
        checks = dict(f.get("checks", {}))
        fields = checks.pop("info_json_fields_known", None)
        known = (
            "" if fields is None else "all" if fields["ok"] else "unknown: " + ", ".join(fields["unknown"])
        )
        python = f.get("python") or (f.get("env") or {}).get("python", "")
        version = f"{f.get('lerobot', '')}" + (
            f" (Python {'.'.join(python.split('.')[:2])})" if python else ""
        )
        if f.get("env_error"):
            reason = f["env_error"].split(": exit")[0]
            first = [ln for ln in f["env_error"].split(": exit", 1)[-1].splitlines() if "ERROR" in ln][:1]
            said = first[0].split("ERROR: ", 1)[-1] if first else ""
            passed = f"not run: `{reason}` failed" + (f" ({said})" if said else "")
            timing = ["", ""]
        else:
            passed = f"{sum(1 for c in checks.values() if c.get('ok'))} of {len(checks)}"
            timing = [f"{f['open_s']:.2f}", f"{f['read_all_s']:.2f}"]
        rows.append([rec["cpu_kind"], version, f.get("frames", ""), passed, known, *timing])
        used.append(rec)
    head = [
        "CPU kind",
        "lerobot",
        "frames",
        "checks passed",
        "info.json fields lerobot's DatasetInfo knows",
        "open (s)",
        "read every frame (s)",
    ]
    return _md(head, rows) + _source(used)


@table("dataset-layout")
def dataset_layout(records: Records) -> str:
    rows, used = [], []
    for rec in newest(records.get("dataset_layout", [])):
        for name, lay in sorted(rec["figures"]["layouts"].items()):
            rows.append(
                [
                    rec["cpu_kind"],
                    name,
                    f"{lay['total_bytes'] / 1e6:.2f}",
                    f"{lay['median_cache_s']:.2f}",
                    f"{lay['median_loader_sps'] / 1000:.1f}k",
                    f"{lay['median_train_samples_per_s']:.1f}",
                ]
            )
        used.append(rec)
    head = [
        "CPU kind",
        "frames stored",
        "on disk (MB)",
        "cache build (s)",
        "DataLoader (samples/s)",
        "`dirigent train` (samples/s)",
    ]
    return _md(head, rows) + _source(used)


@table("sim-speed")
def sim_speed(records: Records) -> str:
    rows, used = [], []
    for rec in newest(records.get("sim_fps", []), by_name=True):
        f = rec["figures"]
        workers = f.get("workers") or "auto"
        for res, r in sorted(f.get("by_resolution", {"": f}).items(), key=lambda kv: int(kv[0] or 0)):
            stages = ", ".join(f"{k} {v:.2f}" for k, v in sorted(r.get("ms_per_frame", {}).items()))
            size = f"{res} px" if res else ""
            fps = f"{r['frames_per_s']:.1f}"
            rows.append([rec["cpu_kind"], _named(rec), size, workers, r.get("frames", ""), fps, stages])
        used.append(rec)
    if not rows:
        return "_No record yet: `python benchmarks/sim_fps.py --record`._\n"
    head = ["CPU kind", "run", "resolution", "workers", "frames", "frames/s", "ms per frame by stage"]
    return _md(head, rows) + _source(used)


@table("sim-floors")
def sim_floors(records: Records) -> str:
    """`sim difficulty`'s floors per seed, before and after a change of the simulator's code."""
    rows, used = [], []
    # The records measured before a change first, then those checked against them.
    for rec in sorted(records.get("sim_floors", []), key=lambda r: ("against" in r["figures"], r["path"])):
        f = rec["figures"]
        against = f.get("against")
        verdict = (
            ""
            if against is None
            else ("within" if not against["failures"] else "; ".join(against["failures"]))
        )
        for r in f["seeds"]:
            cells = [" / ".join(f"{r['floors_mm'][k][a]:.1f}" for a in "xyz") for k in FLOOR_SPLITS]
            rows.append(
                [rec["cpu_kind"], f"`{rec.get('git_commit')}`", r["seed"], r["frames"], *cells, verdict]
            )
        used.append(rec)
    if not rows:
        return "_No record yet: `python benchmarks/sim_floors.py --record`._\n"
    head = ["CPU kind", "commit", "seed", "frames", "unseen person (MLP)", "each person left out (MLP)",
            "random 90:10 (3-NN)", "against the earlier seeds' spread"]  # fmt: skip
    return _md(head, rows) + _source(used)


FLOOR_SPLITS = ("unseen_person", "each_person_left_out", "random")


def pages(root: Path) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def render_page(text: str, records: Records) -> str:
    def fill(m: re.Match) -> str:
        name = m["name"]
        if name not in TABLES:
            raise KeyError(f"unknown results table {name!r}; known: {sorted(TABLES)}")
        return m[1] + TABLES[name](records) + m[4]

    return MARKER.sub(fill, text)


def render_all(root: str | Path = ".") -> dict[Path, tuple[str, str]]:
    """page -> (text on disk, text with its tables generated), for every page with a results marker."""
    root = Path(root)
    records = read_records(root / "docs" / "results")
    out = {}
    for page in pages(root):
        if not page.is_file():
            continue
        text = page.read_text(encoding="utf-8")
        if MARKER.search(text):
            out[page] = (text, render_page(text, records))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dirigent.docs_tables", description=__doc__.splitlines()[0])
    p.add_argument("--root", default=".", help="the repository root")
    p.add_argument("--check", action="store_true", help="only report pages whose tables are stale")
    args = p.parse_args(argv)
    stale = []
    for page, (old, new) in render_all(args.root).items():
        if old != new:
            stale.append(page)
            if not args.check:
                page.write_text(new, encoding="utf-8")
    for page in stale:
        print(("stale: " if args.check else "rewrote: ") + str(page))
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
