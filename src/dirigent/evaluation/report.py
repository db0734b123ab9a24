"""Markdown and HTML reports of an evaluation: our numbers beside the paper's Table 1."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from dirigent.evaluation.metrics import natural_key
from dirigent.evaluation.paper_numbers import PaperRow, rows_for
from dirigent.utils.io import read_json, write_text_atomic

BREAKDOWN_COLUMNS = (
    "participant", "frames", "Joint MSE", "Cartesian MSE", "X (m)", "Y (m)", "Z (m)", "distance (m)"
)
COLUMNS = ("Joint loss", "Cartesian loss (ours: m², paper: unit not stated)", "X (m)", "Y (m)", "Z (m)")

NOTE = (
    "Joint loss: MSE of normalised actions (ours: min-max to [-1, 1] per joint; the paper does not state "
    "its normalisation). Cartesian loss: MSE of end-effector positions (ours in m^2; the paper's unit is not "
    "stated, so compare that column with care). X/Y/Z: mean absolute end-effector distance along each axis "
    "in metres, averaged over both arms, in the robot's base frame (x forward = depth, y lateral, z up); the "
    "paper's DIRI rows are shown in the same axes (its text names its x up-down and its z the depth, so its "
    "x and z are swapped here)."
)


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    return f"{v:.4f}" if abs(v) >= 1e-3 else f"{v:.2e}"


def label_of(metrics: dict[str, Any]) -> str:
    """A row name for one evaluation: split, steps and checkpoint."""
    ckpt = metrics.get("checkpoint", {}).get("name", "last")
    label = f"ours: {metrics['split']}, {metrics['steps']} step{'s' if metrics['steps'] != 1 else ''}"
    return label + (f", {ckpt}" if ckpt != "last" else "")


def _our_values(metrics: dict[str, Any]) -> list[float]:
    ax = metrics["axis_error_m"]
    return [metrics["joint_mse"], metrics["cartesian_mse"], ax["x"], ax["y"], ax["z"]]


def _paper_values(row: PaperRow) -> list[float]:
    return [row.joint_loss, row.cartesian_loss, *row.base_frame]


def comparison_rows(metrics: dict[str, Any]) -> list[tuple[str, list[float]]]:
    """(name, values) for our evaluation followed by the comparable rows of the paper's Table 1."""
    paper = rows_for(metrics["split"], int(metrics["steps"]), metrics.get("model"), metrics.get("robot"))
    return [(label_of(metrics), _our_values(metrics))] + [
        (f"paper: {r.name}", _paper_values(r)) for r in paper
    ]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _breakdown_rows(
    groups: dict[str, dict[str, Any]], with_joint: bool, order: list[str] | None = None
) -> list[list[str]]:
    rows = []
    names = [n for n in order if n in groups] if order else sorted(groups, key=natural_key)
    for name in names:
        m = groups[name]
        ax = m["axis_error_m"]
        vals = ([m["joint_mse"]] if with_joint else []) + [
            m["cartesian_mse"],
            ax["x"],
            ax["y"],
            ax["z"],
            m["ee_distance_m"],
        ]
        n = [str(m["n_frames"])] if "n_frames" in m else []
        rows.append([name] + n + [_fmt(v) for v in vals])
    return rows


def metrics_markdown(metrics: dict[str, Any]) -> str:
    """The Markdown report of one evaluation (metrics.md)."""
    ck = metrics.get("checkpoint", {})
    parts = [
        f"# Evaluation of `{metrics.get('run', '')}`",
        "",
        f"Split `{metrics['split']}`, {metrics['n_frames']} held-out frames, {metrics['steps']} denoising "
        f"step(s), checkpoint `{ck.get('name', '')}` "
        f"(epoch {ck.get('epoch', '?')}, step {ck.get('step', '?')}).",
        "",
        _md_table(["", *COLUMNS], [[n] + [_fmt(v) for v in vals] for n, vals in comparison_rows(metrics)]),
        "",
        NOTE,
        "",
        "## Per arm",
        "",
        _md_table(
            ["arm", "Cartesian MSE", "X (m)", "Y (m)", "Z (m)", "distance (m)"],
            _breakdown_rows(metrics["per_arm"], with_joint=False, order=metrics.get("arms")),
        ),
    ]
    if metrics.get("per_participant"):
        parts += [
            "",
            "## Per participant",
            "",
            _md_table(
                list(BREAKDOWN_COLUMNS),
                _breakdown_rows(metrics["per_participant"], with_joint=True),
            ),
        ]
    return "\n".join(parts) + "\n"


def _html_table(header: list[str], rows: list[list[str]], first_bold: bool = False) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for i, r in enumerate(rows):
        cls = ' class="ours"' if first_bold and i == 0 else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
    return f"<table><thead><tr>{th}</tr></thead><tbody>{''.join(body)}</tbody></table>"


STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.4em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.7em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
tr.ours td { font-weight: 600; background: #eef4fb; }
img { max-width: 100%; border: 1px solid #ddd; }
.note { color: #555; font-size: 0.9em; max-width: 60em; }
"""


def _img_tag(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f'<figure><img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(path.name)}</figcaption></figure>"
    )


def metrics_files(run_dir: Path) -> list[Path]:
    """Every metrics*.json of a run, the default evaluation first."""
    files = sorted(run_dir.glob("metrics*.json"))
    return sorted(files, key=lambda p: (p.name != "metrics.json", p.name))


def write_report_html(run_dir: str | Path) -> Path:
    """RUN/report.html: every evaluation of the run beside the paper, breakdowns and the figures (inlined)."""
    run_dir = Path(run_dir)
    sections = []
    for path in metrics_files(run_dir):
        m = read_json(path)
        if "axis_error_m" not in m:
            continue
        rows = [[n] + [_fmt(v) for v in vals] for n, vals in comparison_rows(m)]
        sec = [
            f"<h2>{html.escape(label_of(m))} "
            f"<small>({html.escape(path.name)}, {m['n_frames']} frames)</small>"
            "</h2>",
            _html_table(["", *COLUMNS], rows, first_bold=True),
        ]
        sec.append("<h3>Per arm</h3>")
        sec.append(
            _html_table(
                ["arm", "Cartesian MSE", "X (m)", "Y (m)", "Z (m)", "distance (m)"],
                _breakdown_rows(m["per_arm"], with_joint=False, order=m.get("arms")),
            )
        )
        if m.get("per_participant"):
            sec.append("<h3>Per participant</h3>")
            sec.append(
                _html_table(
                    list(BREAKDOWN_COLUMNS),
                    _breakdown_rows(m["per_participant"], True),
                )
            )
        for fig in m.get("figures", []):
            fig_path = run_dir / fig
            if fig_path.exists():
                sec.append(_img_tag(fig_path))
        sections.append("\n".join(sec))
    if not sections:
        raise FileNotFoundError(f"{run_dir}: no metrics*.json to report; run `dirigent eval` first")
    page = (
        "<!doctype html>\n<html><head><meta charset='utf-8'>"
        f"<title>DIRIGENt evaluation: {html.escape(run_dir.name)}</title><style>{STYLE}</style></head><body>"
        f"<h1>DIRIGENt evaluation: {html.escape(run_dir.name)}</h1>"
        f"<p class='note'>{html.escape(NOTE)}</p>" + "\n".join(sections) + "</body></html>\n"
    )
    out = run_dir / "report.html"
    write_text_atomic(out, page)
    return out
