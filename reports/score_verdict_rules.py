"""The score verdict: the fixed rules that read a scored dataset, and the headline they give.

The rules read the typed :class:`~optcal.planners.scoring.score_result.DatasetScore` (never its
``optcal.score/2`` document) and, for a measurement file, its calibration.
The score carries neither the setup nor a pose list's joint angles: pass
``setup`` and ``poses`` for the units from the registry, the joint limits
and the joint coverage of a pose list. The verdict at the top is a fixed set
of rules (:func:`score_verdict`):

- solver (measured): the calibration did not converge -> fail;
- identifiability: what the data determine (by the data, with a prior) and
  what not (in words) -> info when something is not identifiable;
- precision: the largest predicted std of each unit; one above
  ``WEAK_STD_RATIO`` times the median of its unit -> warn, add poses;
- efficiency: D-efficiency against an optimised plan of the same size (when the score
  planned one: ``compare_plan``), else against the certified bound (which no plan beats,
  so the level is never better than the plan's would be) ``>= EFFICIENCY_GOOD`` -> ok,
  ``>= EFFICIENCY_LOW`` -> info, below -> warn;
- noise (measured): the one rule and its words, as the calibration report and the summaries
  give them (:func:`optcal.results.noise_check.noise_verdict`);
- outliers (measured): any flagged pose -> warn;
- Monte Carlo: every empirical / predicted std within ``1 ± 3/sqrt(2 N)``
  (N runs: three sampling standard errors of a std) -> ok, else warn;
- add: the poses to add and what they gain.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optcal.option_words import option
from optcal.reports.number_text import percent, two_digits
from optcal.reports.plan_verdict_rules import EFFICIENCY_GOOD, EFFICIENCY_LOW
from optcal.reports.verdict import WEAK_STD_RATIO, Finding, worst_level

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import Setup
    from optcal.planners.scoring.score_result import DatasetScore

__all__ = ["ScoreContext", "score_headline", "score_verdict"]

_LENGTH_COMPONENTS = ("x", "y", "z", "length")


class ScoreContext:
    """What the report knows beyond the score document: units, the chain, the data's joint angles."""

    def __init__(self, score: DatasetScore, setup: Setup | None, poses: PoseSet | None):
        cal = score.calibration
        problem = None if cal is None else cal.problem
        self.registry = (
            setup.parameters if setup is not None else (None if problem is None else problem.parameters)
        )
        self.chain = setup.chain if setup is not None else (None if problem is None else problem.chain)
        self.measurer = None if setup is None else setup.measurer
        self.noise = setup.noise if setup is not None else (None if problem is None else problem.noise)
        self.q_rad: np.ndarray | None
        self.labels: list[str] | None
        if problem is not None:
            self.q_rad, self.labels = problem.q_rad, list(problem.pose_labels)
        elif poses is not None:
            self.q_rad = poses.q_rad
            self.labels = list(poses.labels) if poses.labels else [str(i + 1) for i in range(poses.n_poses)]
        else:
            self.q_rad, self.labels = None, None

    def unit(self, name: str) -> str:
        """``"deg"`` or ``"mm"``: from the registry, else by the score's rule (translations in mm)."""
        if self.registry is not None and name in self.registry.names:
            return self.registry[self.registry.index(name)].unit
        return "mm" if name.rsplit(".", 1)[-1] in _LENGTH_COMPONENTS else "deg"


# ---------------------------------------------------------------- verdict rules


def _determined_by(score: DatasetScore) -> dict[str, str]:
    """Parameter name -> what determines it (data, prior, fixed, convention)."""
    names = score.information.problem.parameters.names
    return dict(zip(names, score.identifiability.determined_by, strict=True))


def _identifiability_finding(score: DatasetScore) -> Finding:
    ident = score.identifiability
    by = _determined_by(score)
    n_data = sum(v == "data" for v in by.values())
    with_prior = [n for n, v in by.items() if v == "prior"]
    fixed = [n for n, v in by.items() if v == "fixed"]
    msg = (
        f"Rank {ident.rank} of {ident.n_parameters} parameters "
        f"({'full pose' if score.use_orientation else 'position-only'} data): {n_data} determined by the data"
        + (f", {len(with_prior)} with a prior ({', '.join(with_prior)})" if with_prior else "")
        + (f", {len(fixed)} fixed ({', '.join(fixed)})" if fixed else "")
        + "."
    )
    if not ident.unidentifiable:
        return Finding("ok", "identifiability", msg + " Every other parameter is identifiable.")
    return Finding(
        "info",
        "identifiability",
        msg
        + " Not identifiable from these data: "
        + "; ".join(ident.unidentifiable)
        + " (held at the nominal; the frames absorb them, the predictions are unaffected).",
        ("give a prior on the base or the tool (a lab datum) if the held parameters matter",),
    )


def _precision_finding(score: DatasetScore, ctx: ScoreContext) -> Finding:
    std = {n: v for n, v in score.predicted_std.items() if v is not None}
    largest, weak = [], []
    for unit in ("deg", "mm"):
        names = [n for n in std if ctx.unit(n) == unit]
        if not names:
            continue
        worst = max(names, key=std.__getitem__)
        largest.append(f"{worst} ± {two_digits(std[worst])} {unit}")
        if len(names) >= 3:
            median = float(np.median([std[n] for n in names]))
            weak += [n for n in names if std[n] > WEAK_STD_RATIO * median]
    msg = "Weakest predicted parameters (1σ, the largest of each unit): " + " and ".join(largest) + "."
    if not weak:
        return Finding(
            "ok",
            "precision",
            msg + f" Every predicted std is within {WEAK_STD_RATIO:g}× the median of its unit.",
        )
    action = (
        "measure the poses to add below and calibrate again"
        if score.add is not None
        else "rerun optcal score with --add K for the poses that help most, and measure them"
    )
    return Finding(
        "warn",
        "precision",
        msg + f" Above {WEAK_STD_RATIO:g}× the median of its unit: {', '.join(weak)}.",
        (action,),
    )


def _efficiency_finding(score: DatasetScore) -> Finding:
    eff = score.efficiency
    if eff is None:
        return Finding(
            "info",
            "efficiency",
            "No D-efficiency: the setup has no measurer to plan an optimised session with.",
        )
    n = score.n_poses
    inside = score.in_shared_workspace
    if eff.vs_optimised_plan is not None and eff.optimised_plan_vs_bound is not None:
        msg = (
            f"D-efficiency {percent(eff.vs_optimised_plan)} of an optimised plan of the same size ({n} poses; it "
            f"reaches {percent(eff.optimised_plan_vs_bound)} of the bound), {percent(eff.vs_bound)} of the certified "
            f"bound ({eff.bound_kind}; feasible pool {eff.pool_feasible} of {eff.pool_size})."
        )
        v = eff.vs_optimised_plan
    else:  # no plan compared: the bound, which no plan of this size from the pool beats
        msg = (
            f"D-efficiency {percent(eff.vs_bound)} of the certified bound for {n} poses ({eff.bound_kind}; feasible "
            f"pool {eff.pool_feasible} of {eff.pool_size}): no plan of this size from the pool does better than "
            f"the bound (an optimised plan is compared with {option('compare_plan', True)})."
        )
        v = eff.vs_bound
    if inside is not None and inside < n:
        msg += (
            f" Only {inside} of the {n} poses lie in the shared workspace: the dataset can exceed the bound."
        )
    if v >= EFFICIENCY_GOOD:
        return Finding("ok", "efficiency", msg)
    action = (
        f"for the next session, measure an optimised plan (optcal plan --poses {n}) or add the poses below",
    )
    return Finding("info" if v >= EFFICIENCY_LOW else "warn", "efficiency", msg, action)


def _workspace_finding(score: DatasetScore) -> list[Finding]:
    """Poses outside the setup's shared workspace: the placement or the data are not what the setup says."""
    inside = score.in_shared_workspace
    if inside is None:
        return []
    n = score.n_poses
    if inside == n:
        return [Finding("ok", "workspace", f"All {n} poses lie in the shared workspace of this setup.")]
    outside = score.outside_workspace
    shown = ", ".join(outside[:6]) + (", …" if len(outside) > 6 else "")
    verb = "were measured" if score.measured else "are planned"
    return [
        Finding(
            "warn",
            "workspace",
            f"{n - inside} of the {n} poses lie outside the shared workspace this setup describes, yet {verb}: "
            f"poses {shown}. Either the placement in the setup ([base], the measurer, [plan] margins) is not the "
            "lab's, or the data are not what the setup describes.",
            (
                "check the setup's [base] xyz_m / rpy_rad, measurer and [plan] margins against the lab (a calibration "
                "on these data gives the measured base), or check which setup these data were measured with",
            ),
        )
    ]


def _measurement_findings(score: DatasetScore, ctx: ScoreContext) -> list[Finding]:
    meas = score.measurements
    if meas is None:
        return []
    out = []
    if not meas.converged:
        out.append(
            Finding(
                "fail",
                "solver",
                "The calibration of the measurements did NOT converge: the residual-based figures below are not "
                "an estimate.",
                ("run optcal calibrate on the file and follow its report",),
            )
        )
    seen = f"{meas.noise_position_mm:.3g} mm"
    if ctx.noise is not None:
        seen += f" (model {1000 * ctx.noise.sigma_position_m:.3g} mm)"
    if meas.noise_orientation_deg is not None:
        seen += f", {meas.noise_orientation_deg:.3g}°"
        if ctx.noise is not None:
            seen += f" (model {np.rad2deg(ctx.noise.sigma_orientation_rad):.3g}°)"
    c, p = meas.noise.chi2_per_dof, meas.noise.p_value
    head = f"Residuals against the noise model: chi²/dof = {c:.3g} (p = {p:.3g}); noise seen {seen}."
    verdict = meas.noise_verdict  # the one rule's words (optcal.results.noise_check)
    out.append(Finding(verdict.level, "noise", f"{head} {verdict.text}", verdict.actions))
    flagged = meas.outliers
    if not flagged:
        out.append(Finding("ok", "outliers", "No outlier poses (studentised pose residual, Bonferroni)."))
    else:
        labels = ", ".join(o.pose for o in flagged[:5]) + (", …" if len(flagged) > 5 else "")
        out.append(
            Finding(
                "warn",
                "outliers",
                f"{len(flagged)} outlier pose(s) of {score.n_poses}: {labels}.",
                (f"check or re-measure poses {labels}", f"calibrate with {option('loss', 'huber')}"),
            )
        )
    return out


def _monte_carlo_finding(score: DatasetScore) -> list[Finding]:
    mc = score.monte_carlo
    if mc is None:
        return []
    n, ok = mc.n_runs, mc.n_converged
    tol = 3.0 / np.sqrt(2.0 * max(ok, 1))
    ratios = {p.name: p.ratio for p in mc.parameters()}
    off = [k for k, r in ratios.items() if not (1 - tol <= r <= 1 + tol)]
    msg = (
        f"Monte Carlo ({n} simulated sessions, {ok} converged): empirical / predicted std "
        f"{min(ratios.values()):.2f}–{max(ratios.values()):.2f}"
    )
    if ok < n:
        return [
            Finding(
                "warn",
                "monte carlo",
                msg
                + f"; {n - ok} simulated calibrations did not converge: the linear prediction may not hold.",
                ("compare the Monte Carlo stds below with the predicted ones before trusting either",),
            )
        ]
    if not off:
        return [
            Finding(
                "ok",
                "monte carlo",
                msg
                + f", within the sampling error (±{100 * tol:.0f} % at 3σ for {ok} runs): the predicted stds hold.",
            )
        ]
    return [
        Finding(
            "warn",
            "monte carlo",
            msg + f"; outside ±{100 * tol:.0f} % (3σ sampling error): {', '.join(off)}.",
            (f"use the Monte Carlo (empirical) stds for {', '.join(off)}",),
        )
    ]


def _add_finding(score: DatasetScore, ctx: ScoreContext) -> list[Finding]:
    add = score.add
    if add is None:
        return []
    before = {n: v for n, v in score.predicted_std.items() if v is not None}
    after = {n: v for n, v in add.predicted_std_after.items() if v is not None}
    parts = []
    for unit in ("deg", "mm"):
        names = [n for n in before if ctx.unit(n) == unit and n in after]
        if names:
            worst = max(names, key=before.__getitem__)
            gain = 1 - after[worst] / before[worst]
            parts.append(
                f"{worst} {two_digits(before[worst])} → {two_digits(after[worst])} {unit} (−{100 * gain:.0f} %)"
            )
    return [
        Finding(
            "info",
            "add",
            f"Adding the {add.k} poses listed below (feasible for the measurer) lowers the weakest stds: "
            + "; ".join(parts)
            + ".",
        )
    ]


def score_verdict(score: DatasetScore, setup: Setup | None = None) -> list[Finding]:
    """The score verdict's findings, in reading order (see the module docstring)."""
    ctx = ScoreContext(score, setup, None)
    measured = _measurement_findings(score, ctx)
    return [
        *[f for f in measured if f.topic == "solver"],
        _identifiability_finding(score),
        _precision_finding(score, ctx),
        _efficiency_finding(score),
        *_workspace_finding(score),
        *[f for f in measured if f.topic != "solver"],
        *_monte_carlo_finding(score),
        *_add_finding(score, ctx),
    ]


def score_headline(score: DatasetScore, findings: list[Finding]) -> tuple[str, str]:
    """``(level, sentence)`` at the top of the report: the worst finding's level, in words."""
    level = worst_level(findings)
    n, ident = score.n_poses, score.identifiability
    what = "measured poses" if score.measured else "poses"
    if level == "fail":
        return "fail", "Do not use: the calibration of these measurements did not converge."
    if level == "warn":
        n_warn = sum(f.level == "warn" for f in findings)
        return "warn", f"{n} {what} scored, with {n_warn} point(s) to check."
    return (
        "ok",
        f"{n} {what} scored: they determine {ident.n_estimated} of {ident.n_parameters} parameters well.",
    )
