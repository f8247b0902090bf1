"""What an extraction yields: one that would write no measurement, or lengths in another unit, is refused.

Every plateau dropped (each drop's reason counted and the first named), or a
plan given and no kept plateau within ``match_tolerance_deg`` of a planned
pose, would write an empty ``measurements.csv``: a
:class:`~optcal.errors.DataError` naming the ``[recording]`` key instead. The
kept plateaus are then checked for the units and orientation convention of
the logs they came from, as ``calibrate`` checks a measurement file
(:func:`~optcal.solvers.calibration.check_file_conventions`: a tracker logging
metres where the setup says mm, its angles in radians where it says
degrees; with markers, the length unit of the points alone), before any file is written.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from optcal.errors import DataError
from optcal.files.convention_check import check_length_unit
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.option_words import option
from optcal.recording.plan_matching import PlanMatch
from optcal.recording.plateau_average import Plateau
from optcal.recording.recording_settings import RecordingSettings
from optcal.solvers.calibration import check_file_conventions

__all__ = ["require_measurements"]


def require_measurements(
    setup: Setup,
    plateaus: Sequence[Plateau],
    match: PlanMatch | None,
    settings: RecordingSettings,
    source: str,
) -> list[str]:
    """Refuse an extraction of ``source`` (the recordings, for the messages) that would write no
    measurement, or whose kept plateaus read in another unit or convention than the setup's; returns
    the convention check's warnings (a reading that fits better by less)."""
    kept = [p for p in plateaus if p.kept]
    if not kept:
        reasons = Counter(str(p.dropped).split(":")[0] for p in plateaus)
        first = next(p.dropped for p in plateaus)
        raise DataError(
            f"no measurement: all {len(plateaus)} plateaus were dropped "
            f"({', '.join(f'{n} {r}' for r, n in reasons.items())}; the first: {first}); loosen the "
            "[recording] key it names, or record longer dwells"
        )
    if match is not None and not np.any(match.row >= 0):
        nearest = float(np.degrees(np.min(match.distance_rad)))
        raise DataError(
            f"no measurement: none of the {len(kept)} kept plateaus is within match_tolerance_deg = "
            f"{np.degrees(settings.match_tolerance_rad):g} of a planned pose (the nearest {nearest:.3g} deg away): "
            f"give the plan this session ran ({option('plan')}), raise [recording] match_tolerance_deg, or run without {option('plan')}"
        )
    q = np.array([p.q_rad for p in kept])
    T = np.array([p.T_world_tool for p in kept])
    if any(p.marker_labels for p in kept):  # markers: a point each, no orientation (NaN where left out)
        check_length_unit(setup, PoseSet(setup.chain.joint_names, q, T, False, source=source))
        return []
    return check_file_conventions(setup, PoseSet(setup.chain.joint_names, q, T, True, source=source))
