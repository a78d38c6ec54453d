"""The validation report: every failure with its table, column, row and reason code.

A :class:`Failure` is one finding; a :class:`Report` collects them without
stopping at the first, as pandera's lazy mode and frictionless do. Reason
codes are :data:`dtdata.validation.schema.RULES` (``docs/validation.md``
says what each means); those in :data:`~dtdata.validation.schema.WARNING_RULES`
are warnings, the rest errors.

Rows are 0-based positions in the table or file as stored (line ``row + 2``
of a CSV with a header). When one rule fails on many rows of one column,
the report lists the first ``max_rows`` (default 100) of them and counts the
rest; :meth:`Report.rows` returns every failing row index as a compact
integer array, so nothing is lost and memory stays bounded.

Example:
    >>> report = Report()
    >>> report.add(Failure("tracks", "speed", 3, "minimum", "speed = -1 is below the minimum 0"))
    >>> report.summary()
    'FAILED: 1 failure(s) in 1 table(s): minimum 1'
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dtdata.validation.schema import MAX_ROWS, RULES, WARNING_RULES

__all__ = ["Failure", "Report"]


@dataclass(frozen=True)
class Failure:
    """One validation failure.

    Attributes:
        table: Table name, prefixed by the recording folder in a dataset
            (``demo01/tracks``), or the file of a drop (``01_tracks.csv``);
            ``recording`` when a path holds no recording.
        column: Column name, ``"trackId,frame"`` for a key, or None.
        row: 0-based row position in the table, or None for the whole column/table.
        rule: Reason code, one of :data:`~dtdata.validation.schema.RULES`.
        message: What is wrong and what was expected.

    Example:
        >>> str(Failure("tracks", "speed", 3, "minimum", "speed = -1 is below the minimum 0"))
        'tracks speed 3 minimum: speed = -1 is below the minimum 0'
    """

    table: str
    column: str | None
    row: int | None
    rule: str
    message: str

    @property
    def severity(self) -> str:
        """``"warning"`` for the rules in :data:`dtdata.validation.schema.WARNING_RULES`, else ``"error"``."""
        return "warning" if self.rule in WARNING_RULES else "error"

    def __str__(self) -> str:
        column = "-" if self.column is None else self.column
        row = "-" if self.row is None else str(self.row)
        tag = " (warning)" if self.severity == "warning" else ""
        return f"{self.table} {column} {row} {self.rule}{tag}: {self.message}"


_Key = tuple[str, str | None, str]


class Report:
    """Every failure found by a validation, with reason codes, tables, columns and rows.

    At most ``max_rows`` failures are listed per (table, column, rule); the
    rest are counted in :attr:`omitted`, and :meth:`rows` returns every
    failing row index of a group. :meth:`by_rule` counts listed and omitted.

    Example:
        >>> report = Report()
        >>> report.add(Failure("tracks", None, None, "missing-table", "tracks.parquet not found"))
        >>> report.ok, report.by_rule()
        (False, {'missing-table': 1})
    """

    def __init__(self, max_rows: int = MAX_ROWS) -> None:
        if max_rows < 0:
            raise ValueError(f"max_rows must be >= 0, got {max_rows}")
        self.max_rows = max_rows
        self._failures: list[Failure] = []
        self._listed: dict[_Key, int] = {}
        self._omitted: dict[_Key, int] = {}
        self._rows: dict[_Key, list[np.ndarray]] = {}

    @property
    def ok(self) -> bool:
        """True when nothing failed, or only warnings (:data:`dtdata.validation.schema.WARNING_RULES`)."""
        return self.errors == 0

    @property
    def errors(self) -> int:
        """Number of failures that are errors (not warnings), listed and omitted."""
        listed = sum(f.rule not in WARNING_RULES for f in self._failures)
        return listed + sum(n for (_, _, r), n in self._omitted.items() if r not in WARNING_RULES)

    @property
    def failures(self) -> list[Failure]:
        """The listed failures, in the order they were found."""
        return list(self._failures)

    @property
    def omitted(self) -> dict[_Key, int]:
        """Number of failing rows not listed, per (table, column, rule)."""
        return dict(self._omitted)

    @property
    def count(self) -> int:
        """Number of failures, listed and omitted."""
        return len(self._failures) + sum(self._omitted.values())

    def add(self, failure: Failure) -> None:
        """Add one failure (listed, or counted once the group is full)."""
        if failure.rule not in RULES:
            raise ValueError(f"unknown rule {failure.rule!r}; expected one of: {', '.join(RULES)}")
        key = (failure.table, failure.column, failure.rule)
        if failure.row is not None:
            self._rows.setdefault(key, []).append(np.array([failure.row], dtype=np.int64))
        if self._listed.get(key, 0) < self.max_rows or failure.row is None:
            self._listed[key] = self._listed.get(key, 0) + 1
            self._failures.append(failure)
        else:
            self._omitted[key] = self._omitted.get(key, 0) + 1

    def add_rows(
        self,
        table: str,
        column: str | None,
        rule: str,
        rows: np.ndarray,
        message: Callable[[int], str],
    ) -> None:
        """Add one failure per row; ``message(i)`` describes ``rows[i]``.

        Only the rows that fit under ``max_rows`` are turned into messages.
        """
        if rule not in RULES:
            raise ValueError(f"unknown rule {rule!r}; expected one of: {', '.join(RULES)}")
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        key = (table, column, rule)
        self._rows.setdefault(key, []).append(rows)
        room = max(self.max_rows - self._listed.get(key, 0), 0)
        shown = min(room, rows.size)
        for i in range(shown):
            self._failures.append(Failure(table, column, int(rows[i]), rule, message(i)))
        self._listed[key] = self._listed.get(key, 0) + shown
        if rows.size > shown:
            self._omitted[key] = self._omitted.get(key, 0) + int(rows.size - shown)

    def rows(self, table: str, column: str | None, rule: str) -> np.ndarray:
        """Every failing row index of one (table, column, rule), listed or not.

        Example:
            >>> Report().rows("tracks", "speed", "minimum").size
            0
        """
        parts = self._rows.get((table, column, rule), [])
        return np.concatenate(parts) if parts else np.empty(0, dtype=np.int64)

    def by_rule(self) -> dict[str, int]:
        """Number of failures per rule, listed and omitted, in :data:`RULES` order."""
        counts = dict.fromkeys(RULES, 0)
        for f in self._failures:
            counts[f.rule] += 1
        for (_, _, rule), n in self._omitted.items():
            counts[rule] += n
        return {rule: n for rule, n in counts.items() if n}

    def extend(self, other: Report, prefix: str = "") -> None:
        """Add the failures of another report, naming tables ``prefix/table``."""

        def name(table: str) -> str:
            return f"{prefix}/{table}" if prefix else table

        for f in other._failures:
            key = (name(f.table), f.column, f.rule)
            self._failures.append(Failure(key[0], f.column, f.row, f.rule, f.message))
            self._listed[key] = self._listed.get(key, 0) + 1
        for (t, c, r), n in other._omitted.items():
            key = (name(t), c, r)
            self._omitted[key] = self._omitted.get(key, 0) + n
        for (t, c, r), parts in other._rows.items():
            self._rows.setdefault((name(t), c, r), []).extend(parts)

    def summary(self) -> str:
        """One line: how many failures of which rules, or that all is well."""
        if not self._failures and not self._omitted:
            return "OK: no failures"
        if self.ok:
            return f"OK: no errors, {self.count} warning(s): " + ", ".join(
                f"{rule} {n}" for rule, n in self.by_rule().items()
            )
        tables = {f.table for f in self._failures} | {t for t, _, _ in self._omitted}
        rules = ", ".join(f"{rule} {n}" for rule, n in self.by_rule().items())
        return f"FAILED: {self.count} failure(s) in {len(tables)} table(s): {rules}"

    def to_text(self, limit: int | None = 50) -> str:
        """Render the report, one line per failure (``table column row rule: message``).

        Args:
            limit: Most failure lines to show (None: all listed failures).

        Example:
            >>> Report().to_text()
            'OK: no failures'
        """
        shown = self._failures if limit is None else self._failures[:limit]
        lines = [str(f) for f in shown]
        if len(shown) < len(self._failures):
            lines.append(f"... {len(self._failures) - len(shown)} more listed failure(s) not shown")
        for (table, column, rule), n in self._omitted.items():
            lines.append(f"{table} {column or '-'} - {rule}: {n} more row(s) not listed")
        lines.append(self.summary())
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view: ok, count, by_rule, failures and omitted counts.

        Example:
            >>> Report().to_dict()["ok"]
            True
        """
        return {
            "ok": self.ok,
            "count": self.count,
            "by_rule": self.by_rule(),
            "errors": self.errors,
            "failures": [asdict(f) | {"severity": f.severity} for f in self._failures],
            "omitted": [
                {"table": t, "column": c, "rule": r, "count": n}
                for (t, c, r), n in self._omitted.items()
            ],
        }

    def __repr__(self) -> str:
        return f"<Report {self.summary()}>"
