"""What more simulated bodies buy a pretrained model: zero-shot accuracy against the number of bodies.

    dirigent pretrain --out outputs/pretrain --bodies 150 --steps 6000
    dirigent pretrain --out outputs/pretrain400 --bodies 400 --seconds 7.5 --steps 6000
    python benchmarks/bodies_curve.py outputs/pretrain outputs/pretrain400 [--record]

Each argument is a finished `dirigent pretrain --out` folder; its summary.json holds the zero-shot scores
that `pretrain` measured (every frame of the ten default people and of the new-seed people, one denoising
step, each against the mean pose of the demo's nine training people). None of those people was trained on,
so all fourteen are new to the model; participant-09 is the demo's unseen person. Runs are compared as they
were trained: give them equal steps (and equal recorded seconds: `--seconds` x `--bodies` the same) for a
comparison at equal data, steps and minutes. Writes a PNG (error / mean pose's against bodies, per axis)
and, with --record, a record under docs/results/bodies_curve/.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

GROUPS = ("participant-09", "ten default people", "new people")


def point(folder: Path) -> dict[str, Any]:
    """One run's row: what it trained on and its zero-shot scores per group (unweighted over people)."""
    from dirigent.evaluation.zero_shot import average
    from dirigent.utils.io import read_json

    path = folder / "summary.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: not there; finish `dirigent pretrain --out {folder}` first")
    summary = read_json(path)
    info, s = summary["info"], summary["scores"]
    cfg = info["config"]
    default = s["default_people"]
    return {
        "out": str(folder),
        "bodies": int(cfg["bodies"]),
        "seconds_per_body": float(cfg["seconds"]) * int(cfg["recordings"]),
        "frames": int(info["frames"]),
        "steps": int(info["steps"]),
        "batch_size": int(cfg["batch_size"]),
        "preset": cfg["preset"],
        "train_minutes": float(info["train_minutes"]),
        "cpu": info["cpu"],
        "date": info["date"],
        "weights_sha256": info.get("weights_sha256") or summary.get("weights_sha256"),
        "new_people_seed": s["new_people_seed"],
        "scores": {
            "participant-09": default["participant-09"],
            "ten default people": average(default, sorted(default)),
            "new people": s["new_people_average"],
        },
    }


def plot(points: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = sorted(points, key=lambda p: p["bodies"])
    xs = [p["bodies"] for p in points]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, axis, title in zip(axes, "xyz", ("x (depth)", "y (lateral)", "z (height)"), strict=True):
        for group in GROUPS:
            label = f"{group} (seed {points[0]['new_people_seed']})" if group == "new people" else group
            ax.plot(xs, [p["scores"][group]["ratio"][axis] for p in points], marker="o", label=label)
        ax.set_xscale("log")
        ax.minorticks_off()
        ax.set_xticks(xs, [str(x) for x in xs])
        ax.set_title(title)
        ax.set_xlabel("simulated bodies trained on")
        ax.set_ylabel("error / mean pose's")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    steps = sorted({p["steps"] for p in points})
    fig.suptitle(f"zero-shot, new people; steps {'/'.join(map(str, steps))}, frames "
                 f"{'/'.join(str(p['frames']) for p in points)}", fontsize=9)  # fmt: skip
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(points: list[dict[str, Any]]) -> str:
    lines = ["| bodies | frames | steps | train min | " + " | ".join(f"{g} x / y / z" for g in GROUPS) + " |",
             "| ---: | ---: | ---: | ---: | --- | --- | --- |"]  # fmt: skip
    for p in sorted(points, key=lambda p: p["bodies"]):
        cells = [
            " / ".join(
                f"{1e3 * p['scores'][g]['model_m'][a]:.0f} ({p['scores'][g]['ratio'][a]:.2f}x)" for a in "xyz"
            )
            for g in GROUPS
        ]
        lines.append(
            f"| {p['bodies']} | {p['frames']} | {p['steps']} | {p['train_minutes']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+", help="finished `dirigent pretrain --out` folders")
    ap.add_argument("--png", type=Path, default=Path("outputs/bodies_curve.png"))
    ap.add_argument("--record", action="store_true", help="write docs/results/bodies_curve/ and docs/img/")
    args = ap.parse_args(argv)
    try:
        points = [point(r) for r in args.runs]
    except (FileNotFoundError, KeyError) as e:
        print(f"bodies_curve: {e}", file=sys.stderr)
        return 2
    kinds = {(p["cpu"].get("model"), p["cpu"].get("isa")) for p in points}
    if len(kinds) > 1:
        print(f"bodies_curve: the runs were trained on different CPUs {sorted(kinds)}; minutes differ by CPU")
    png = plot(points, args.png)
    print(table(points))
    print(f"figure: {png}")
    if args.record:
        import shutil

        from dirigent.utils.records import command_line, write_record

        figures = {"points": sorted(points, key=lambda p: p["bodies"])}
        rec = write_record("bodies_curve", figures, command_line(argv), cpu=points[0]["cpu"])
        shutil.copy2(png, Path("docs/img/bodies_curve.png"))
        print(f"record: {rec}; figure: docs/img/bodies_curve.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
