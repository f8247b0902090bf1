"""What every job's result does with its files: write them as one output set, and its report with them.

A result class derives from :class:`WrittenResult` (it has ``files()`` and ``inputs``) or
:class:`ReportedResult` (also ``render_report()``); ``write`` and ``report`` are theirs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

from optcal.app.output_set import write_output_set

__all__ = ["ReportedResult", "WrittenResult"]


class _Files(Protocol):
    @property
    def inputs(self) -> tuple[str, ...]: ...

    def files(self) -> dict: ...


class _ReportedFiles(_Files, Protocol):
    def render_report(self) -> Any: ...


class WrittenResult:
    """A job's result that writes its ``files()`` (computed from its ``inputs``, never overwritten)."""

    def write(self: _Files, out_dir) -> list[Path]:
        """Write the files into ``out_dir`` (one output set, :func:`~optcal.app.output_set.write_output_set`);
        returns the paths."""
        return write_output_set(out_dir, self.files(), self.inputs)


class ReportedResult(WrittenResult):
    """A job's result that also renders a report (``render_report()``: ``report.html`` and its figures)."""

    def report(self: _ReportedFiles, out_dir) -> Path:
        """Write ``out_dir/report.html`` and ``out_dir/figures/`` with the job's files (one output set);
        returns the page's path."""
        write_output_set(out_dir, {**self.files(), **self.render_report().files()}, self.inputs)
        return Path(out_dir) / "report.html"
