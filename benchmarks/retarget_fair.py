"""The alternative practitioners use, made fair: BlazePose 3D + per-axis gains fitted on the training people +
IK (`dirigent.inference.retarget_fit`), against the shipped model and the mean pose, per axis, on new people.

    cp -r outputs/demo/data outputs/retarget/demo-data; cp -r outputs/pretrain/eval/new outputs/retarget/new
    python benchmarks/retarget_fair.py --data outputs/retarget/demo-data --new outputs/retarget/new [--record]

Fits the fair retargeting on the nine training people of DATA (the demo's split: every person but
participant-09, all their recordings; `--fit-recordings 1`: the first of each, as `make demo` does) and
scores, each against the mean pose of those nine people (mm per axis and the ratio, the project's
`dirigent.evaluation.zero_shot` convention):
- participant-09 (every frame) and every person of NEW (people of a phenotype seed nothing trained on);
- rows: `retarget_fair` (every frame: no known pose of the person), `retarget_fair (demo fit)` (fitted on
  one recording per person), `retarget_fair + ... first 3 s` (the same fitted with, and scored after, each
  recording's first 3 s of known poses setting its offsets, as the historic row calibrates), the historic
  `retarget` (each recording's first 3 s with known poses calibrate it, the rest is scored; the rows that
  calibrate get their mean pose on the same frames), `nicol-sim` zero-shot
  (`--model`, `none` to skip) and the mean pose.
BlazePose runs once per episode at 128 px and is cached in OUT/poses-*/ (the datasets are not modified);
its wall and CPU seconds per frame go into the result. Writes OUT/retarget_fair.json (a record with
--record) and prints the table with the per-axis verdict.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("DIRIGENT_PROGRESS", "1")

UNSEEN = "participant-09"
AXES = "xyz"
AXIS_NAMES = {"x": "depth (x)", "y": "lateral (y)", "z": "height (z)"}
MODEL_ROW = "nicol-sim (zero-shot)"
FAIR_ROW = "retarget_fair"
CALIB = 45
"""The historic row's calibration: 3 s at 15 frames/s."""


def _detect(meta: Any, episodes: list[int], cache: Path, size: int, timing_path: Path) -> dict:
    """Per-episode cached detections; the wall and the detector's CPU seconds of each episode detected now
    are added to TIMING (a JSON kept across resumed calls, written after every episode)."""
    import json

    from dirigent.inference.retarget_report import detect_episodes
    from dirigent.utils.io import write_json_atomic

    out = {}
    for e in episodes:
        t0, c0 = time.time(), resource.getrusage(resource.RUSAGE_CHILDREN)
        fresh = not (cache / f"episode_{e:06d}.npz").exists()
        out.update(detect_episodes(meta, [e], cache, size=size, progress_bar=False))
        if fresh:
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            timing = json.loads(timing_path.read_text()) if timing_path.exists() else {}
            for k, v in (("frames", int(meta.episodes[e]["length"])), ("wall_s", time.time() - t0),
                         ("cpu_s", c1.ru_utime - c0.ru_utime + c1.ru_stime - c0.ru_stime)):  # fmt: skip
                timing[k] = timing.get(k, 0) + v
            write_json_atomic(timing_path, timing)
            print(f"detected {cache / str(e)}: {timing}", flush=True)
    return out


def person_rows(
    metrics: dict[str, Any], ee: np.ndarray, person: np.ndarray, reference: np.ndarray
) -> dict[str, dict[str, Any]]:
    """person -> {n_frames, model_m, mean_pose_m, ratio} from a method's per-participant metrics; the mean
    pose error over the same frames (`ee` [N, arms, 3] and `person` [N] of the frames it scored)."""
    out = {}
    for p, m in sorted(metrics["per_participant"].items()):
        ref = np.abs(ee[person == p] - reference).reshape(-1, 3).mean(axis=0)
        model = {a: float(m["axis_error_m"][a]) for a in AXES}
        mean = dict(zip(AXES, ref.tolist(), strict=True))
        out[p] = {"n_frames": int(m["n_frames"]), "model_m": model, "mean_pose_m": mean,
                  "ratio": {a: model[a] / mean[a] for a in AXES}}  # fmt: skip
    return out


def _mean_rows(ee: np.ndarray, person: np.ndarray, reference: np.ndarray) -> dict[str, dict[str, Any]]:
    out = {}
    for p in sorted(set(person.tolist())):
        err = dict(
            zip(AXES, np.abs(ee[person == p] - reference).reshape(-1, 3).mean(axis=0).tolist(), strict=True)
        )
        out[p] = {"n_frames": int((person == p).sum()), "model_m": err, "mean_pose_m": err,
                  "ratio": dict.fromkeys(AXES, 1.0)}  # fmt: skip
    return out


def model_rows(model: str, data: Path, new: Path, reference: np.ndarray, p9_frames: np.ndarray) -> dict:
    """The shipped model zero-shot: participant-09's frames of DATA, every frame of NEW."""
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.evaluation.zero_shot import end_effectors, person_scores

    m = evaluate(model, data, split="all", test_indices=p9_frames, figures=False, write=False)
    pos, who = end_effectors(data)
    rows = person_rows(m, pos[p9_frames], who[p9_frames], reference)
    rows.update(person_scores(model, new, reference))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="a copy of the demo's recording of ten people")
    ap.add_argument("--new", type=Path, required=True, help="a copy of recordings of new-seed people")
    ap.add_argument("--out", type=Path, default=Path("outputs/retarget"))
    ap.add_argument("--unseen", default=UNSEEN, help="the held-out person of DATA")
    ap.add_argument("--model", default="nicol-sim", help="the shipped model scored zero-shot (none: skip)")
    ap.add_argument("--size", type=int, default=128, help="frames are resized to this for BlazePose")
    ap.add_argument(
        "--time-demo-stage",
        action="store_true",
        help="also time `dirigent demo`'s retargeting stage from scratch (OUT/demo-stage: BlazePose on its "
        "frames, the fit, the row)",
    )
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/retarget_fair/")
    args = ap.parse_args(argv)

    from dirigent.data import load_meta
    from dirigent.evaluation.zero_shot import mean_pose
    from dirigent.inference.retarget_fit import fit_retarget, score_fair, score_historic
    from dirigent.inference.retarget_report import episodes_data, first_recordings
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    meta, new_meta = load_meta(args.data), load_meta(args.new)
    if args.unseen not in meta.participants:
        ap.error(f"{args.data} has no {args.unseen}")
    train_people = [p for p in meta.participants if p != args.unseen]
    reference = mean_pose(args.data, train_people)
    fit_all, fit_demo = first_recordings(meta, train_people, None), first_recordings(meta, train_people, 1)
    test_eps = first_recordings(meta, [args.unseen], None)
    new_eps = list(range(len(new_meta.episodes)))
    timing_path = args.out / "detect_timing.json"
    order = test_eps + fit_demo + [e for e in fit_all if e not in fit_demo]  # what make demo needs first
    poses = _detect(
        meta, order[: len(test_eps) + len(fit_demo)], args.out / "poses-demo", args.size, timing_path
    )
    new_poses = _detect(new_meta, new_eps, args.out / "poses-new", args.size, timing_path)
    poses.update(_detect(meta, order, args.out / "poses-demo", args.size, timing_path))
    import json

    timing = (
        json.loads(timing_path.read_text())
        if timing_path.exists()
        else {"frames": 0, "wall_s": 0, "cpu_s": 0}
    )

    tests = {"demo": episodes_data(meta, test_eps, poses), "new": episodes_data(new_meta, new_eps, new_poses)}
    rows: dict[str, dict[str, Any]] = {}
    fits, seconds = {}, {}
    variants = (
        (FAIR_ROW, fit_all, 0, "fit.json"),
        (f"{FAIR_ROW} (demo fit: one recording per person)", fit_demo, 0, "fit_demo.json"),
        (
            f"{FAIR_ROW} + each recording's first 3 s (known poses) set its offsets",
            fit_all,
            CALIB,
            "fit_calib.json",
        ),
    )
    for name, eps, calib, file in variants:
        t0 = time.time()
        tr = episodes_data(meta, eps, poses)
        arrays = (tr["world"], tr["found"], tr["ee"], tr["episode"], tr["person"])
        fit = fit_retarget(tr["robot"], *arrays, meta.fps, calibration_frames=calib)
        seconds[f"{name}: fit"] = round(time.time() - t0, 1)
        fits[name] = fit.to_dict()
        fit.save(args.out / file)
        rows[name] = {}
        t0 = time.time()
        for te in tests.values():
            m = score_fair(te["robot"], fit, te["world"], te["found"], te["actions"], te["episode"],
                           te["person"], meta.fps)  # fmt: skip
            k = m["scored_mask"]
            rows[name].update(person_rows(m, te["ee"][k], te["person"][k], reference))
        seconds[f"{name}: score"] = round(time.time() - t0, 1)
    rows["retarget (historic: one gain, first 3 s calibrate)"] = {}
    for te in tests.values():
        m, scored = score_historic(te["robot"], te["world"], te["found"], te["actions"], te["episode"],
                                   te["person"], meta.fps)  # fmt: skip
        rows["retarget (historic: one gain, first 3 s calibrate)"].update(
            person_rows(m, te["ee"][scored], te["person"][scored], reference)
        )
    if args.model != "none":
        t0 = time.time()
        rows[MODEL_ROW] = model_rows(args.model, args.data, args.new, reference, tests["demo"]["frames"])
        seconds[MODEL_ROW] = round(time.time() - t0, 1)
    rows["mean pose (training people)"] = {}
    for te in tests.values():
        rows["mean pose (training people)"].update(_mean_rows(te["ee"], te["person"], reference))

    from dirigent.evaluation.zero_shot import average

    demo_stage = None
    if args.time_demo_stage:  # what `make demo` adds: detection of its frames from scratch, the fit, the row
        import shutil

        from dirigent.inference.retarget_report import demo_groups

        shutil.rmtree(args.out / "demo-stage", ignore_errors=True)
        t0 = time.time()
        groups = demo_groups(args.out / "demo-stage", args.data, meta, args.unseen, "on")
        row = json.loads((args.out / "demo-stage" / "retarget" / "row.json").read_text())
        frames = sum(int(meta.episodes[e]["length"]) for e in fit_demo + test_eps)
        demo_stage = {"seconds": round(time.time() - t0, 1), "detect_seconds": row["detect_seconds"],
                      "frames": frames, "groups": groups}  # fmt: skip
    new_people = sorted(set(tests["new"]["person"].tolist()))
    for r in rows.values():
        r["new people (average)"] = average(r, new_people)
    result = {
        "rows": rows,
        "verdict": verdict(rows),
        "best_retarget": best_retarget(rows),
        "unseen": args.unseen,
        "train_people": train_people,
        "new_people": new_people,
        "fits": fits,
        "detection": {
            **timing,
            "size": args.size,
            "frames_per_s_wall": timing["frames"] / max(timing["wall_s"], 1e-9),
            "cpu_s_per_frame": timing["cpu_s"] / max(timing["frames"], 1),
        },  # fmt: skip
        "seconds": seconds,
        "demo_stage": demo_stage,
        "model": args.model,
        "cpu": cpu_info(),
        "date": time.strftime("%Y-%m-%d"),
        "data": str(args.data),
        "new": str(args.new),
    }
    write_json_atomic(args.out / "retarget_fair.json", result)
    print(table(result))
    if args.record:
        from dirigent.utils.records import command_line, write_record

        write_record("retarget_fair", result, command_line(argv))
    return 0


def _winner(rows: dict[str, dict[str, Any]], group: str, a: str, other: str) -> str:
    d = rows[other][group]["model_m"][a] - rows[MODEL_ROW][group]["model_m"][a]
    return "tie" if abs(d) < 1e-3 else ("nicol-sim" if d > 0 else other)


def verdict(rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, str]]:
    """Per group (participant-09, the new people's average, each new person) and axis: which of the model
    and the fair retargeting has the smaller error (`tie` within 1 mm)."""
    if MODEL_ROW not in rows or FAIR_ROW not in rows:
        return {}
    out: dict[str, dict[str, str]] = {}
    for group in (UNSEEN, "new people (average)", *[p for p in rows[FAIR_ROW] if p.startswith("new-")]):
        if group in rows[MODEL_ROW] and group in rows[FAIR_ROW]:
            out[group] = {a: _winner(rows, group, a, FAIR_ROW) for a in AXES}
    return out


def best_retarget(rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per group and axis the best of every retargeting row (the fair ones, the calibrated one, the
    historic one) against the model: {row, mm, model_mm, winner}."""
    if MODEL_ROW not in rows:
        return {}
    names = [k for k in rows if k.startswith("retarget")]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for group in verdict(rows):
        out[group] = {}
        for a in AXES:
            best = min(names, key=lambda k: rows[k][group]["model_m"][a])
            out[group][a] = {"row": best, "mm": 1e3 * rows[best][group]["model_m"][a],
                             "model_mm": 1e3 * rows[MODEL_ROW][group]["model_m"][a],
                             "winner": _winner(rows, group, a, best)}  # fmt: skip
    return out


def table(result: dict[str, Any]) -> str:
    """Markdown: per method, participant-09 and the new people's average, mm (x the mean pose) per axis."""
    groups = (result["unseen"], "new people (average)")
    lines = ["| method | " + " | ".join(f"{g} x / y / z mm (x the mean pose)" for g in groups) + " |",
             "| --- | --- | --- |"]  # fmt: skip
    for name, r in result["rows"].items():
        cells = [" / ".join(f"{1e3 * r[g]['model_m'][a]:.0f} ({r[g]['ratio'][a]:.2f}x)" for a in AXES)
                 if g in r else "" for g in groups]  # fmt: skip
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for group, v in result["verdict"].items():
        lines.append("")
        lines.append(f"{group}: " + ", ".join(f"{AXIS_NAMES[a]} {w}" for a, w in v.items()))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
