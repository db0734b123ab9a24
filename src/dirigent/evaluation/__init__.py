"""Evaluation: the paper's metrics, Table 1 beside ours, trajectory figures, Markdown/HTML reports."""
