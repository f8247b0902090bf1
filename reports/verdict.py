"""The calibration verdict: a fixed set of rules over a calibration result.

The verdict at the top of the calibration report only reads the result
object (:func:`calibration_verdict`):

- solver: not converged -> fail (do not use the values);
- precision: an estimated parameter whose std exceeds ``WEAK_STD_RATIO`` times
  the median std of the estimated parameters of its unit (deg or mm), or a
  pair with ``|correlation| > HIGH_CORRELATION`` -> warn, add poses; where
  both rest on a prior (``determined_by == "prior"``) -> info, tighten it
  (more poses cannot help);
- datum: parameters held by convention (not identifiable) -> info, naming the
  prior that would determine each;
- noise floor: the one rule and its words, as the summaries and the score report print them
  (:func:`optcal.results.noise_check.noise_verdict`: far below -> warn, the noise model many
  times too large; below -> info; above -> warn, with the robust refit first when outlier poses
  are flagged and a word on an estimator other than ``lm``);
- outliers: any flagged pose -> warn (``--loss huber`` when the loss is plain).

"What to do next" lists the actions in the order solver, outliers, noise,
precision, datum (:func:`next_steps`). The plan and score reports write their
verdicts as the same :class:`Finding` lines, with topics of their own.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from optcal.files.units import m_to_mm, rad_to_deg
from optcal.option_words import option
from optcal.reports.html_page import LEVELS
from optcal.results.calibration_result import CalibrationResult
from optcal.results.noise_check import CHI2_FAR, CHI2_HIGH, CHI2_LOW

__all__ = [
    "CHI2_FAR",
    "CHI2_HIGH",
    "CHI2_LOW",
    "HIGH_CORRELATION",
    "WEAK_STD_RATIO",
    "Finding",
    "calibration_headline",
    "calibration_verdict",
    "next_steps",
    "worst_level",
]

WEAK_STD_RATIO = 5.0  # std / median std of the same unit above which a parameter is weak
HIGH_CORRELATION = 0.95


class Finding(NamedTuple):
    """One line of the verdict.

    Attributes:
        level: ``"ok"``, ``"info"``, ``"warn"`` or ``"fail"``.
        topic: for a calibration ``"solver"``, ``"precision"``, ``"datum"``, ``"noise"`` or
            ``"outliers"``; the plan and score reports name their own.
        message: what the result shows (plain text).
        actions: what to do next (plain text), most useful first; empty when nothing.
    """

    level: str
    topic: str
    message: str
    actions: tuple[str, ...] = ()


# the order of "what to do next": a fix of the data before a refit, before more data
_ACTION_ORDER = ("solver", "outliers", "noise", "precision", "datum")


# ---------------------------------------------------------------- verdict rules


def _solver_finding(result: CalibrationResult) -> Finding:
    s = result.solver
    how = (
        f"{s.method}: {s.message.rstrip('.')}; {s.n_evaluations} evaluations, "
        f"final step {s.final_step_over_std:.1e} σ"
    )
    if s.converged:
        return Finding("ok", "solver", f"Solver converged ({how}).")
    return Finding(
        "fail",
        "solver",
        f"Solver did NOT converge ({how}). The values below are not an estimate.",
        (
            "check the measurements and the setup's nominal base and tool (or omit [base]/[tool] for the "
            "closed-form start), then rerun",
        ),
    )


def _weak(reg, std: np.ndarray, by) -> tuple[list[tuple[int, float]], list[str]]:
    """``([(index, median of its unit)] of the weak parameters, the largest std the data give per unit)``."""
    estimated = [i for i in range(len(reg)) if np.isfinite(std[i]) and std[i] > 0 and by[i] != "fixed"]
    weak, largest = [], []
    for unit in ("deg", "mm"):
        idx = [i for i in estimated if reg[i].unit == unit]
        if not idx:
            continue
        from_data = [i for i in idx if by[i] != "prior"]
        if from_data:
            worst = max(from_data, key=lambda i: std[i])
            largest.append(f"{std[worst]:.2g} {unit} ({reg[worst].name})")
        if len(idx) >= 3:
            median = float(np.median(std[idx]))
            weak += [
                (i, median) for i in sorted(idx, key=lambda i: -std[i]) if std[i] > WEAK_STD_RATIO * median
            ]
    return weak, largest


def _correlated(result: CalibrationResult) -> list[tuple[int, int, float]]:
    """``(i, j, r)`` of the parameter pairs with ``|r| > HIGH_CORRELATION``."""
    reg = result.problem.parameters
    names, R = result.correlation()
    return [
        (reg.index(names[a]), reg.index(names[b]), float(R[a, b]))
        for a in range(len(names))
        for b in range(a + 1, len(names))
        if np.isfinite(R[a, b]) and abs(R[a, b]) > HIGH_CORRELATION
    ]


def _weak_words(reg, std, items) -> str:
    return "; ".join(
        f"{reg[i].name} ± {std[i]:.2g} {reg[i].unit} ({std[i] / m:.0f}× the median {m:.2g} {reg[i].unit})"
        for i, m in items
    )


def _pair_words(reg, items) -> str:
    return "; ".join(f"{reg[i].name} / {reg[j].name} (r = {r:+.3f})" for i, j, r in items)


def _set_by_the_datum(reg, std, by_prior, pairs_prior) -> Finding:
    """The weak or correlated parameters a prior determines: tighten it (more poses cannot help)."""
    involved = {i for i, _ in by_prior} | {k for i, j, _ in pairs_prior for k in (i, j)}
    groups = sorted({reg[i].group for i in involved if reg[i].has_prior})
    which = f"the {' and '.join(groups)} prior{'s' * (len(groups) > 1)}" if groups else "the priors"
    parts = [f"weak: {_weak_words(reg, std, by_prior)}"] if by_prior else []
    parts += [f"correlated: {_pair_words(reg, pairs_prior)}"] if pairs_prior else []
    return Finding(
        "info",
        "precision",
        "Set by the datum, not the data (the data alone cannot identify them; more poses will not "
        f"help): {'; '.join(parts)}.",
        (f"tighten {which} if these need to be more precise",),
    )


def _precision_findings(result: CalibrationResult) -> list[Finding]:
    """Weak and strongly correlated parameters, split by what limits them.

    A parameter determined by the data is limited by the poses (add poses); one
    the data cannot identify and a prior determines (``determined_by == "prior"``)
    is limited by that datum (tighten the prior: more poses cannot help).
    """
    reg = result.problem.parameters
    std = result.std * reg.to_display()
    by = result.identifiability.determined_by
    weak, largest = _weak(reg, std, by)
    pairs = _correlated(result)
    by_data = [(i, m) for i, m in weak if by[i] != "prior"]
    by_prior = [(i, m) for i, m in weak if by[i] == "prior"]
    pairs_data = [(i, j, r) for i, j, r in pairs if "data" in (by[i], by[j])]
    pairs_prior = [(i, j, r) for i, j, r in pairs if "data" not in (by[i], by[j])]
    out = []
    if by_data:
        joints = list(dict.fromkeys(reg[i].joint for i, _ in by_data if reg[i].joint))
        where = f", in particular moving {', '.join(joints)} over its whole range" if joints else ""
        if result.solver.method != "lm":
            where += f" (or use {option('method', 'lm')}, which weighs every measurement)"
        out.append(
            Finding(
                "warn",
                "precision",
                f"Weak parameters (std above {WEAK_STD_RATIO:g}× the median of its unit): "
                f"{_weak_words(reg, std, by_data)}.",
                (f"add poses spread over the joint ranges{where}",),
            )
        )
    if pairs_data:
        out.append(
            Finding(
                "warn",
                "precision",
                f"Strongly correlated (|r| > {HIGH_CORRELATION}): {_pair_words(reg, pairs_data)}.",
                (
                    "add poses that move the correlated parameters independently, or give a prior on one of each pair",
                ),
            )
        )
    if by_prior or pairs_prior:
        out.append(_set_by_the_datum(reg, std, by_prior, pairs_prior))
    if not (by_data or pairs_data):
        worst = "; largest: " + ", ".join(largest) if largest else ""
        out.insert(
            0,
            Finding(
                "ok",
                "precision",
                f"Precision: every std the data determine is within {WEAK_STD_RATIO:g}× the median of its unit, "
                f"no |correlation| above {HIGH_CORRELATION} between them{worst}.",
            ),
        )
    return out


def _datum_action(result: CalibrationResult, name: str) -> str:
    reg = result.problem.parameters
    p = reg[reg.index(name)]
    groups = {reg[reg.index(q)].group for q in result.identifiability.datum_of.get(name, [])}
    own = f"or on the offset itself ([offsets] prior_std_deg = {{ {p.joint} = … }})"
    if groups == {"base"}:
        words = result.frame_names
        return (
            f"give a datum for {name}: a prior on the base (the {words.limb}'s base frame measured with the "
            f"{words.measurer}), {own}"
        )
    if groups == {"tool"}:
        return f"give a datum for {name}: a prior on the tool (the adapter's drawing), {own}"
    return f"give a datum for {name}: a prior on {' or '.join(sorted(groups)) or 'it'}, {own}"


def _datum_findings(result: CalibrationResult) -> list[Finding]:
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    held = [i for i in range(len(reg)) if by[i] == "convention"]
    if not held:
        return []
    actions = [_datum_action(result, reg[i].name) for i in held if reg[i].group == "offset"]
    unseen = [reg[i].name for i in held if not result.identifiability.datum_of.get(reg[i].name)]
    if unseen:
        names = ", ".join(unseen)
        if not result.problem.use_orientation:
            actions.append(
                f"measure orientation (a, b, c) if {names} matter: position-only data cannot see them"
            )
        else:
            actions.append(f"fix {names} from a drawing if they matter: these data cannot see them")
    offsets = [reg[i].joint for i in held if reg[i].group == "offset"]
    if offsets:
        words = result.frame_names
        return [
            Finding(
                "warn",
                "datum",
                f"Not identifiable from these data: {', '.join(reg[i].name for i in held)} (held at the nominal "
                f"by convention). offsets.csv writes 0 for {', '.join(offsets)}: the frames absorb them, so "
                f"predictions in the {words.world} are unaffected, but the {words.limb}'s own controller model "
                "(joint angles about its own base and tip) is off by the true offsets of these joints.",
                tuple(actions),
            )
        ]
    return [
        Finding(
            "info",
            "datum",
            f"Not identifiable from these data: {', '.join(reg[i].name for i in held)} (held at the "
            "nominal by convention; the frames absorb them, the predictions are unaffected).",
            tuple(actions),
        )
    ]


def _noise_findings(result: CalibrationResult) -> list[Finding]:
    """The noise floor: the one rule and its words (:func:`optcal.results.noise_check.noise_verdict`)."""
    noise = result.problem.noise
    seen = f"{result.noise_position_mm:.3g} mm (model {m_to_mm(noise.sigma_position_m):.3g} mm)"
    if result.noise_orientation_deg is not None:
        seen += (
            f", {result.noise_orientation_deg:.3g}° (model {rad_to_deg(noise.sigma_orientation_rad):.3g}°)"
        )
    head = f"Residuals against the noise floor: chi²/dof = {result.chi2_per_dof:.3g}; noise seen in the residuals {seen}."
    verdict = result.noise_verdict
    return [Finding(verdict.level, "noise", f"{head} {verdict.text}", verdict.actions)]


def _outlier_findings(result: CalibrationResult) -> list[Finding]:
    flagged = result.outlier_poses()
    n = result.problem.n_poses
    test = "studentised pose residual"
    if result.outliers is not None:
        test += f", p < {result.outliers.alpha:g}/{n}"
    if not flagged:
        return [Finding("ok", "outliers", f"No outlier poses ({test}).")]
    listed = []
    for o in flagged[:5]:
        ori = "" if o.orientation_deg is None else f", {o.orientation_deg:.3g}°"
        listed.append(f"pose {o.pose} ({o.position_mm:.3g} mm{ori}, p = {o.p_value:.1e})")
    more = f" and {len(flagged) - 5} more" if len(flagged) > 5 else ""
    labels = ("pose " if len(flagged) == 1 else "poses ") + ", ".join(o.pose for o in flagged[:5])
    labels += ", …" if more else ""
    actions: tuple[str, ...]
    if result.solver.method != "lm":
        actions = (f"rerun with {option('method', 'lm')}: the outlier test assumes the weighted optimum",)
    elif result.loss == "linear":
        actions = (f"rerun with {option('loss', 'huber')}", f"check or re-measure {labels}")
    else:
        actions = (f"check or re-measure {labels} (under {option('loss', result.loss)} they carry little weight)",)
    return [
        Finding(
            "warn",
            "outliers",
            f"{len(flagged)} outlier pose(s) of {n} ({test}): " + "; ".join(listed) + more + ".",
            actions,
        )
    ]


def calibration_verdict(result: CalibrationResult) -> list[Finding]:
    """The verdict's findings, in reading order: solver, precision, datum, noise, outliers."""
    return [
        _solver_finding(result),
        *_precision_findings(result),
        *_datum_findings(result),
        *_noise_findings(result),
        *_outlier_findings(result),
    ]


def next_steps(findings: list[Finding], order=_ACTION_ORDER) -> list[str]:
    """The findings' actions, deduplicated, most urgent first.

    ``order``: the topics, most urgent first (by default a calibration's: solver,
    outliers, noise, precision, datum); a topic not in it comes last, in reading order.
    """
    order = tuple(order)
    ordered = sorted(findings, key=lambda f: order.index(f.topic) if f.topic in order else len(order))
    return list(dict.fromkeys(a for f in ordered for a in f.actions))


def worst_level(findings: list[Finding]) -> str:
    """The most severe level among ``findings`` (``"ok"`` when there are none)."""
    return max((f.level for f in findings), key=LEVELS.index, default="ok")


def calibration_headline(findings: list[Finding]) -> tuple[str, str]:
    """``(level, headline)`` of a calibration verdict: the worst level and one sentence."""
    worst = worst_level(findings)
    n_warn = sum(f.level == "warn" for f in findings)
    if worst == "fail":
        return "fail", "Do not use: the solver did not converge."
    if worst == "warn":
        return "warn", f"Converged, with {n_warn} point(s) to check before use."
    return "ok", "Converged and consistent with the noise model: usable as it is."
