"""The plan verdict: a fixed set of rules over a planned session (the plan report and summary read it).

The rules only read the :class:`~optcal.planners.plan.plan_result.SessionPlan` (and,
for the words on what no plan can determine, the identifiability analysis of
the planned poses). The verdict at the top is a fixed set of rules
(:func:`plan_verdict`):

- efficiency: D-efficiency against the certified bound ``>= EFFICIENCY_GOOD``
  -> ok; ``>= EFFICIENCY_LOW`` -> info; below -> warn (a larger pool); a
  singular plan -> fail. The baselines' efficiencies are quoted beside it;
- feasibility: the feasible share of the candidate pool and why the others
  failed; ``< FEASIBLE_LOW`` or clearance not checked -> warn;
- precision: the largest predicted std of each unit (the weakest parameter);
  one above ``WEAK_STD_RATIO`` times the median of its unit -> warn;
- datum: the parameters no plan of this setup determines -> info;
- size (with a sweep): :func:`plan_size_advice`, the size beyond which
  adding poses improves no predicted std by more than ``SIZE_GAIN``; a plan
  smaller than that -> info, with the size to consider.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from optcal.option_words import option
from optcal.reports.number_text import percent, two_digits
from optcal.reports.verdict import WEAK_STD_RATIO, Finding, worst_level

if TYPE_CHECKING:
    from optcal.planners.plan.plan_result import SessionPlan, SizeSweep

__all__ = [
    "ACTION_ORDER",
    "EFFICIENCY_GOOD",
    "EFFICIENCY_LOW",
    "FEASIBLE_LOW",
    "SIZE_GAIN",
    "SizeAdvice",
    "plan_headline",
    "plan_size_advice",
    "plan_verdict",
]

EFFICIENCY_GOOD = 0.95  # D-efficiency against the certified bound above which a plan is as good as any
EFFICIENCY_LOW = 0.80
FEASIBLE_LOW = 0.10  # feasible share of the candidate pool below which the set-up is in question
SIZE_GAIN = 0.05  # the sweep's advice: beyond it, more poses improve no predicted std by more than this

# the order of "what to do next": a plan that cannot be measured before a better plan
ACTION_ORDER = ("efficiency", "feasibility", "size", "precision", "datum")


class SizeAdvice(NamedTuple):
    """What the sweep says about the plan size.

    Attributes:
        n_poses: the smallest swept size from which on each added pose improves every
            predicted std by less than ``gain`` (through the sweep's end).
        gain: the relative improvement threshold (``SIZE_GAIN``).
        still_improving: the sweep's last pose still improves some std by ``gain`` or more
            (``n_poses`` is then the largest swept size: a longer sweep would say more).
        plan_excess: at the plan's size, the largest ``std / std at n_poses - 1`` over the
            parameters (None when the plan's size was not swept or is beyond ``n_poses``).
        plan_parameter: the parameter with that excess (None likewise).
    """

    n_poses: int
    gain: float
    still_improving: bool
    plan_excess: float | None
    plan_parameter: str | None


def plan_size_advice(sweep: SizeSweep, n_plan: int, gain: float = SIZE_GAIN) -> SizeAdvice | None:
    """The plan-size advice of a sweep (``SessionPlan.sweep``), or None with under two sizes.

    Along the sweep's nested greedy designs, the gain of one more pose is
    ``max over parameters of 1 - std(k + 1) / std(k)`` (the worst std's relative
    improvement); the advice is the smallest swept k from which on every gain is
    below ``gain``: beyond k poses, adding a pose improves no predicted std by
    ``gain`` or more (``plan_session`` sweeps consecutive sizes; a longer step
    counts by its geometric-mean gain per pose).
    """
    sizes = [int(s) for s in sweep.sizes]
    if len(sizes) < 2:
        return None
    names = list(sweep.predicted_std)
    S = np.array(
        [[np.nan if v is None else float(v) for v in sweep.predicted_std[n]] for n in names], dtype=np.float64
    ).reshape(len(names), len(sizes))
    per_pose = 1.0 / np.maximum(np.diff(sizes), 1)  # a step of several poses: its gain per pose
    with np.errstate(invalid="ignore", divide="ignore"):
        step = 1 - (S[:, 1:] / S[:, :-1]) ** per_pose
    step = np.where(
        np.isfinite(step), step, np.where(np.isfinite(S[:, 1:]), 1.0, 0.0)
    )  # newly determined: a gain
    worst = step.max(axis=0)  # (K - 1,) gain of the pose added after each size
    above = np.flatnonzero(worst >= gain)
    k_adv = sizes[above[-1] + 1] if above.size else sizes[0]
    excess = parameter = None
    if n_plan in sizes and n_plan < k_adv:
        j, j_adv = sizes.index(n_plan), sizes.index(k_adv)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = S[:, j] / S[:, j_adv]
        if np.isfinite(ratio).any():
            i = int(np.nanargmax(ratio))
            excess, parameter = float(ratio[i] - 1), names[i]
    return SizeAdvice(k_adv, gain, bool(worst[-1] >= gain), excess, parameter)


# ---------------------------------------------------------------- verdict rules


def parameter_units(plan: SessionPlan) -> dict[str, str]:
    """Parameter name -> its display unit (``"deg"``, ``"mm"``) in the plan's registry."""
    reg = plan.setup.parameters
    return {p.name: p.unit for p in reg}


def _efficiency_finding(plan: SessionPlan) -> Finding:
    d, b = plan.plan, plan.bound
    if d.d_efficiency is None or not np.isfinite(d.log_det):
        return Finding(
            "fail",
            "efficiency",
            "The plan's information matrix is singular: it does not determine every estimated parameter.",
            ("plan more poses, or check the setup's joint limits and [plan] joint_margin_deg",),
        )
    eff = d.d_efficiency
    loose = (
        "" if b.status in ("optimal", "converged") else f" (bound status: {b.status}; the bound is looser)"
    )
    others = "; ".join(
        f"{x.name} ({x.n_poses} poses) {'—' if x.d_efficiency is None else percent(x.d_efficiency)}"
        for x in plan.baselines
    )
    head = (
        f"D-efficiency {percent(eff)} of the certified bound ({b.kind}, gap {b.gap:.1e}){loose}: no "
        f"{d.n_poses}-pose design from this pool has a confidence ellipsoid whose geometric-mean axis is more "
        f"than {100 * (1 - np.sqrt(eff)):.1f} % shorter."
    )
    if others:
        head += f" Baselines against the bound of their own size: {others}."
    if loose:  # the certificate stopped early: the efficiency is a lower bound, maybe far below the truth
        return Finding(
            "warn",
            "efficiency",
            head + " The bound stopped before its certificate converged, so this efficiency understates the plan.",
            ("rerun to let the bound converge (the status names the limit it hit), or judge by the baselines",),
        )
    if eff >= EFFICIENCY_GOOD:
        return Finding("ok", "efficiency", head)
    action = (
        f"rerun with a larger {option('pool_size')} (more candidates to choose from); a loose bound also lowers this figure",
    )
    return Finding("info" if eff >= EFFICIENCY_LOW else "warn", "efficiency", head, action)


def _feasibility_finding(plan: SessionPlan) -> Finding:
    pool = plan.pool
    failed = sorted(pool.failed.items(), key=lambda kv: -kv[1])
    why = "; ".join(f"{reason} ({n})" for reason, n in failed if n)
    msg = (
        f"{pool.feasible} of {pool.size} candidates ({percent(pool.feasible_fraction)}) are feasible"
        + (f"; the others fail because {why}" if why else "")
        + f". Reachability: {pool.reachability}; clearance "
        + ("checked." if pool.clearance_checked else "NOT checked (no capsule model of the bodies).")
    )
    actions = []
    if pool.feasible_fraction < FEASIBLE_LOW:
        actions.append(
            "move the limb base ([base] xyz_m) within the measurer's reach, or widen its joint margins"
        )
    if not pool.clearance_checked:
        actions.append("check the planned poses for collisions by hand: clearance was not checked")
    return Finding("warn" if actions else "ok", "feasibility", msg, tuple(actions))


def _precision_findings(plan: SessionPlan) -> list[Finding]:
    units = parameter_units(plan)
    std = {n: v for n, v in plan.plan.predicted_std.items() if v is not None and np.isfinite(v)}
    rand = next((x for x in plan.baselines if x.name == "random"), None)
    largest, weak = [], []
    for unit in ("deg", "mm"):
        names = [n for n in std if units.get(n) == unit]
        if not names:
            continue
        worst = max(names, key=std.__getitem__)
        vs = ""
        r_std = None if rand is None else rand.predicted_std.get(worst)
        if r_std:
            vs = f" (random poses: ± {two_digits(r_std)} {unit})"
        largest.append(f"{worst} ± {two_digits(std[worst])} {unit}{vs}")
        if len(names) >= 3:
            median = float(np.median([std[n] for n in names]))
            weak += [n for n in names if std[n] > WEAK_STD_RATIO * median]
    msg = "Weakest predicted parameters (1σ, the largest of each unit): " + " and ".join(largest) + "."
    if not weak:
        return [
            Finding(
                "ok",
                "precision",
                msg + f" Every predicted std is within {WEAK_STD_RATIO:g}× the median of its unit.",
            )
        ]
    return [
        Finding(
            "warn",
            "precision",
            msg + f" Above {WEAK_STD_RATIO:g}× the median of its unit: {', '.join(weak)}.",
            ("plan more poses, or give a prior on the weak parameters",),
        )
    ]


def _datum_findings(plan: SessionPlan) -> list[Finding]:
    """The parameters the plan does not estimate: fixed by a zero prior std, or held by the datum convention."""
    reg = plan.setup.parameters
    missing = [p for p in reg if p.name not in plan.plan.predicted_std]
    fixed = [p.name for p in missing if p.is_fixed]
    held = [p.name for p in missing if not p.is_fixed]
    out = []
    if held:
        from optcal.identification.identifiability import (
            analyse_identifiability,  # the planner's dependencies: lazily
        )
        from optcal.planners.plan.plan_design import design_problem

        ident = analyse_identifiability(design_problem(plan.setup, plan.q_rad))
        words = {s.split(" ", 1)[0].rstrip(":"): s for s in ident.unidentifiable}
        out.append(
            Finding(
                "info",
                "datum",
                "Not determined by any plan of this setup: "
                + "; ".join(words.get(n, n) for n in held)
                + ". Held at the nominal by convention; the frames absorb them, the calibrated predictions "
                "are unaffected.",
                ("give a prior on the base or the tool (a lab datum) if these matter",),
            )
        )
    if fixed:
        out.append(Finding("info", "datum", f"Fixed at the nominal (prior std 0): {', '.join(fixed)}."))
    return out


def _size_findings(plan: SessionPlan) -> list[Finding]:
    if plan.sweep is None:
        return [
            Finding(
                "info",
                "size",
                "No sweep: rerun with --sweep MIN:MAX to see the precision against the plan size.",
            )
        ]
    n = int(plan.q_rad.shape[0])
    adv = plan_size_advice(plan.sweep, n)
    if adv is None:
        return []
    sizes = plan.sweep.sizes
    pct = f"{100 * adv.gain:.0f} %"
    if adv.still_improving:
        msg = (
            f"Sweep {sizes[0]}–{sizes[-1]} poses: up to {sizes[-1]} poses, an added pose still improves some "
            f"predicted std by {pct} or more; a sweep to larger sizes would show where it levels off."
        )
    elif adv.n_poses == sizes[0]:
        msg = (
            f"Sweep {sizes[0]}–{sizes[-1]} poses: from {sizes[0]} poses on, each added pose improves every "
            f"predicted std by less than {pct}."
        )
    else:
        msg = (
            f"Sweep {sizes[0]}–{sizes[-1]} poses: beyond {adv.n_poses} poses, each added pose improves every "
            f"predicted std by less than {pct}."
        )
    if adv.plan_excess is not None:
        msg += (
            f" At the plan's {n} poses the worst std ({adv.plan_parameter}) is {100 * adv.plan_excess:.0f} % "
            f"above its value at {adv.n_poses}."
        )
    if n < adv.n_poses:
        return [
            Finding(
                "info", "size", msg, (f"consider {adv.n_poses} poses (optcal plan --poses {adv.n_poses})",)
            )
        ]
    return [Finding("ok", "size", msg)]


def plan_verdict(plan: SessionPlan) -> list[Finding]:
    """The plan verdict's findings, in reading order: efficiency, feasibility, precision, datum, size."""
    return [
        _efficiency_finding(plan),
        _feasibility_finding(plan),
        *_precision_findings(plan),
        *_datum_findings(plan),
        *_size_findings(plan),
    ]


def plan_headline(plan: SessionPlan, findings: list[Finding]) -> tuple[str, str]:
    level = worst_level(findings)
    n = plan.q_rad.shape[0]
    if level == "fail":
        return "fail", "Do not measure: the plan does not determine every parameter."
    if level == "warn":
        n_warn = sum(f.level == "warn" for f in findings)
        return "warn", f"{n} poses planned, with {n_warn} point(s) to check before measuring."
    return (
        "ok",
        f"{n} poses planned, ready to measure: D-efficiency {percent(plan.plan.d_efficiency)} of the bound.",
    )
