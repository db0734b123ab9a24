"""The results tables of the pretrained model's pages (docs/pretrained.md): `dirigent pretrain`'s zero-shot
scores, the bodies curve, the fine-tune comparison and its WiSE-FT alpha, new people scored by a demo run, and
the fair retargeting baseline. They register in `dirigent.utils.tables.TABLES`; `dirigent.docs_tables` imports
this module."""

from __future__ import annotations

from typing import Any

from dirigent.utils.tables import Records, _demo_records, _group, _md, _named, _source, newest, table


@table("new-person")
def new_person(records: Records) -> str:
    """New simulated people scored by a demo run (benchmarks/new_person.py), newest per CPU kind."""
    rows, used = [], []
    for rec in newest(records.get("new_person", [])):
        f = rec["figures"]
        runs = [f] if "people" in f else [v for _, v in sorted(f.items())]
        for run in runs:
            label = f" ({run['run']})" if len(runs) > 1 else ""
            for person, p in sorted(run["people"].items()):
                rows.append(
                    [
                        rec["cpu_kind"],
                        person + label,
                        p["frames"],
                        " / ".join(f"{p['ours_mm'][a]:.0f}" for a in "xyz"),
                        " / ".join(f"{p['mean_pose_mm'][a]:.0f}" for a in "xyz"),
                        " / ".join(f"{p['ratio'][a]:.2f}" for a in "xyz"),
                    ]
                )
            if "average" in run:  # the bars are on the average over the new people
                avg = run["average"]
                rows.append(
                    [
                        rec["cpu_kind"],
                        f"average of {len(run['people'])}{label}",
                        "",
                        " / ".join(f"{avg['ours_mm'][a]:.0f}" for a in "xyz"),
                        " / ".join(f"{avg['mean_pose_mm'][a]:.0f}" for a in "xyz"),
                        " / ".join(f"{avg['ratio'][a]:.2f}" for a in "xyz"),
                    ]
                )
        used.append(rec)
    head = ["CPU kind", "person", "frames", "ours x / y / z (mm)", "mean pose (mm)", "ratio"]
    return _md(head, rows) + _source(used)


def _person_cells(row: dict[str, Any]) -> list[str]:
    m, ref, q = row["model_m"], row["mean_pose_m"], row["ratio"]
    return [
        " / ".join(f"{1000 * m[a]:.0f}" for a in "xyz"),
        " / ".join(f"{1000 * ref[a]:.0f}" for a in "xyz"),
        " / ".join(f"{q[a]:.2f}x" for a in "xyz"),
    ]


@table("pretrained")
def pretrained_table(records: Records) -> str:
    """The shipped model zero-shot (`dirigent pretrain`'s scores): the ten default people, new-seed people."""
    from dirigent.pretrained.card import PAPER_FOLD10_M

    recs = newest([r for r in records.get("pretrained", []) if not _named(r)])  # NICOL's (unnamed)
    if not recs:
        return "_No record yet: run `dirigent pretrain`, then record its summary._\n"
    rec = max(recs, key=lambda r: (r["date"], r["path"]))
    s, info = rec["figures"]["scores"], rec["figures"]["info"]
    rows = []
    for person, row in s["default_people"].items():
        tag = " (the demo's unseen person)" if person == "participant-09" else ""
        rows.append([f"{person}{tag}", row["n_frames"], *_person_cells(row)])
    for person, row in s["new_people"].items():
        rows.append([f"{person} (new, seed {s['new_people_seed']})", row["n_frames"], *_person_cells(row)])
    average = s["new_people_average"]
    rows.append([f"average of the {len(s['new_people'])} new people", "", *_person_cells(average)])
    paper = " / ".join(f"{1000 * PAPER_FOLD10_M[a]:.0f}" for a in "xyz")
    rows.append(["paper: DIRI fold 10 (a real unseen person)", "", paper, "", ""])
    head = ["person", "frames", "x (depth) / y / z mm", "mean pose x / y / z mm", "x the mean pose"]
    cfg = info["config"]
    note = (
        f"\n`{cfg['preset']}` network, {info['steps']} steps of batch {cfg['batch_size']} on "
        f"{info['frames']} recorded frames (90 % trained on) of {cfg['bodies']} "
        f"simulated people (phenotype seed {cfg['body_seed']}), {info['train_minutes']} min of training; "
        "the mean pose is that of the demo's nine training people.\n"
    )
    return _md(head, rows) + note + _source([rec])


@table("pretrained-robots")
def pretrained_robots(records: Records) -> str:
    """`dirigent pretrain --robot` for imported robots (records named after the model), zero-shot."""
    rows, used = [], []
    for rec in newest([r for r in records.get("pretrained", []) if _named(r)], by_name=True):
        s, info = rec["figures"]["scores"], rec["figures"]["info"]
        cfg, model = info["config"], _named(rec)
        unseen = s["default_people"]["participant-09"]
        average = s["new_people_average"]
        budget = f"{cfg['bodies']} bodies, {info['steps']} steps, {info['train_minutes']} min"
        rows.append([model, rec["cpu_kind"], "participant-09 (the demo's unseen person)", budget,
                     *_person_cells(unseen)])  # fmt: skip
        label = f"average of {len(s['new_people'])} new people (seed {s['new_people_seed']})"
        rows.append([model, rec["cpu_kind"], label, "", *_person_cells(average)])
        used.append(rec)
    if not rows:
        return (
            "_No record yet: run `dirigent pretrain --robot DIR --name NAME`, then "
            "`python -m dirigent.utils.records pretrained OUT/summary.json --name NAME`._\n"
        )
    head = ["model", "CPU kind", "person", "pretraining", "x (depth) / y / z mm", "mean pose x / y / z mm",
            "x the mean pose"]  # fmt: skip
    return _md(head, rows) + _source(used)


def _ratio_cells(s: dict[str, Any], groups: tuple[str, ...]) -> list[str]:
    """mm (x the mean pose) per axis, one cell per group of a scores dict."""
    return [
        " / ".join(f"{1000 * s[g]['model_m'][a]:.0f} ({s[g]['ratio'][a]:.2f}x)" for a in "xyz")
        for g in groups
    ]


@table("finetune")
def finetune_table(records: Records) -> str:
    """`benchmarks/finetune.py`: fine-tune methods of the pretrained model at equal minutes."""
    recs = newest(records.get("finetune", []))
    if not recs:
        return "_No record yet: `python benchmarks/finetune.py ... --record`._\n"
    rows, used = [], []
    for rec in recs:
        for name, v in rec["figures"]["variants"].items():
            groups = ("seen people (held-out frames)", "participant-09", "new people (average)")
            cells = _ratio_cells(v["scores"], groups)
            rows.append([rec["cpu_kind"], name, v.get("steps") or "", v.get("train_minutes") or "", *cells])
        used.append(rec)
    head = ["CPU kind", "fine-tune", "steps", "minutes", "seen people x / y / z mm", "participant-09",
            "new people (average)"]  # fmt: skip
    return _md(head, rows) + _source(used)


@table("retarget-fair")
def retarget_fair_table(records: Records) -> str:
    """`benchmarks/retarget_fair.py`: the fair retargeting against the shipped model and the mean pose, per
    axis, on participant-09 and the new-seed people; then who wins each axis."""
    recs = newest(records.get("retarget_fair", []))
    if not recs:
        return "_No record yet: `python benchmarks/retarget_fair.py ... --record`._\n"
    rec = max(recs, key=lambda r: (r["date"], r["path"]))
    f = rec["figures"]
    rows = []
    for group in (f["unseen"], "new people (average)"):
        for name, r in f["rows"].items():
            if group in r:
                g = r[group]
                frames = g.get("n_frames", f"{g.get('n_people', '')} people")
                rows.append([group, name, frames, *_person_cells(g)[::2]])
    head = ["person", "method", "frames", "x (depth) / y / z mm", "x the mean pose"]
    fair, model = f["rows"].get("retarget_fair", {}), f["rows"].get("nicol-sim (zero-shot)", {})
    verdict = []
    for group, v in f["verdict"].items():
        cells = [
            f"{v[a]} ({1000 * model[group]['model_m'][a]:.0f} vs {1000 * fair[group]['model_m'][a]:.0f})"
            for a in "xyz"
        ]
        verdict.append([group, *cells])
    fit = f["fits"]["retarget_fair"]
    det = f["detection"]
    note = (
        f"\nThe fit (nine training people, {fit['n_frames']} frames with a person): "
        + (
            "the camera's axes"
            if fit["frame"] == "camera"
            else f"the person's frame from the {fit['frame']} line"
        )
        + (", vectors over arm length" if fit["normalise"] else "")
        + f", {fit.get('slope', 'pooled')} slope, shrink "
        + " / ".join(f"{s:g}" for s in fit["shrink"])
        + " (x / y / z, leave-one-person-out), gains right arm "
        + " / ".join(f"{g:.2f}" for g in fit["gain"]["right"])
        + ", left arm "
        + " / ".join(f"{g:.2f}" for g in fit["gain"]["left"])
        + f". BlazePose at {det['size']} px: {det['cpu_s_per_frame'] * 1000:.0f} ms of CPU per frame "
        f"({det['frames']} frames detected for this record)"
        + (
            f"; `dirigent demo`'s stage from scratch: {f['demo_stage']['seconds'] / 60:.1f} min for "
            f"{f['demo_stage']['frames']} frames ({f['demo_stage']['detect_seconds'] / 60:.1f} min of it "
            "BlazePose)"
            if f.get("demo_stage")
            else ""
        )
        + ".\n\n"
    )
    verdict_head = ["who wins (nicol-sim vs retarget_fair, mm)", "x (depth)", "y (lateral)", "z (height)"]

    def short(row: str) -> str:
        if row.startswith("retarget (historic"):
            return "retarget (historic)"
        if "first 3 s" in row:
            return "retarget_fair + 3 s calibration"
        return row.replace(": one recording per person", "")

    best = []
    for group, v in f.get("best_retarget", {}).items():
        cells = [f"{short(v[a]['winner'])} ({v[a]['model_mm']:.0f} vs {v[a]['mm']:.0f}, {short(v[a]['row'])})"
                 for a in "xyz"]  # fmt: skip
        best.append([group, *cells])
    best_head = [
        "nicol-sim vs the best retargeting row per axis (mm)",
        "x (depth)",
        "y (lateral)",
        "z (height)",
    ]
    return _md(head, rows) + note + _md(verdict_head, verdict) + "\n" + _md(best_head, best) + _source([rec])


@table("bodies-curve")
def bodies_curve(records: Records) -> str:
    """`benchmarks/bodies_curve.py`: zero-shot accuracy of pretrained models against the bodies they saw."""
    recs = newest(records.get("bodies_curve", []))
    if not recs:
        return "_No record yet: `python benchmarks/bodies_curve.py OUT... --record`._\n"
    groups = ("participant-09", "ten default people", "new people")
    rows = []
    for rec in recs:
        for p in rec["figures"]["points"]:
            per_body = f"{p['seconds_per_body']:g}"
            rows.append([rec["cpu_kind"], p["bodies"], per_body, p["frames"], p["steps"], p["train_minutes"],
                         *_ratio_cells(p["scores"], groups)])  # fmt: skip
    head = ["CPU kind", "bodies", "s per body", "frames", "steps", "train min", "participant-09 x / y / z mm",
            "ten default people (average)", "new-seed people (average)"]  # fmt: skip
    return _md(head, rows) + _source(recs)


@table("wise-alpha")
def wise_alpha(records: Records) -> str:
    """`benchmarks/wise_alpha.py`: the WiSE-FT mix of a fine-tune, per alpha, and the alpha its rule chose."""
    recs = newest(records.get("wise_alpha", []))
    if not recs:
        return "_No record yet: `python benchmarks/wise_alpha.py ... --record`._\n"
    groups = ("seen people (held-out frames)", "participant-09", "new people (average)")
    rows, notes = [], []
    for rec in recs:
        f = rec["figures"]
        rows.append([rec["cpu_kind"], "0 (nicol-sim zero-shot)", *_ratio_cells(f["zero-shot"], groups)])
        for alpha, s in sorted(f["alphas"].items(), key=lambda kv: float(kv[0])):
            mark = " (chosen)" if f.get("chosen") is not None and float(alpha) == f["chosen"] else ""
            rows.append([rec["cpu_kind"], alpha + mark, *_ratio_cells(s, groups)])
        notes.append(
            f"{rec['cpu_kind']}: rule (fixed before the sweep): the largest alpha with the new people within "
            f"{f['tolerance']:.0%} of zero-shot on every axis; it chose {f.get('chosen')}."
        )
    head = ["CPU kind", "alpha", "seen people x / y / z mm", "participant-09", "new people (average)"]
    return _md(head, rows) + "\n" + "".join(f"{n}\n" for n in notes) + _source(recs)


BARS = {"x": 0.85, "y": 0.40, "z": 0.45}
"""The bars for new people (x the mean pose), on participant-09 and on new-seed people's average."""


@table("new-people-bars")
def new_people_bars(records: Records) -> str:
    """The shipped model and the demo's fine-tuned run against the bars, per CPU kind where both a demo record
    and a new_person record scoring both exist: participant-09 (demo record), the new-seed people's average
    (new_person record) and the seen people's held-out frames."""
    demos = {r["cpu_kind"]: r for r in newest(_demo_records(records))}
    rows, used = [], []
    for rec in newest(records.get("new_person", [])):
        f, demo = rec["figures"], demos.get(rec["cpu_kind"])
        run = next((k for k in f if k.endswith("demo/run")), None)
        if demo is None or "nicol-sim" not in f or run is None:
            continue
        groups = demo["figures"]["groups"]
        ref09 = _group(groups, "reference, mean pose: unseen person")[1]["axis_error_m"]
        for label, model, prefix in (("`nicol-sim` (zero-shot)", "nicol-sim", "pretrained, zero-shot"),
                                     ("the demo's fine-tuned run", run, "ours")):  # fmt: skip
            p09 = _group(groups, f"{prefix}: unseen person")[1]["axis_error_m"]
            seen = _group(groups, f"{prefix}: held-out frames")[1]["axis_error_m"]
            avg = f[model]["average"]
            cells = [
                " / ".join(f"{p09[a] / ref09[a]:.2f}x" for a in "xyz"),
                " / ".join(f"{avg['ratio'][a]:.2f}x" for a in "xyz"),
                " / ".join(f"{1000 * seen[a]:.0f}" for a in "xyz"),
            ]
            rows.append([rec["cpu_kind"], label, *cells])
        rows.append([rec["cpu_kind"], "bars", " / ".join(f"{BARS[a]:.2f}x" for a in "xyz"),
                     " / ".join(f"{BARS[a]:.2f}x" for a in "xyz"), "below nicol-sim's"])  # fmt: skip
        used += [demo, rec]
    if not rows:
        return "_No record yet: a demo record, and a new_person one of nicol-sim and the demo's run._\n"
    head = ["CPU kind", "model", "participant-09 x / y / z (x the mean pose)", "new-seed people (average)",
            "seen people's held-out frames (mm)"]  # fmt: skip
    return _md(head, rows) + _source(used)
