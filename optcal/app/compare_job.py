"""The ``compare`` job: two calibrations compared (same robot, same calibration?); its result writes ``compare.json``.

::

    import optcal
    compared = optcal.compare("out/day1/calibration.json", "out/day2/calibration.json")
    print(compared.summary())
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from optcal.app.calibrate_job import Calibration
from optcal.app.job_result import WrittenResult
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.results.calibration_comparison import CalibrationComparison, compare_calibrations
from optcal.results.calibration_file import read_calibration_json
from optcal.results.calibration_result import CalibrationResult

__all__ = ["Comparison", "compare"]


@dataclass(frozen=True)
class Comparison(WrittenResult):
    """The ``compare`` job's result: two calibrations compared
    (:class:`~optcal.results.calibration_comparison.CalibrationComparison`)."""

    comparison: CalibrationComparison
    inputs: tuple[str, ...] = ()

    def to_json(self) -> JsonObject:
        return self.comparison.to_json()

    def files(self) -> dict:
        """File name -> text: ``compare.json``."""
        return {"compare.json": json_text(self.to_json())}

    def summary(self) -> str:
        from optcal.app.summary import comparison_summary

        return comparison_summary(self.comparison)


def _calibration_json(doc, label: str) -> tuple[Mapping[str, Any], str]:
    if isinstance(doc, Calibration):
        return doc.to_json(), label
    if isinstance(doc, CalibrationResult):
        return doc.to_json(), label
    if isinstance(doc, dict):
        return doc, label
    return read_calibration_json(doc, label.lower())


def compare(a, b, *, alpha: float = 0.01) -> Comparison:
    """Compare two calibrations (``optcal compare``): each parameter's difference with its combined
    std, the chi-square test of "same robot, same calibration", the parameters that differ.

    ``a``, ``b``: ``calibration.json`` files (or their folders), :class:`Calibration` results or
    parsed documents.
    """
    (doc_a, label_a), (doc_b, label_b) = _calibration_json(a, "A"), _calibration_json(b, "B")
    result = compare_calibrations(doc_a, doc_b, (label_a, label_b), alpha=alpha)
    inputs = tuple(x for x in (label_a, label_b) if x not in ("A", "B"))
    return Comparison(result, inputs)
