"""Sanity checks of a measurement file's declared units and conventions, before the fit.

A file read with the wrong length unit (m as mm), angle unit (rad as deg) or
orientation convention (rpy as KUKA A, B, C) still "fits", to residuals far
above the noise. So, when the declared reading fits badly, the likely mistakes
are tried on the same numbers: each hypothesis re-reads the file's values
(lengths ×1000 or ÷1000, angles in the other unit, the three orientation
angles in another convention, and their combinations), starts from the
closed-form frames (:mod:`optcal.identification.initialisation`) and takes a short offsets-only
fit (:func:`optcal.solvers.solve_lm`, at most ``_EVALUATIONS`` evaluations). The
score of a reading is the rms of its noise-weighted residuals.

- Declared score below ``FAR_ABOVE_NOISE`` (in noise sigmas): nothing to check.
- The best other reading scores ``RATIO`` (10) times better, and no other reading
  comes within a factor 2 of it: :class:`~optcal.errors.ConventionError` naming
  the setup keys that give it.
- Better but by less, or two readings alike: a warning (returned, in words).

Before those scores, one test that survives a model that fits badly (real
data, unmodelled geometry): the **scale** of the similarity fit of the
measured points to the model's predicted tool points
(:mod:`optcal.kinematics.similarity_fit`). A correct length unit scales the
cloud by about 1 whatever the model's errors; a file in metres read as mm by
1000. A scale beyond ``SCALE_OFF`` (100) that another length unit brings within
``SCALE_OK`` (3) of 1, with the two clouds alike in shape (the fit's rms under
``SHAPE_OK`` of their spread: only the unit differs, not the joints' reading), is
a :class:`~optcal.errors.ConventionError` naming ``[measurements] length_unit``.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import ConventionError, OptcalError
from optcal.files.measurement_format import MeasurementFormat
from optcal.files.units import (
    ANGLE_UNITS,
    LENGTH_UNITS,
    ORIENTATION_COLUMNS,
    matrix_to_orientation,
    orientation_to_matrix,
)

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import Setup
    from optcal.kinematics.similarity_fit import SimilarityFit

__all__ = ["FAR_ABOVE_NOISE", "RATIO", "SCALE_OFF", "SCALE_OK", "Reading", "check_conventions", "check_length_unit", "length_unit_scale"]

FAR_ABOVE_NOISE = 20.0  # rms weighted residual of the declared reading that triggers the check
RATIO = 10.0
_EVALUATIONS = 40
_MAX_POSES = 60
_ANGLE_FORMATS = ("kuka_abc", "rpy", "rotvec")
SCALE_OFF = 100.0  # a similarity scale this far from 1 is a unit mistake, not a model error
SCALE_OK = 3.0  # a reading whose scale is within this factor of 1 is the file's unit
SHAPE_OK = 0.25  # the similarity fit's rms over the points' spread below which the two clouds are one shape
_MIN_SPREAD_M = 0.01  # predicted tool points closer together than this say nothing about the unit
_FK_POSES = 20_000  # poses of one forward kinematics call (bounded temporaries)


@dataclass(frozen=True)
class Reading:
    """One way of reading the file: units and orientation format, and its score.

    Attributes:
        length_unit, angle_unit, orientation: the reading.
        score: rms of the noise-weighted residuals after the short fit [sigma].
    """

    length_unit: str
    angle_unit: str
    orientation: str
    score: float

    def fix(self, declared: MeasurementFormat) -> str:
        """The ``[measurements]`` keys that give this reading, as a setup would write them."""
        keys = []
        if self.length_unit != declared.length_unit:
            keys.append(f'length_unit = "{self.length_unit}"')
        if self.angle_unit != declared.angle_unit:
            keys.append(f'angle_unit = "{self.angle_unit}"')
        if self.orientation != declared.orientation:
            keys.append(f'orientation = "{self.orientation}"')
            mapping = ", ".join(
                f'{new} = "{declared.column(old)}"'
                for new, old in zip(
                    ORIENTATION_COLUMNS[self.orientation],
                    ORIENTATION_COLUMNS[declared.orientation],
                    strict=True,
                )
                if new != declared.column(old)
            )
            if mapping:
                keys.append(f"columns = {{ {mapping} }}")
        return "[measurements] " + ", ".join(keys)


def _hypotheses(declared: MeasurementFormat, has_orientation: bool) -> Iterator[tuple[str, str, str]]:
    lengths = list(LENGTH_UNITS)
    angles = list(ANGLE_UNITS)
    if has_orientation and declared.orientation in _ANGLE_FORMATS:
        formats = [declared.orientation] + [f for f in _ANGLE_FORMATS if f != declared.orientation]
    else:
        formats = [declared.orientation]
    yield from itertools.product(lengths, angles, formats)


def _reread(
    poses: PoseSet, prismatic: np.ndarray, declared: MeasurementFormat, lu: str, au: str, of: str
) -> tuple[np.ndarray, np.ndarray]:
    """``(q_rad, T_world_tool)`` of the file's numbers read with another unit or convention."""
    q = poses.q_rad.copy()
    length = LENGTH_UNITS[lu] / LENGTH_UNITS[declared.length_unit]
    angle = ANGLE_UNITS[au] / ANGLE_UNITS[declared.angle_unit]
    q[:, prismatic] *= length
    q[:, ~prismatic] *= angle
    T = poses.measured_T_world_tool.copy()
    T[:, :3, 3] *= length
    if poses.has_orientation and (of != declared.orientation or au != declared.angle_unit):
        raw = poses.orientation_values  # angles wrap: they cannot be re-read from the matrices
        if raw is None:
            raw = matrix_to_orientation(T[:, :3, :3], declared.orientation, declared.angle_unit)
        T[:, :3, :3] = orientation_to_matrix(raw, of, au)
    return q, T


def _score(setup: Setup, q: np.ndarray, T: np.ndarray, has_orientation: bool) -> float:
    """rms weighted residual after the closed-form start and a short offsets-only fit."""
    from optcal.identification.identifiability import analyse_identifiability
    from optcal.identification.identification_problem import IdentificationProblem
    from optcal.identification.initialisation import initial_frames
    from optcal.identification.parameters import default_registry
    from optcal.solvers.lm import solve_lm

    chain = setup.chain
    try:
        X, Y, _ = initial_frames(chain, q, T, has_orientation)
        problem = IdentificationProblem(
            chain,
            default_registry(chain.joint_names, prismatic=chain.prismatic),
            q,
            X,
            Y,
            setup.noise,
            T,
            use_orientation=has_orientation,
        )
        result = solve_lm(problem, analyse_identifiability(problem), max_evaluations=_EVALUATIONS)
        r = problem.data_residual(result.x)
    except (OptcalError, np.linalg.LinAlgError, ValueError):
        return np.inf
    return float(np.sqrt(np.mean(r**2))) if np.all(np.isfinite(r)) else np.inf


def length_unit_scale(setup: Setup, poses: PoseSet) -> SimilarityFit | None:
    """The similarity fit (:class:`~optcal.kinematics.similarity_fit.SimilarityFit`) of the measured points
    onto the model's tool points (nominal tool, zero offsets), or None where it says nothing about the unit
    (fewer than 3 poses, the predicted points within 1 cm, clouds of other shapes)."""
    from optcal.kinematics.forward_kinematics import fk
    from optcal.kinematics.similarity_fit import similarity_fit

    if poses.T_world_tool is None or poses.n_poses < 3:
        return None
    tool = np.eye(4) if setup.tool.T_nominal is None else setup.tool.T_nominal
    q = poses.q_rad  # a block of poses at a time: fk's temporaries of 10^6 poses take a GB
    predicted = np.concatenate([(fk(setup.chain, q[a : a + _FK_POSES]) @ tool)[:, :3, 3] for a in range(0, len(q), _FK_POSES)])
    measured = poses.T_world_tool[:, :3, 3]
    if not (np.all(np.isfinite(predicted)) and np.all(np.isfinite(measured))):
        return None
    try:
        fit = similarity_fit(measured, predicted)
    except OptcalError:
        return None
    alike = fit.scale > 0 and fit.rms <= SHAPE_OK * fit.spread_q
    return fit if fit.spread_q >= _MIN_SPREAD_M and alike else None


def check_length_unit(setup: Setup, poses: PoseSet) -> None:
    """The similarity scale's verdict on the declared length unit (see the module docstring): a
    :class:`~optcal.errors.ConventionError` naming ``[measurements] length_unit``, or nothing."""
    declared = setup.measurements.length_unit
    fit = length_unit_scale(setup, poses)
    if fit is None or 1.0 / SCALE_OFF <= fit.scale <= SCALE_OFF:
        return
    s = fit.scale
    for unit, factor in LENGTH_UNITS.items():
        other = s * LENGTH_UNITS[declared] / factor  # the scale had the file been read in ``unit``
        if unit != declared and 1.0 / SCALE_OK <= other <= SCALE_OK:
            raise ConventionError(
                f"{poses.source}: its positions, read in {declared} as declared, must be scaled by {s:.3g} to match "
                f"the model's tool positions (a similarity fit of the measured points to the predicted ones; by "
                f"{other:.3g} read in {unit}): the file's lengths are in {unit}; set "
                f'[measurements] length_unit = "{unit}" in the setup'
            )


def check_conventions(setup: Setup, poses: PoseSet) -> tuple[list[Reading], list[str]]:
    """Score the declared reading and, if it fits far above the noise, the likely mistakes.

    ``poses`` with one measured point per pose (calibrate passes the marker seen in most
    poses). Returns ``(readings best first, warnings)``; raises
    :class:`~optcal.errors.ConventionError` when another reading fits ``RATIO`` times better.
    """
    declared = setup.measurements
    check_length_unit(setup, poses)
    q, T = poses.q_rad, poses.measured_T_world_tool
    if q.shape[0] > _MAX_POSES:  # a spread subset is enough to tell readings apart
        keep = np.linspace(0, q.shape[0] - 1, _MAX_POSES).round().astype(int)
        q, T = q[keep], T[keep]
        raw = None if poses.orientation_values is None else poses.orientation_values[keep]
    else:
        raw = poses.orientation_values
    view = replace(poses, q_rad=q, T_world_tool=T, orientation_values=raw)
    prismatic = setup.chain.prismatic
    base = Reading(
        declared.length_unit,
        declared.angle_unit,
        declared.orientation,
        _score(setup, q, T, poses.has_orientation),
    )
    if base.score <= FAR_ABOVE_NOISE:
        return [base], []
    readings = [base]
    for lu, au, of in _hypotheses(declared, poses.has_orientation):
        if (lu, au, of) == (base.length_unit, base.angle_unit, base.orientation):
            continue
        q_h, T_h = _reread(view, prismatic, declared, lu, au, of)
        readings.append(Reading(lu, au, of, _score(setup, q_h, T_h, poses.has_orientation)))
    readings.sort(key=lambda r: r.score)
    best = readings[0]
    if best is base:
        return readings, []
    second = readings[1] if readings[1] is not base else (readings[2] if len(readings) > 2 else None)
    unique = second is None or second.score > 2.0 * best.score
    words = (
        f"{poses.source}: read as declared ({declared.describe()}) the data fit to {base.score:.3g} noise sigmas "
        f"at the closed-form start; read with {best.fix(declared)} they fit to {best.score:.3g}"
    )
    if best.score * RATIO <= base.score and unique:
        raise ConventionError(f"{words}: set {best.fix(declared)} in the setup")
    if best.score * RATIO <= base.score and second is not None:
        return readings, [
            f"{words}, and with {second.fix(declared)} to {second.score:.3g}: check the file's units"
        ]
    if best.score * 2.0 <= base.score:
        return readings, [f"{words}: check the file's units and orientation convention"]
    return readings, []
