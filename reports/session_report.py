"""The plan report's session section: the time line, each move's margin and clearance, the elbow, the start.

Reads a :class:`optcal.planners.session.runnable_session.RunnableSession`; draws two figures
(the time line of the session: the joints against time with the measurements
marked; each move's least measurer margin [deg] and least body clearance [mm]
against the setup's floors) and a table of the measurer's start configuration
and the foot pose to bolt at. Estimates nothing.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from optcal.files.units import m_to_mm, rad_to_deg
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session.runnable_session import ELBOW_ASSUMPTION
from optcal.reports.figure_layout import fit_grid
from optcal.reports.figure_style import AFTER, HIGHLIGHT, MUTED, TEXT_PT, new_figure, pose_ticks, style_axes
from optcal.reports.html_page import figure_html, figure_png

if TYPE_CHECKING:  # pragma: no cover
    from optcal.planners.plan.plan_result import SessionPlan

__all__ = ["session_figure_calls", "session_section"]


def _timeline(session):
    fig = new_figure(9.0, 4.2)
    axes = fig.subplots(2, 1, sharex=True)
    t_min = session.t_s / 60.0
    for ax, q, names, label in (
        (axes[0], session.waypoint_q_rad, session.limb_joint_names, "limb joints [deg]"),
        (axes[1], session.waypoint_q_measurer_rad, session.measurer_joint_names, "measurer joints [deg]"),
    ):
        for j, name in enumerate(names):
            ax.plot(t_min, rad_to_deg(q[:, j]), lw=1.0, label=name)
        at = session.waypoint_measure > 0  # one line per measurement, all in one collection
        ax.vlines(t_min[at], 0.0, 1.0, transform=ax.get_xaxis_transform(), colors=MUTED, lw=0.4, alpha=0.5)
        ax.set_ylabel(label)
        ax.legend(ncol=len(names), fontsize=TEXT_PT, loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False)
        style_axes(ax)
    axes[1].set_xlabel("time from the start [min] (thin lines: measurements)")
    fit_grid(fig)
    return fig


def _margins(session, margin_floor_deg: float, clearance_floor_mm: float):
    fig = new_figure(9.0, 3.6)
    axes = fig.subplots(2, 1, sharex=True)
    x = np.arange(session.move_time_s.size)
    axes[0].bar(x, rad_to_deg(session.move_min_margin_rad), color=AFTER)
    axes[0].axhline(margin_floor_deg, color=HIGHLIGHT, ls="--", lw=1)
    axes[0].set_ylabel("least measurer\nmargin [deg]")
    c = m_to_mm(np.where(np.isfinite(session.move_min_clearance_m), session.move_min_clearance_m, np.nan))
    axes[1].bar(x, c, color=AFTER)
    axes[1].axhline(clearance_floor_mm, color=HIGHLIGHT, ls="--", lw=1)
    axes[1].set_ylabel("least body\nclearance [mm]")
    labels = [f"{a}→{b}" for a, b in zip(session.move_from, session.move_to, strict=True)]
    for ax in axes:
        style_axes(ax)
    pose_ticks(axes[1], labels)  # every k-th move's label, at most 40, at TEXT_PT
    axes[1].set_xlabel("move (0 = home)")
    fit_grid(fig)
    return fig


def _floors(plan: SessionPlan) -> tuple[float, float]:
    """The setup's floors: the measurer's joint margin [deg] and the body clearance [mm]."""
    settings = plan_settings(plan.setup)
    return float(rad_to_deg(settings.measurer_margin_rad)), float(m_to_mm(settings.clearance_m))


def session_figure_calls(plan: SessionPlan) -> dict[str, Callable[[], bytes]]:
    """Figure name -> the call that draws it (PNG bytes) for :func:`session_section`; empty without a session."""
    s = plan.session
    if s is None:
        return {}
    return {
        "session_timeline": lambda: figure_png(_timeline(s)),
        "session_margins": lambda: figure_png(_margins(s, *_floors(plan))),
    }


def session_section(plan: SessionPlan, pngs: Mapping[str, bytes] | None = None) -> tuple[str, dict[str, bytes]]:
    """HTML of the session section and its PNGs (name -> bytes); empty without a session.

    ``pngs``: the values of :func:`session_figure_calls` where the caller drew them; None: drawn here.
    """
    s = plan.session
    if s is None:
        return "", {}
    floor_deg, floor_mm = _floors(plan)
    pngs = {name: call() for name, call in session_figure_calls(plan).items()} if pngs is None else dict(pngs)
    j = s.to_json()
    start = ", ".join(f"{k} = {v:.2f}" for k, v in j["measurer_start_deg"].items())
    home = ", ".join(f"{k} = {v:.2f}" for k, v in j["home_deg"].items())
    bolt = j["bolt_at"]
    loaded = s.n_measurements - s.n_poses
    speed_only = j["move_time_speed_only_s"]
    room = "—" if s.pose_elbow_room_rad is None else f"{np.min(rad_to_deg(s.pose_elbow_room_rad)):.0f} deg"
    kv = [
        (
            "total time",
            f"{j['total_time_s'] / 60:.1f} min ({j['move_time_s']:.0f} s moving"
            + ("" if speed_only is None else f", {speed_only:.0f} s at the speeds alone")
            + f"; {s.n_measurements} measurements"
            + (f", {loaded} of them loaded" if loaded else "")
            + f", {s.dwell_s:g} s each)",
        ),
        (
            "time law",
            f"{100 * s.speed_fraction:.0f} % of the joint speed limits, {100 * (s.acceleration_fraction or 0):.0f} % "
            "of the acceleration limits, all joints synchronised, at rest at every measurement",
        ),
        ("checked", f"every move at {j['resolution_deg']:g} deg; {int(s.move_n_via.sum())} via-pose(s)"),
        ("elbow", f"{ELBOW_ASSUMPTION}; band +/- {j['elbow_band_deg']:g} deg; least room at a pose {room}"),
        ("home (limb) [deg]", home),
        ("measurer start [deg]", start + " (set before bolting the flange to the foot)"),
        (
            "bolt at (tool pose) [mm, deg]",
            ", ".join(f"{k.upper()} {bolt[k]:.2f}" for k in ("x", "y", "z", "a", "b", "c")),
        ),
    ]
    selected, chained = s.d_efficiency_selected, s.d_efficiency_session
    if selected is not None and chained is not None:  # the chaining cost's two ends
        kv.append(
            (
                "chaining cost",
                f"{len(s.swaps)} pose(s) swapped: D-efficiency {100 * selected:.2f} % -> "
                f"{100 * chained:.2f} %",
            )
        )
    kv += [("warning", w) for w in s.warnings]
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in kv)
    text = f'<table class="kv"><tbody>{body}</tbody></table>'
    text += figure_html(
        pngs["session_timeline"],
        "session timeline",
        "The session's time line: every joint of the limb and of the measurer against time, at the check "
        "resolution; thin vertical lines mark the measurements.",
    )
    text += figure_html(
        pngs["session_margins"],
        "session margins",
        f"Each move's least measurer margin to its hard limits [deg] and least body clearance [mm]; dashed: the "
        f"setup's floors ({floor_deg:g} deg, {floor_mm:g} mm).",
    )
    return text, pngs
