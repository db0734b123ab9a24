"""How much of the fine-tune to keep: WiSE-FT's alpha, chosen on people the final check never sees.

    python benchmarks/wise_alpha.py --run outputs/finetune/replay-wise --init-from nicol-sim \\
        --data outputs/pretrain/eval/default --new outputs/pretrain/eval/new \\
        --alphas 0.2,0.3,0.4,0.5,0.6,0.8,1 [--record]

A fine-tune's own weights are its EMA's (training_state/, kept apart when trained with `--wise-ft`), else
its trained ones; the WiSE-FT model is alpha x those + (1 - alpha) x the `--init-from` weights. Each alpha
here is that mix, written as a run of its own (OUT/alpha-A) with no retraining, and scored as
`benchmarks/finetune.py` scores a variant: the seen people's held-out frames, participant-09 and every
person of NEW. The choice rule is fixed before looking: the largest alpha (the most fit to the people
trained on) whose average error on the NEW people is within `--tolerance` of the pretrained model's on every
axis. Writes OUT/wise_alpha.json, a PNG of error against alpha, and a record with --record.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

GROUPS = ("seen people (held-out frames)", "participant-09", "new people (average)")


def mixed_run(run: Path, init: Path, alpha: float, dest: Path) -> Path:
    """`run` with its saved weights replaced by alpha x its EMA + (1 - alpha) x `init`'s weights."""
    import torch
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    from dirigent.models.checkpoint import CONFIG_NAME, WEIGHTS_NAME, sha256
    from dirigent.training.checkpoint import EMA_WEIGHTS_FILE, PRETRAINED, RAW_WEIGHTS_FILE
    from dirigent.utils.io import read_json, write_json_atomic

    if dest.exists():  # written by an earlier call (renamed into place when complete)
        return dest
    last = run / "checkpoints" / "last"
    if not (run / "train_config.json").exists():
        raise FileNotFoundError(f"{run}/train_config.json: not there; not a `dirigent train --init-from` run")
    wise = float(read_json(run / "train_config.json").get("wise_ft", 1.0)) < 1
    tuned_file = last / "training_state" / EMA_WEIGHTS_FILE  # the fine-tuned weights: the EMA's, if any,
    if not tuned_file.exists():  # else the trained ones (saved apart when the model holds a mix)
        tuned_file = last / "training_state" / RAW_WEIGHTS_FILE if wise else last / PRETRAINED / WEIGHTS_NAME
    if not tuned_file.exists():
        raise FileNotFoundError(f"{tuned_file}: not there; is {run} a finished `dirigent train --init-from`?")
    tuned, start = load_file(str(tuned_file)), load_file(str(init / PRETRAINED / WEIGHTS_NAME))
    saved = load_file(str(last / PRETRAINED / WEIGHTS_NAME))
    if set(tuned) != set(start) or set(saved) - set(tuned):
        raise ValueError(f"{run} and {init}: the weights differ in names; not a fine-tune of it")
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(last / PRETRAINED, tmp / "checkpoints" / "last" / PRETRAINED)
    for name in ("train_config.json", "split.json"):
        if (run / name).exists():
            shutil.copy2(run / name, tmp / name)
    mix = {k: torch.lerp(start[k].float(), tuned[k].float(), alpha).to(saved[k].dtype) for k in saved}
    weights = tmp / "checkpoints" / "last" / PRETRAINED / WEIGHTS_NAME
    with safe_open(str(last / PRETRAINED / WEIGHTS_NAME), "pt") as fh:
        save_file(mix, str(weights), metadata=fh.metadata())
    config = read_json(weights.with_name(CONFIG_NAME))  # the config records the weights' size and sha256
    config["weights"].update(bytes=weights.stat().st_size, sha256=sha256(weights))
    write_json_atomic(weights.with_name(CONFIG_NAME), config)
    tmp.rename(dest)
    return dest


def choose(result: dict[str, Any], tolerance: float) -> float | None:
    """The largest alpha whose new people are within `tolerance` of zero-shot on every axis."""
    zero = result["zero-shot"]["new people (average)"]["model_m"]
    ok = [
        float(a)
        for a, s in result["alphas"].items()
        if all(s["new people (average)"]["model_m"][ax] <= (1 + tolerance) * zero[ax] for ax in "xyz")
    ]
    return max(ok) if ok else None


def plot(result: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    alphas = sorted(result["alphas"], key=float)
    xs = [0.0] + [float(a) for a in alphas]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=False)
    for ax, axis, title in zip(axes, "xyz", ("x (depth)", "y (lateral)", "z (height)"), strict=True):
        for group in GROUPS:
            rows = [result["zero-shot"]] + [result["alphas"][a] for a in alphas]
            ax.plot(xs, [r[group]["ratio"][axis] for r in rows], marker="o", label=group)
        if result.get("chosen") is not None:
            ax.axvline(result["chosen"], color="grey", ls="--", lw=1)
        ax.set_title(title)
        ax.set_xlabel("WiSE-FT alpha (0: pretrained, 1: fine-tuned)")
        ax.set_ylabel("error / mean pose's")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(result: dict[str, Any]) -> str:
    lines = [
        "| alpha | " + " | ".join(f"{g} x / y / z mm" for g in GROUPS) + " |",
        "| ---: | --- | --- | --- |",
    ]
    rows = [("0 (zero-shot)", result["zero-shot"])] + sorted(
        result["alphas"].items(), key=lambda kv: float(kv[0])
    )
    for name, s in rows:
        cells = [
            " / ".join(f"{1e3 * s[g]['model_m'][a]:.0f} ({s[g]['ratio'][a]:.2f}x)" for a in "xyz")
            for g in GROUPS
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a fine-tune trained with --wise-ft")
    ap.add_argument("--init-from", default="nicol-sim", help="the weights it was fine-tuned from")
    ap.add_argument("--data", type=Path, required=True, help="the demo's recording of the ten people")
    ap.add_argument("--new", type=Path, required=True, help="recordings of new-seed people (the choice's)")
    ap.add_argument("--alphas", default="0.2,0.3,0.4,0.5,0.6,0.8,1", help="comma list in (0, 1]")
    ap.add_argument("--tolerance", type=float, default=0.03, help="how much worse than zero-shot on NEW")
    ap.add_argument("--out", type=Path, default=None, help="default: RUN/../wise-alpha")
    ap.add_argument("--record", action="store_true", help="write a record: docs/results/wise_alpha/")
    args = ap.parse_args(argv)
    alphas = [float(a) for a in args.alphas.split(",") if a]
    if not alphas or any(not 0 < a <= 1 for a in alphas):
        ap.error(f"--alphas {args.alphas}: each must be in (0, 1]")

    from dirigent.data import load_meta, make_split
    from dirigent.evaluation.zero_shot import mean_pose
    from dirigent.pretrained import resolve_run
    from dirigent.training.checkpoint import resolve_checkpoint
    from dirigent.utils.device import cpu_info
    from dirigent.utils.io import write_json_atomic
    from finetune import SPLIT, UNSEEN, scores

    out = args.out or args.run.parent / "wise-alpha"
    out.mkdir(parents=True, exist_ok=True)
    meta = load_meta(args.data)
    _, test = make_split(meta, SPLIT, 0)
    reference = mean_pose(args.data, [p for p in meta.participants if p != UNSEEN])
    init = resolve_checkpoint(resolve_run(args.init_from), "last")
    path = out / "wise_alpha.json"
    result = json.loads(path.read_text()) if path.exists() else {"alphas": {}}
    if "zero-shot" not in result:
        result["zero-shot"] = scores(args.init_from, args.data, args.new, reference, test)
        write_json_atomic(path, result)
    for alpha in alphas:
        key = f"{alpha:g}"
        if key not in result["alphas"]:
            run = mixed_run(args.run, init, alpha, out / f"alpha-{key}")
            result["alphas"][key] = scores(run, args.data, args.new, reference, test)
            write_json_atomic(path, result)
            print(f"wise_alpha: alpha {key} scored", file=sys.stderr)
    result.update(
        run=str(args.run), init_from=str(args.init_from), new=str(args.new), tolerance=args.tolerance,
        chosen=choose(result, args.tolerance), cpu=cpu_info(), date=time.strftime("%Y-%m-%d"),
    )  # fmt: skip
    write_json_atomic(path, result)
    png = plot(result, out / "wise_alpha.png")
    print(table(result))
    print(
        f"chosen alpha (largest within {args.tolerance:.0%} of zero-shot on NEW): {result['chosen']}; {png}"
    )
    if args.record:
        from dirigent.utils.records import command_line, write_record

        rec = write_record("wise_alpha", result, command_line(argv))
        shutil.copy2(png, Path("docs/img/wise_alpha.png"))
        print(f"record: {rec}; figure: docs/img/wise_alpha.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
