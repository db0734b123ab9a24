"""Which fine-tune of a pretrained model keeps a new person's accuracy: methods at equal CPU minutes.

    python benchmarks/finetune.py --init-from nicol-sim --data outputs/pretrain/eval/default \\
        --new outputs/pretrain/eval/new --minutes 10 --variants full,frozen,lowlr [--record]

Each variant fine-tunes `--init-from` on the demo's split of DATA (the ten default people: train on nine
and 90 % of their frames, hold out participant-09) exactly as `dirigent demo --init-from` does (preset of
the run, the `cpu` recipe, the same step count for every variant: what `--minutes` of the full fine-tune
gives here, timed first; each capped at `--minutes`), then scores: the seen people's held-out frames, the
unseen participant-09, and every person of NEW (people of a phenotype seed nothing trained on), each
against the mean pose of the nine training people. `zero-shot` (no fine-tune) is always scored too.
Writes OUT/finetune.json (and a record with --record) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("DIRIGENT_PROGRESS", "1")

VARIANTS: dict[str, list[str]] = {
    "full": [],  # today's `dirigent demo --init-from`: every weight, the cpu recipe's 5e-4
    "frozen": ["--freeze-image-encoder"],
    "lowlr": ["--lr", "5e-5"],
    "frozen-lowlr": ["--freeze-image-encoder", "--lr", "5e-5"],
    # rehearsal: half of the training frames from --replay (a recording of some pretraining bodies)
    "replay": ["--replay", "{replay}", "--replay-fraction", "0.5"],
    "l2sp": ["--l2-sp", "50"],  # pulled back 2.5 % a step at the peak lr (5e-4 x 50)
    "replay-l2sp": ["--replay", "{replay}", "--replay-fraction", "0.5", "--l2-sp", "50"],
    # WiSE-FT: the saved weights are the mean of the fine-tuned and the pretrained ones
    "wise": ["--wise-ft", "0.5"],
    "replay-wise": ["--replay", "{replay}", "--replay-fraction", "0.5", "--wise-ft", "0.5"],
}
UNSEEN = "participant-09"
SPLIT = f"person={UNSEEN}+random"


def scores(run: str | Path, data: Path, new: Path, reference: Any, test: Any) -> dict[str, Any]:
    """Seen people's held-out frames, the unseen person (the demo's split) and each new person."""
    import numpy as np

    from dirigent.demo import _aggregate
    from dirigent.evaluation.evaluate import evaluate
    from dirigent.evaluation.zero_shot import AXES, average, end_effectors, person_scores

    m = evaluate(run, data, split=SPLIT, test_indices=test, figures=False, write=False)
    pos, who = end_effectors(data)
    seen = [p for p in m["per_participant"] if p != UNSEEN]
    rows: dict[str, Any] = {}
    for group, people in (("seen people (held-out frames)", seen), (UNSEEN, [UNSEEN])):
        agg = _aggregate(m["per_participant"], people)  # frame-weighted, as the demo's report
        model = agg["axis_error_m"]
        idx = test[np.isin(who[test], people)]
        ref = dict(zip(AXES, np.abs(pos[idx] - reference).reshape(-1, 3).mean(axis=0).tolist(), strict=True))
        rows[group] = {"n_frames": agg["n_frames"], "model_m": model, "mean_pose_m": ref,
                       "ratio": {a: model[a] / ref[a] for a in AXES}}  # fmt: skip
    per_new = person_scores(run, new, reference)
    rows["new people (average)"] = average(per_new, sorted(per_new))
    rows["new people"] = per_new
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--init-from", default="nicol-sim", help="pretrained run or shipped name")
    ap.add_argument("--data", type=Path, required=True, help="the demo's recording of the ten people")
    ap.add_argument("--new", type=Path, required=True, help="recordings of new-seed people")
    ap.add_argument("--out", type=Path, default=Path("outputs/finetune"))
    ap.add_argument("--minutes", type=float, default=10.0, help="fine-tuning budget per variant")
    ap.add_argument("--variants", default="full,frozen,lowlr", help=f"comma list of {sorted(VARIANTS)}")
    ap.add_argument("--steps", type=int, default=None, help="step count (default: timed, full variant)")
    ap.add_argument("--replay", type=Path, default=None, help="the replay variants' dataset (--replay)")
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/finetune/")
    ap.add_argument("train_flags", nargs="*", help="after --: more `dirigent train` flags for every variant")
    args = ap.parse_args(argv)
    names = [v for v in args.variants.split(",") if v]
    unknown = sorted(set(names) - set(VARIANTS))
    if unknown:
        ap.error(f"unknown variants {unknown}; choose from {sorted(VARIANTS)}")
    if args.replay is None and any("{replay}" in VARIANTS[n] for n in names):
        ap.error("the replay variants need --replay DATA (a recording of pretraining bodies)")

    from dirigent.cli import run_or_exit
    from dirigent.data import load_meta, make_split
    from dirigent.demo import _run_preset, calibrate
    from dirigent.evaluation.zero_shot import mean_pose
    from dirigent.pretrained import resolve_run
    from dirigent.training.budget import train_within_budget, training_state
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic

    meta = load_meta(args.data)
    train_idx, test = make_split(meta, SPLIT, 0)
    nine = [p for p in meta.participants if p != UNSEEN]
    reference = mean_pose(args.data, nine)
    preset = _run_preset(resolve_run(args.init_from))
    args.out.mkdir(parents=True, exist_ok=True)
    result_path = args.out / "finetune.json"
    result = json.loads(result_path.read_text()) if result_path.exists() else {"variants": {}}
    if args.steps is None and "steps" not in result:
        plan = calibrate(preset, "cpu", None)
        result["steps"] = int(0.85 * plan["samples_per_s"] * 60 * args.minutes / plan["batch_size"])
        result["timing"] = plan
    steps = int(args.steps or result["steps"])
    if "zero-shot" not in result["variants"]:
        zero = scores(args.init_from, args.data, args.new, reference, test)
        result["variants"]["zero-shot"] = {"scores": zero}
    for name in names:
        if name in result["variants"]:
            continue
        run = args.out / name
        flags = [str(args.replay) if f == "{replay}" else f for f in VARIANTS[name]]
        argv_train = ["--data", str(args.data), "--split", SPLIT, "--preset", preset, "--recipe", "cpu",
                      "--epochs", "20", "--max-steps", str(steps), "--schedule-steps", str(steps),
                      "--seed", "0", "--init-from", str(args.init_from), "--no-calibrate",
                      *args.train_flags, *flags]  # fmt: skip
        train_within_budget(argv_train, run, args.minutes, lambda a: run_or_exit(a, "finetune"))
        state = training_state(run) or {}
        result["variants"][name] = {
            "flags": flags,
            "minutes_budget": args.minutes,
            "steps": state.get("step"),
            "train_minutes": round(float(state.get("train_seconds", 0.0)) / 60, 2),
            "scores": scores(run, args.data, args.new, reference, test),
        }
        write_json_atomic(result_path, result)
    result.update(init_from=str(args.init_from), minutes=args.minutes, split=SPLIT, cpu=cpu_info(),
                  date=time.strftime("%Y-%m-%d"), train_frames=int(len(train_idx)),
                  new_people=sorted(result["variants"]["zero-shot"]["scores"]["new people"]))  # fmt: skip
    write_json_atomic(result_path, result)
    print(table(result))
    if args.record:
        from dirigent.utils.records import command_line, write_record

        write_record("finetune", result, command_line(argv))
    return 0


def table(result: dict[str, Any]) -> str:
    """Markdown: per variant, mm and x-the-mean-pose for the seen, the unseen and the new people."""
    lines = ["| variant | steps | min | seen x / y / z mm | participant-09 x / y / z "
             "| new people x / y / z |", "| --- | ---: | ---: | --- | --- | --- |"]  # fmt: skip
    for name, v in result["variants"].items():
        s = v["scores"]
        cells = []
        for group in ("seen people (held-out frames)", UNSEEN, "new people (average)"):
            m, q = s[group]["model_m"], s[group]["ratio"]
            cells.append(" / ".join(f"{1e3 * m[a]:.0f} ({q[a]:.2f}x)" for a in "xyz"))
        lines.append(f"| {name} | {v.get('steps', 0) or 0} | {v.get('train_minutes', 0) or 0} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
