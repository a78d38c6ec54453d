"""Errors raised by dtdata.

Every error is meant for a user: it says what is wrong, where (file, field
path, frame or row) and what was expected. The CLI turns them into a
one-line message and an exit code: 2 for recipe and usage errors, 1 for
data errors.
"""

from __future__ import annotations


class DtdataError(Exception):
    """Base class of all errors that dtdata raises on purpose."""

    exit_code: int = 1


class RecipeError(DtdataError):
    """A recipe is malformed: wrong type, unknown key, impossible value."""

    exit_code = 2


class UsageError(DtdataError):
    """A command was called with arguments that cannot work together."""

    exit_code = 2


class InputError(DtdataError):
    """An input file (video, detections, tracks) is missing or unreadable."""


class CalibrationError(DtdataError):
    """Ground control points cannot give a trustworthy homography."""


class SchemaError(DtdataError):
    """A table does not match its schema."""


class OutputError(DtdataError):
    """An output folder cannot be written safely."""


class MissingDependencyError(DtdataError):
    """An optional dependency (an extra such as ``dtdata[onnx]``) is not installed."""

    exit_code = 2
