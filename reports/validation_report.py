"""The validation report: a calibration's errors on independent poses, before and after, with ISO 9283.

It reads only the :class:`~optcal.results.validation.ValidationResult`: the
before/after table of the three predictions (the nominal robot re-registered,
the calibrated model as is, the calibrated robot re-registered) against the
noise floor, each pose's errors, the re-registered base's move, and with
repeated cycles the ISO 9283 pose figures (AP, RP per pose) and distance
figures (AD, RD) before and after calibration.
"""

from __future__ import annotations

import html

import numpy as np

from optcal.reports.html_page import (
    RenderedReport,
    cards_html,
    figure_html,
    figure_png,
    html_table,
    render_page,
)
from optcal.reports.pose_figures import pose_bars
from optcal.results.residual_stats import ResidualStats
from optcal.results.validation import ValidationResult, error_figures

__all__ = ["VALIDATION_FIGURES", "render_validation_report"]

VALIDATION_FIGURES = ("validation_position", "validation_orientation")
_WORDS = {
    "nominal_reregistered": "before: nominal, re-registered",
    "calibrated_as_is": "calibrated, as is",
    "calibrated_reregistered": "calibrated, re-registered",
}
_SHORT = {"nominal_reregistered": "before", "calibrated_as_is": "as is", "calibrated_reregistered": "re-registered"}


def _cell(v) -> str:
    return "—" if v is None else f"{v:.4g}"


def _table(result: ValidationResult) -> str:
    header = ["prediction", *(f"position {k} [mm]" for k in ("mean", "rms", "max", "p95"))]
    header += [f"orientation {k} [deg]" for k in ("mean", "rms", "max", "p95")]
    rows = []
    for name, words in _WORDS.items():
        errors = result.case(name).errors
        pos, ori = error_figures(errors.position_mm) or {}, error_figures(errors.orientation_deg) or {}
        rows.append(
            [
                words,
                *(_cell(pos.get(k)) for k in ("mean", "rms", "max", "p95")),
                *(_cell(ori.get(k)) for k in ("mean", "rms", "max", "p95")),
            ]
        )
    rows.append(["noise floor (σ·√3)", "", _cell(result.noise_floor_mm), "", "", "", _cell(result.noise_floor_deg), "", ""])
    return html_table(header, rows, numeric=range(1, 9), classes="compact")


def _summary(result: ValidationResult) -> str:
    rms = {n: float(np.sqrt(np.mean(result.case(n).errors.position_mm ** 2))) for n in _WORDS}
    cards = [
        ("before (nominal) rms", f"{rms['nominal_reregistered']:.3g} mm"),
        ("calibrated, as is rms", f"{rms['calibrated_as_is']:.3g} mm"),
        ("calibrated, re-registered rms", f"{rms['calibrated_reregistered']:.3g} mm"),
        ("noise floor", f"{result.noise_floor_mm:.3g} mm"),
    ]
    ratio = rms["calibrated_reregistered"] / result.noise_floor_mm
    words = (
        f"On {len(result.labels)} poses it has not seen, the calibrated robot with its frames re-registered "
        f"is at {ratio:.2g} × the noise floor (rms); the nominal robot, re-registered the same way, at "
        f"{rms['nominal_reregistered'] / result.noise_floor_mm:.2g} ×. The as-is model also carries any move of "
        "the base or tool since the calibration."
    )
    rr = result.case("calibrated_reregistered")
    std = rr.frame_std
    if (
        rr.frames_determined(result.sigma_position_mm, result.sigma_orientation_deg) is False
        and std is not None
    ):
        words += (
            f" These poses determine base and tool poorly (std up to {std[0]:.3g} mm, {std[1]:.3g}°): "
            "re-registered on them, the frames absorb much of any model's error, so both re-registered rows are "
            "optimistic; re-register on poses spread in position and orientation, or read the 'as is' row."
        )
    shifts = "".join(
        f"<li>re-registered {html.escape(p)}: {mm:.3g} mm, {deg:.3g}° from the calibration's</li>"
        for p, mm, deg in result.case("calibrated_reregistered").shift
    )
    return cards_html(cards) + f"<p>{html.escape(words)}</p>" + (f"<ul>{shifts}</ul>" if shifts else "") + _table(result)


def _orientation(errors: ResidualStats) -> np.ndarray:
    """The orientation errors (the data have orientation where the report shows them)."""
    return (
        errors.orientation_deg
        if errors.orientation_deg is not None
        else np.full(errors.position_mm.shape, np.nan)
    )


def _iso_section(result: ValidationResult) -> str:
    before, after = result.case("nominal_reregistered").iso, result.case("calibrated_reregistered").iso
    if before is None or after is None:  # both, or neither: the data's cycles
        return ""
    rows = []
    for b, a in zip(before.poses, after.poses, strict=True):
        rp_abc = "—" if a.RP_abc_deg is None else " / ".join(f"±{v:.3g}" for v in a.RP_abc_deg)
        rows.append([a.label, a.n_cycles, f"{b.AP_mm:.4g}", f"{a.AP_mm:.4g}", " / ".join(f"{v:+.3g}" for v in a.AP_xyz_mm), f"{a.RP_mm:.4g}", rp_abc])
    poses = html_table(
        ["pose", "cycles", "AP before [mm]", "AP after [mm]", "AP x / y / z after [mm]", "RP [mm]", "RP a / b / c [deg]"],
        rows,
        numeric=range(1, 7),
        classes="compact",
    )
    dist = html_table(
        ["poses", "cycles", "D commanded [mm]", "AD before [mm]", "AD after [mm]", "RD [mm]"],
        [
            [f"{a.pose_a}–{a.pose_b}", a.n_cycles, f"{a.D_commanded_mm:.5g}", f"{b.AD_mm:+.3g}", f"{a.AD_mm:+.3g}", f"±{a.RD_mm:.3g}"]
            for b, a in zip(before.distances, after.distances, strict=True)
        ],
        numeric=range(1, 6),
        classes="compact",
    )
    note = (
        "AP: distance from the barycentre of the attained positions to the commanded one (the model's prediction "
        "at the commanded joints: nominal before, calibrated after, each re-registered); RP = l̄ + 3 S_l; AD, RD "
        "between two poses. RP and RD are the robot's: the same before and after."
    )
    return f'<p class="note">{html.escape(note)}</p>{poses}<div class="scroll">{dist}</div>'


def render_validation_report(result: ValidationResult) -> RenderedReport:
    """The validation report, rendered in memory (``report.html`` and ``figures/*.png``)."""
    figures = {}
    panels = {f"{_SHORT[n]} [mm]": result.case(n).errors.position_mm for n in _WORDS}
    figures["validation_position"] = figure_png(pose_bars(result.labels, panels, title="Position error per pose"))
    sections = [("Before and after", _summary(result))]
    fragments = [
        figure_html(
            figures["validation_position"], "position error per pose, three predictions",
            "Position error |p_model − p_measured| of each validation pose: the nominal robot re-registered "
            "(before), the calibrated model as is, the calibrated robot re-registered.",
        )
    ]  # fmt: skip
    if result.noise_floor_deg is not None:
        panels = {f"{_SHORT[n]} [deg]": _orientation(result.case(n).errors) for n in _WORDS}
        figures["validation_orientation"] = figure_png(pose_bars(result.labels, panels, title="Orientation error per pose"))
        fragments.append(
            figure_html(figures["validation_orientation"], "orientation error per pose", "Angle of R_measuredᵀ R_model per pose.")
        )
    sections.append(("Per pose", "".join(fragments)))
    if result.case("calibrated_reregistered").iso is not None:
        sections.append(("ISO 9283 pose and distance characteristics", _iso_section(result)))
    page = render_page(
        "Validation on independent poses",
        sections,
        subtitle=f"{result.source}: {len(result.labels)} poses; calibration {result.calibration}",
        footer="optcal validate (validation.json, schema optcal.validation/1)",
    )
    return RenderedReport(page, figures)
