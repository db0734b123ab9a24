"""The one error type of the dataset code: bad input, named by file and row."""

from __future__ import annotations


class DatasetError(ValueError):
    """A dataset or recording is malformed; the message names the file, row and field."""
