"""Evaluation: the paper's metrics, Table 1 beside ours, trajectory figures, Markdown/HTML reports.

Names are imported lazily so that `dirigent --help` does not pay for torch and matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "evaluate": "dirigent.evaluation.evaluate",
    "EvalConfig": "dirigent.evaluation.evaluate",
    "compute_metrics": "dirigent.evaluation.metrics",
    "EvalCollector": "dirigent.evaluation.metrics",
    "TABLE1": "dirigent.evaluation.paper_numbers",
    "rows_for": "dirigent.evaluation.paper_numbers",
    "write_report_html": "dirigent.evaluation.report",
    "metrics_markdown": "dirigent.evaluation.report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'dirigent.evaluation' has no attribute {name!r}")
