"""The plan report: a planned session on one self-contained page, its figures as PNGs beside it.

The report only reads the :class:`~optcal.planners.plan.plan_result.SessionPlan`; its
verdict is :func:`optcal.reports.plan_verdict_rules.plan_verdict`.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from optcal.identification.observability import ObservabilityIndices
from optcal.planners.plan.plan_settings import plan_settings
from optcal.reports import figures
from optcal.reports.figure_workers import render_named
from optcal.reports.html_page import (
    RenderedReport,
    cards_html,
    figure_html,
    figure_png,
    html_table,
    render_page,
    verdict_html,
)
from optcal.reports.number_text import percent, std_text
from optcal.reports.plan_verdict_rules import (
    ACTION_ORDER,
    SIZE_GAIN,
    parameter_units,
    plan_headline,
    plan_size_advice,
    plan_verdict,
)
from optcal.reports.pose_figures import joint_strip_values
from optcal.reports.robot_sticks import session_sticks_mm
from optcal.reports.session_report import session_figure_calls, session_section
from optcal.reports.verdict import Finding, next_steps

if TYPE_CHECKING:
    from optcal.planners.plan.plan_result import DesignSummary, SessionPlan

__all__ = ["plan_figure_calls", "plan_sections", "render_plan_report"]


# ---------------------------------------------------------------- sections


def _verdict_section(plan: SessionPlan, findings: list[Finding]) -> str:
    level, headline = plan_headline(plan, findings)
    box = verdict_html(
        level,
        headline,
        [(f.level, f.message) for f in findings],
        next_steps(findings, ACTION_ORDER),
        "nothing; measure the poses below in their order.",
    )
    d = plan.plan
    base = {x.name: x for x in plan.baselines}
    vs = " / ".join(
        "—" if base.get(k) is None or base[k].d_efficiency is None else percent(base[k].d_efficiency)
        for k in ("random", "paper recipe")
    )
    cards = [
        ("poses (criterion)", f"{d.n_poses} ({plan.criterion})"),
        ("D-efficiency vs certified bound", "—" if d.d_efficiency is None else percent(d.d_efficiency)),
        ("random / paper recipe", vs),
        ("feasible candidates", f"{plan.pool.feasible} / {plan.pool.size}"),
        ("joint travel, measuring order", f"{np.rad2deg(plan.travel.measuring_order_rad):.0f}°"),
    ]
    return box + cards_html(cards)


def _indices(design: DesignSummary) -> ObservabilityIndices:
    """A design's observability indices (typed ``object`` in :mod:`~optcal.planners.plan.plan_result`
    until issue 24's rewrite: checked here)."""
    obs = design.observability
    if not isinstance(obs, ObservabilityIndices):
        raise TypeError(f"a design's observability is a {type(obs).__name__}, not ObservabilityIndices")
    return obs


def _designs_section(plan: SessionPlan) -> str:
    designs = [plan.plan, *plan.baselines]
    rows = [
        (
            x.name,
            x.n_poses,
            "—" if x.d_efficiency is None else percent(x.d_efficiency),
            f"{x.log_det:.2f}",
            f"{_indices(x).condition_number:.1f}",
            f"{_indices(x).O1:.3g}",
        )
        for x in designs
    ]
    compare = html_table(
        ("design", "poses", "D-efficiency", "log det", "condition number", "O1"), rows, numeric=range(1, 6)
    )
    units = parameter_units(plan)
    std_rows = [
        (name, units.get(name, ""), *(std_text(x.predicted_std.get(name)) for x in designs))
        for name in plan.plan.predicted_std
    ]
    table = html_table(
        ("parameter", "unit", *(f"{x.name} ({x.n_poses})" for x in designs)),
        std_rows,
        numeric=range(2, 2 + len(designs)),
    )
    note = (
        '<p class="note">Predicted 1σ from the noise model and priors at the nominal model (the Cramér–Rao '
        "bound of a calibration from these poses). D-efficiency: (det M / its certified upper bound over all "
        "designs of the same size drawn from the feasible pool)<sup>1/m</sup>, m the number of estimated "
        "parameters; each design against the bound for its own size. Random: feasible poses drawn at random; "
        "paper recipe: the joint-box corners shrunk by a margin, kept where feasible.</p>"
    )
    return compare + table + note


def _sweep_png(sizes, stds: dict, unit: str, what: str, marks: dict) -> bytes:
    return figure_png(
        figures.sweep_plot(
            sizes,
            stds,
            ylabel=f"predicted 1σ [{unit}]",
            title=f"Predicted std of the {what} against the number of poses",
            marks=marks,
        )
    )


def _sweep_figures(plan: SessionPlan) -> list[tuple[str, Callable[[], bytes], str]]:
    """``(name, the call that draws it, caption)`` of each sweep figure (none without a sweep)."""
    if plan.sweep is None:
        return []
    sweep = plan.sweep
    units = parameter_units(plan)
    n = int(plan.q_rad.shape[0])
    adv = plan_size_advice(sweep, n)
    marks = {f"plan: {n}": n}
    if adv is not None and adv.n_poses != n and not adv.still_improving:
        marks[f"gains < {100 * adv.gain:.0f} % beyond {adv.n_poses}"] = adv.n_poses
    out: list[tuple[str, Callable[[], bytes], str]] = []
    for unit, what in (("deg", "offsets and rotations"), ("mm", "translations")):
        stds = {k: v for k, v in sweep.predicted_std.items() if units.get(k) == unit}
        if not stds:
            continue

        caption = (
            f"Predicted 1σ [{unit}] of the {what} for nested greedy plans of each size (log scale; the plan "
            "itself is also improved by exchange). Dashed: the plan's size and the size beyond which each added "
            f"pose improves every std by less than {100 * SIZE_GAIN:.0f} %."
        )
        out.append((f"sweep_{unit}", partial(_sweep_png, sweep.sizes, stds, unit, what, marks), caption))
    return out


def _strips_png(plan: SessionPlan) -> bytes:
    chain = plan.setup.chain
    strips = figures.joint_strips(
        *joint_strip_values(plan.q_rad, chain.lower_rad, chain.upper_rad, chain.joint_names, chain.prismatic),
        title=f"Joint coverage: the {plan.q_rad.shape[0]} planned poses against the joint limits",
        margin_deg=float(np.rad2deg(plan_settings(plan.setup).joint_margin_rad)),
    )
    return figure_png(strips)


def _positions_png(plan: SessionPlan) -> bytes:
    k = plan.q_rad.shape[0]
    landmarks = {"iiwa base": np.zeros(3)}
    if plan.setup.base.T_nominal is not None:
        landmarks["limb base"] = 1000.0 * plan.setup.base.T_nominal[:3, 3]
    shown = sorted({0, k // 2, k - 1})  # both robots at the first, a middle and the last pose
    sticks = session_sticks_mm(plan.setup, plan.q_rad, plan.q_measurer_rad, shown) if k else None
    positions = figures.positions_3d(
        1000.0 * plan.T_world_tool[:, :3, 3],
        np.arange(1, k + 1),
        value_label="measuring order (pose)",
        labels=[str(i + 1) for i in range(k)],
        path="measuring order",
        landmarks=landmarks,
        title="Planned tool positions in the iiwa base frame (nominal model)",
        sticks=sticks,
    )
    return figure_png(positions)


_COVERAGE = (
    ("joint_coverage", _strips_png, "Planned joint angles against the limb's joint limits."),
    (
        "tool_positions_3d",
        _positions_png,
        "Predicted tool positions of the planned poses in the iiwa base frame, coloured and joined in "
        "measuring order; squares: the iiwa base and the limb base; both robots drawn as stick figures "
        "at the first, a middle and the last pose.",
    ),
)


def plan_figure_calls(plan: SessionPlan) -> dict[str, Callable[[], bytes]]:
    """Figure name -> the call that draws it (PNG bytes), one per figure of :func:`plan_sections`, to be
    drawn in any order or process (the sweep's, the coverage's, the session's)."""
    calls = {name: draw for name, draw, _ in _sweep_figures(plan)}
    calls.update({name: (lambda draw=draw: draw(plan)) for name, draw, _ in _COVERAGE})
    calls.update(session_figure_calls(plan))
    return calls


def _poses_section(plan: SessionPlan) -> str:
    chain, measurer = plan.setup.chain, plan.setup.measurer
    m_names = (
        list(measurer.joint_names)
        if measurer is not None and len(measurer.joint_names) == plan.q_measurer_rad.shape[1]
        else [f"m{j + 1}" for j in range(plan.q_measurer_rad.shape[1])]
    )
    q, qm = np.rad2deg(plan.q_rad), np.rad2deg(plan.q_measurer_rad)
    rows = [
        (str(i + 1), *(f"{v:.2f}" for v in q[i]), *(f"{v:.1f}" for v in qm[i])) for i in range(q.shape[0])
    ]
    n = len(chain.joint_names)
    table = html_table(
        ("pose", *chain.joint_names, *m_names),
        rows,
        numeric=range(0, 1 + n + len(m_names)),
        classes="compact",
    )
    t = plan.travel
    note = (
        f'<p class="note">In measuring order. Limb joints {html.escape(", ".join(chain.joint_names))} and measurer '
        f"joints {html.escape(', '.join(m_names))} in deg (a measurer configuration with the most margin for "
        f"each). Joint travel {np.rad2deg(t.measuring_order_rad):.0f}° in this order, "
        f"{np.rad2deg(t.selection_order_rad):.0f}° in the order selected. The same list is "
        "<code>plan.csv</code>.</p>"
    )
    return f'<div class="scroll">{table}</div>{note}'


def _pool_section(plan: SessionPlan) -> str:
    pool, b = plan.pool, plan.bound
    rows = [("feasible", pool.feasible)]
    rows += [(f"failed: {reason}", n) for reason, n in sorted(pool.failed.items(), key=lambda kv: -kv[1])]
    rows += [(f"feasible, drawn as {s}", n) for s, n in pool.feasible_by_source.items()]
    if pool.paper_recipe_feasible_corners is not None:
        rows.append(("paper recipe: feasible corners", pool.paper_recipe_feasible_corners))
    pool_table = html_table(("candidates", f"of {pool.size}"), rows, numeric=(1,))
    kv = [
        ("reachability", pool.reachability),
        ("clearance", "checked" if pool.clearance_checked else "NOT checked"),
        ("bound: log det ≤", f"{b.logdet_upper:.4f}"),
        ("bound: kind", b.kind),
        ("bound: relaxed log det, gap", f"{b.relaxed_logdet:.4f}, {b.gap:.2e}"),
        ("bound: solver, status", f"{b.solver}, {b.status}"),
        ("time", ", ".join(f"{k} {v:.2f} s" for k, v in plan.timings_s.items())),
    ]
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in kv)
    return pool_table + f'<table class="kv"><tbody>{body}</tbody></table>'


def render_plan_report(plan: SessionPlan) -> RenderedReport:
    """Render the report of ``plan`` (figures and HTML) without writing anything (:func:`plan_sections`)."""
    sections, pngs, subtitle = plan_sections(plan)
    page = render_page(
        "Session plan report",
        sections,
        subtitle,
        footer="optcal plan report. Figures also saved as PNG in figures/ beside this file.",
    )
    return RenderedReport(page, pngs)


def plan_sections(plan: SessionPlan, pngs: Mapping[str, bytes] | None = None) -> tuple[list, dict, str]:
    """``(sections, figures, subtitle)`` of the plan report: ``(heading, html)`` pairs and name -> PNG.

    Sections: the verdict (:func:`plan_verdict`), the predicted precision of
    the plan and the baselines, the plan size (with a sweep), the coverage of
    the joint ranges and of the workspace, the pose list, the candidate pool
    and the certificate. ``pngs``: the values of :func:`plan_figure_calls` where the caller drew them
    (the demo, with its other figures); None: drawn here.
    """
    findings = plan_verdict(plan)
    pngs = render_named(plan_figure_calls(plan)) if pngs is None else dict(pngs)
    sweep = [(name, pngs[name], caption) for name, _, caption in _sweep_figures(plan)]
    coverage = [(name, pngs[name], caption) for name, _, caption in _COVERAGE]
    session_html, _ = session_section(plan, pngs)

    def figs(items, widths=None):
        return "".join(
            figure_html(png, name.replace("_", " "), caption, (widths or {}).get(name))
            for name, png, caption in items
        )

    sections = [("", _verdict_section(plan, findings)), ("Predicted precision", _designs_section(plan))]
    if sweep:
        sections.append(("Plan size", figs(sweep)))
    if session_html:
        sections.append(("Session", session_html))
    sections += [
        ("Coverage", figs(coverage, {"tool_positions_3d": 760})),
        ("Pose list", _poses_section(plan)),
        ("Candidate pool and certificate", _pool_section(plan)),
    ]
    setup = plan.setup
    measurer = "" if setup.measurer is None else f"; measurer {setup.measurer.name}"
    subtitle = (
        f"{plan.q_rad.shape[0]} poses, criterion {plan.criterion}; limb {setup.chain.name} "
        f"(joints {', '.join(setup.chain.joint_names)}){measurer}; setup {setup.path}"
    )
    return sections, pngs, subtitle
