"""Compare two calibrations: is it the same robot with the same calibration?

Inputs are two ``calibration.json`` documents (schema ``optcal.calibration/2``,
with their ``robot`` block). For each parameter both name:
``d = value_B - value_A`` with the combined std ``sqrt(std_A² + std_B²)``
(independent data sets). The test covers the parameters **the data
determine in both** (``determined_by: "data"``); convention-held, fixed and
prior-determined ones are listed, not tested.

Two blocks are tested separately:
- the **robot's own** parameters (``offset.*``, ``geom.*``): what must not
  change between sessions or days;
- the **frames** (``base.*``, ``tool.*``, ``marker.*``, and per-session
  ``base.<s>.*``): a re-mounted limb has a new base by design, so a
  difference there is reported, not held against the robot.

Per block, ``chi2 = dᵀ (C_A + C_B)⁻¹ d`` with ``k`` degrees of freedom (the
number of tested parameters), p-value from the chi-square distribution;
"same" when ``p >= alpha``. ``C`` is the full covariance rebuilt from each
file's ``correlation`` matrix and stds when every tested parameter is in both
correlation blocks, else the diagonal (stated in the result). Per parameter,
``z = d / std_combined``, two-sided p-value; a parameter differs when
``p < alpha / k`` (Bonferroni over its block).

Values are in the files' display units (deg, mm); the maths is unit-free
within each parameter, so no conversion is needed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import erfc, gammaincc

from optcal.errors import DataError
from optcal.files.json_document import JsonObject

__all__ = ["SCHEMA", "BlockTest", "CalibrationComparison", "ParameterDifference", "compare_calibrations"]

SCHEMA = "optcal.compare/1"
ROBOT_GROUPS = ("offset", "geom")
FRAME_GROUPS = ("base", "tool", "marker")
_ROBOT_KEYS = ("limb", "joints", "joint_types", "base_link", "tip_link", "measurer")


@dataclass(frozen=True)
class ParameterDifference:
    """One parameter in both calibrations (display units, ``unit``).

    Attributes:
        name, group ("offset", "geom", "base", …), unit ("deg" or "mm").
        value_a, value_b: the estimates; difference: ``value_b - value_a``.
        std_a, std_b, std_combined: 1-sigma (None where a calibration gives none).
        z: ``difference / std_combined``; p_value: two-sided (None when not tested).
        tested: determined by the data in both; differs: flagged at the Bonferroni alpha.
        reason: why it is not tested (``""`` when tested).
    """

    name: str
    group: str
    unit: str
    value_a: float
    value_b: float
    difference: float
    std_a: float | None
    std_b: float | None
    std_combined: float | None
    z: float | None
    p_value: float | None
    tested: bool
    differs: bool
    reason: str = ""

    def to_json(self) -> JsonObject:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class BlockTest:
    """The chi-square test of one block of parameters.

    Attributes:
        block: ``"robot"`` or ``"frames"``; names: (k,) the tested parameters.
        chi2: ``dᵀ C⁻¹ d`` [1]; dof: k; p_value: ``P(chi2_k >= chi2)`` (None when k = 0).
        alpha: the test's level; same: ``p_value >= alpha`` (True when nothing is tested).
        covariance: ``"full"`` (rebuilt from the correlation matrices) or ``"diagonal"``.
        alpha_per_parameter: ``alpha / k`` (Bonferroni), the per-parameter level.
    """

    block: str
    names: tuple[str, ...]
    chi2: float
    dof: int
    p_value: float | None
    alpha: float
    same: bool
    covariance: str
    alpha_per_parameter: float | None

    def to_json(self) -> JsonObject:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["names"] = list(self.names)
        return out


@dataclass(frozen=True)
class CalibrationComparison:
    """Two calibrations of one robot compared.

    Attributes:
        labels: (2,) names of A and B (their files); robot: the shared ``robot`` block.
        robot_test: the robot's own parameters; frames_test: the base/tool frames.
        parameters: every parameter both name, robot's first.
        only_in_a, only_in_b: frame parameters one calibration has and the other not (sessions).
        alpha: the level of every test.
    """

    labels: tuple[str, str]
    robot: dict[str, Any]
    robot_test: BlockTest
    frames_test: BlockTest
    parameters: tuple[ParameterDifference, ...]
    only_in_a: tuple[str, ...]
    only_in_b: tuple[str, ...]
    alpha: float

    @property
    def same_robot_calibration(self) -> bool:
        """The robot's own parameters agree (the chi-square test does not reject and no parameter differs)."""
        return self.robot_test.same and not any(p.differs for p in self.differing("robot"))

    def differing(self, block: str | None = None) -> list[ParameterDifference]:
        """The parameters flagged as different (of one block, or all)."""
        groups = {"robot": ROBOT_GROUPS, "frames": FRAME_GROUPS, None: ROBOT_GROUPS + FRAME_GROUPS}[block]
        return [p for p in self.parameters if p.differs and p.group in groups]

    def to_json(self) -> JsonObject:
        return {
            "schema": SCHEMA,
            "a": self.labels[0],
            "b": self.labels[1],
            "robot": self.robot,
            "alpha": self.alpha,
            "same_robot_calibration": self.same_robot_calibration,
            "robot_test": self.robot_test.to_json(),
            "frames_test": self.frames_test.to_json(),
            "differing": [p.name for p in self.differing()],
            "parameters": [p.to_json() for p in self.parameters],
            "only_in_a": list(self.only_in_a),
            "only_in_b": list(self.only_in_b),
            "method": "difference B - A with std sqrt(std_A^2 + std_B^2) (independent calibrations); chi-square "
            "on the parameters the data determine in both; per parameter two-sided z test at alpha / k (Bonferroni)",
        }


def _check(doc: object, label: str) -> dict[str, Any]:
    if not isinstance(doc, dict) or doc.get("schema") != "optcal.calibration/2":
        raise DataError(f"{label}: not an optcal calibration (schema optcal.calibration/2); give a calibration.json")
    robot = doc.get("robot")
    if not isinstance(robot, dict) or not isinstance(doc.get("parameters"), dict):
        raise DataError(
            f"{label}: has no 'robot' block (written by an older optcal); recalibrate it to compare"
        )
    return robot


def _group(name: str) -> str:
    return name.split(".", 1)[0]


def _covariance(doc: Mapping[str, Any], names: list[str]) -> np.ndarray | None:
    """The covariance of ``names`` (display units) from the file's correlation and stds, or None."""
    corr = doc.get("correlation") or {}
    index = {n: i for i, n in enumerate(corr.get("names", []))}
    if not names or any(n not in index for n in names):
        return None
    R = np.asarray(corr["matrix"], dtype=float)[np.ix_([index[n] for n in names], [index[n] for n in names])]
    s = np.array([doc["parameters"][n]["std"] for n in names], dtype=float)
    if not np.all(np.isfinite(R)):
        return None
    return R * np.outer(s, s)


def _block(
    block: str,
    names: list[str],
    d: np.ndarray,
    docs: tuple[Mapping[str, Any], Mapping[str, Any]],
    std: np.ndarray,
    alpha: float,
) -> BlockTest:
    k = len(names)
    if k == 0:
        return BlockTest(block, (), 0.0, 0, None, alpha, True, "diagonal", None)
    C_a, C_b = (_covariance(doc, names) for doc in docs)
    how = "full"
    if C_a is None or C_b is None:
        C, how = np.diag(std**2), "diagonal"
    else:
        C = C_a + C_b
    chi2 = float(d @ np.linalg.solve(C, d))
    p = float(gammaincc(k / 2.0, chi2 / 2.0))
    return BlockTest(block, tuple(names), chi2, k, p, alpha, p >= alpha, how, alpha / k)


@dataclass(frozen=True)
class _Pair:
    """One parameter as both files give it (display units), before the tests."""

    name: str
    group: str
    unit: Any  # as the files give it
    value_a: float
    value_b: float
    std_a: float | None
    std_b: float | None
    std_combined: float | None
    tested: bool
    reason: str


def _pair(name: str, x: Mapping[str, Any], y: Mapping[str, Any], labels: Sequence[str]) -> _Pair:
    """``name``'s entries of the two files' ``parameters`` paired: tested when the data determine it in both."""
    if x.get("unit") != y.get("unit"):
        raise DataError(f"{labels[0]} and {labels[1]} give {name} in {x.get('unit')} and {y.get('unit')}")
    sa, sb = x.get("std"), y.get("std")
    ok = x.get("determined_by") == "data" == y.get("determined_by") and bool(sa) and bool(sb)
    reason = ""
    if not ok:
        hows = {x.get("determined_by"), y.get("determined_by")} - {"data"}
        reason = (
            f"determined by {' and '.join(sorted(h for h in hows if h)) or 'no std'}, not by the data in both"
        )
    sc = float(np.hypot(sa, sb)) if sa is not None and sb is not None else None
    return _Pair(
        name, _group(name), x.get("unit"), float(x["value"]), float(y["value"]), sa, sb, sc, ok, reason
    )


def compare_calibrations(
    a: Mapping[str, Any], b: Mapping[str, Any], labels: Sequence[str] = ("A", "B"), alpha: float = 0.01
) -> CalibrationComparison:
    """Compare two ``calibration.json`` documents (see the module docstring).

    Raises :class:`~optcal.errors.DataError` naming the difference when they calibrate
    different robots (the ``robot`` blocks differ) or different parameter sets (the robot's
    own parameters differ: another ``[model] geometry``, other joints).
    """
    if not 0.0 < alpha < 1.0:
        from optcal.errors import ArgumentError

        raise ArgumentError("alpha", f"must lie in (0, 1), got {alpha!r}")
    ra, rb = _check(a, labels[0]), _check(b, labels[1])
    for key in _ROBOT_KEYS:
        if ra.get(key) != rb.get(key):
            raise DataError(
                f"{labels[0]} and {labels[1]} calibrate different robots: robot.{key} is {ra.get(key)!r} "
                f"in one and {rb.get(key)!r} in the other; compare calibrations of the same limb and measurer"
            )
    pa, pb = a["parameters"], b["parameters"]
    own_a = {n for n in pa if _group(n) in ROBOT_GROUPS}
    own_b = {n for n in pb if _group(n) in ROBOT_GROUPS}
    if own_a != own_b:
        raise DataError(
            f"{labels[0]} and {labels[1]} estimate different parameter sets: only in {labels[0]}: "
            f"{', '.join(sorted(own_a - own_b)) or 'none'}; only in {labels[1]}: "
            f"{', '.join(sorted(own_b - own_a)) or 'none'}; calibrate both with the same [model] geometry"
        )
    common = [n for n in pa if n in pb]
    common.sort(key=lambda n: _group(n) not in ROBOT_GROUPS)  # robot's own first, order kept
    pairs = [_pair(n, pa[n], pb[n], labels) for n in common]
    tests = {}
    for block in ("robot", "frames"):
        rows = [r for r in pairs if r.tested and (r.group in ROBOT_GROUPS) == (block == "robot")]
        d = np.array([r.value_b - r.value_a for r in rows])
        std = np.array([r.std_combined for r in rows])
        tests[block] = _block(block, [r.name for r in rows], d, (a, b), std, alpha)
    out = []
    for r in pairs:
        z = p = None
        differs = False
        if r.tested and r.std_combined is not None:
            z = (r.value_b - r.value_a) / r.std_combined
            p = float(erfc(abs(z) / np.sqrt(2.0)))
            alpha_k = tests["robot" if r.group in ROBOT_GROUPS else "frames"].alpha_per_parameter
            differs = alpha_k is not None and p < alpha_k
        out.append(
            ParameterDifference(
                r.name, r.group, r.unit, r.value_a, r.value_b, r.value_b - r.value_a, r.std_a, r.std_b,
                r.std_combined, z, p, r.tested, differs, r.reason,
            )
        )  # fmt: skip
    only_a = tuple(n for n in pa if n not in pb)
    only_b = tuple(n for n in pb if n not in pa)
    return CalibrationComparison(
        (str(labels[0]), str(labels[1])), ra, tests["robot"], tests["frames"], tuple(out), only_a, only_b, alpha
    )
