"""``pose_residuals.csv``: one row per pose of a large calibration's per-pose arrays, as text.

Above :data:`~optcal.results.calibration_result.JSON_MAX_POSES` poses the residuals after the fit
and the outlier statistics go here instead of into ``calibration.json``: the pose's label, then
each column's floats as their shortest round-trip text (as the JSON writes them), empty cells
for a column there is none of. Formatted a block of rows at a time.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["CSV_BLOCK", "pose_rows_csv"]

CSV_BLOCK = 50_000  # rows formatted at a time


def pose_rows_csv(labels: Sequence[str], columns: Mapping[str, np.ndarray | None]) -> str:
    """The CSV text: header ``pose`` and the names of ``columns``, one row per label ((N,) each, or
    None: empty cells). A label csv would quote (a comma, a quote, a newline) is quoted as it does;
    without one, the rows are joined directly (csv's text, five times faster on 10^6 rows)."""
    n = len(labels)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(["pose", *columns])
    every_label = "".join(labels)
    plain = not any(c in every_label for c in ',"\r\n')
    for a, b in ((a, min(n, a + CSV_BLOCK)) for a in range(0, n, CSV_BLOCK)):
        cells = [[""] * (b - a) if v is None else list(map(repr, np.asarray(v[a:b], dtype=float).tolist())) for v in columns.values()]
        if plain:
            text.write("\n".join(map(",".join, zip(labels[a:b], *cells, strict=True))))
            text.write("\n")
        else:
            writer.writerows(zip(labels[a:b], *cells, strict=True))
    return text.getvalue()
