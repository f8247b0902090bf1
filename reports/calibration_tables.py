"""The tables of the calibration report: joint offsets, base and tool frames, residuals, outlier poses.

Each reads a :class:`~optcal.results.calibration_result.CalibrationResult` and returns HTML
(display units: mm, degrees); the page around them is :mod:`optcal.reports.calibration_report`'s.
"""

from __future__ import annotations

import html

import numpy as np

from optcal.files.units import m_to_mm, rad_to_deg, transform_to_xyz_rpy
from optcal.identification.parameters import FRAME_COMPONENTS
from optcal.reports.html_page import decimals_for_std, html_table, plus_minus, signed
from optcal.results.calibration_result import CalibrationResult

__all__ = ["GIMBAL_DEG", "frames_tables", "offsets_table", "outliers_table", "residuals_table", "rms"]


def _e(text) -> str:
    return html.escape(str(text))


def rms(v: np.ndarray) -> float:
    """Root mean square of ``v``."""
    return float(np.sqrt(np.mean(np.square(v))))


# |pitch| within this of 90°: roll-pitch-yaw is near its singularity (roll and yaw move 1/cos(pitch) >= 11x
# a rotation's size), so the matrix is shown. 1° would miss the issue's own case (pitch -88.7°, roll/yaw ±2.5 rad).
GIMBAL_DEG = 5.0

_HOW = {
    "data": "data",
    "prior": "data + prior",
    "fixed": "fixed (prior std 0)",
    "convention": "not identifiable: held at 0 by convention",
}


def _unidentifiable_words(result: CalibrationResult) -> dict[str, str]:
    """Parameter name -> its sentence from the identifiability analysis."""
    out = {}
    for sentence in result.identifiability.unidentifiable:
        name = sentence.split(" ", 1)[0].rstrip(":")
        out[name] = sentence
    return out


def offsets_table(result: CalibrationResult) -> str:
    """The joint offsets dq [deg] ± 1σ and what determines each (the paper's Table II)."""
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    words = _unidentifiable_words(result)
    rows = []
    for i in reg.group_indices("offset"):
        p = reg[i]
        value = float(rad_to_deg(result.x[i]))
        std = float(rad_to_deg(result.std[i]))
        if by[i] in ("data", "prior") and np.isfinite(std):
            d = decimals_for_std(std)
            rows.append((p.joint, signed(value, d), f"{std:.{d}f}", _HOW[by[i]]))
        elif by[i] == "fixed":
            rows.append((p.joint, signed(value, 4), "0 (fixed)", _HOW["fixed"]))
        else:
            reason = _HOW.get(by[i], by[i])
            if p.name in words:
                reason += f" ({words[p.name].split('≡', 1)[-1].strip()})"
            rows.append((p.joint, "—", "—", reason))
    note = (
        '<p class="note">dq in t = q + dq (t the joint angle of the model, q the encoder reading), as '
        "<code>offsets.csv</code> gives it to a controller.</p>"
    )
    return html_table(("joint", "offset dq [deg]", "±1σ [deg]", "determined by"), rows, numeric=(1, 2)) + note


def frames_tables(result: CalibrationResult) -> str:
    """The calibrated base and tool frames: absolute, and the errors from the nominal ± 1σ."""
    reg = result.problem.parameters
    by = result.identifiability.determined_by
    rows_abs, rows_err = [], []
    near_gimbal = []  # (label, R): frames whose pitch is within GIMBAL_DEG of ±90°
    words = result.frame_names
    for prefix, group, session, T in result.frame_list():
        label = f"base {words.base_transform}" if group == "base" else f"tool {words.tool_transform}"
        label = f"{label} (session {session})" if session else label
        xyz, rpy = transform_to_xyz_rpy(T)
        rows_abs.append(
            (label, *(f"{v:+.4f}" for v in m_to_mm(xyz)), *(f"{v:+.5f}" for v in rad_to_deg(rpy)))
        )
        if abs(abs(float(rad_to_deg(rpy[1]))) - 90.0) <= GIMBAL_DEG:
            near_gimbal.append((label, T[:3, :3]))
        cells = []
        for c in FRAME_COMPONENTS:
            i = reg.index(f"{prefix}.{c}")
            value = float(result.x[i] * reg[i].to_display)
            std = float(result.std[i] * reg[i].to_display)
            if by[i] == "fixed":
                cells.append(f"{signed(value, 4)} (fixed)")
            elif np.isfinite(std):
                cells.append(plus_minus(value, std) + (" †" if by[i] == "prior" else ""))
            else:
                cells.append(f"— ({by[i]})")
        rows_err.append((label, *cells))
    absorbed = sorted({q for partners in result.identifiability.datum_of.values() for q in partners})
    note_abs = (
        f'<p class="note">Calibrated frames. Base: {html.escape(words.base_words)}; tool: '
        f"{html.escape(words.tool_words)}. rpy as in URDF: R = Rz(yaw)·Ry(pitch)·Rx(roll).</p>"
    )
    matrices = "".join(
        f"<h4>{_e(label)}: rotation matrix</h4>"
        + html_table(
            ("", "x", "y", "z"),
            [(a, *(f"{v:+.6f}" for v in row)) for a, row in zip("xyz", R, strict=True)],
            range(1, 4),
            classes="compact",
        )
        for label, R in near_gimbal
    )
    if near_gimbal:
        matrices = (
            f'<p class="note">Pitch within {GIMBAL_DEG:g}° of ±90° ({_e(", ".join(lb for lb, _ in near_gimbal))}): '
            "roll and yaw are then nearly one angle, so large rpy changes can be a small rotation. The "
            "rotation matrix below and the corrections φ in the next table are what the frame is.</p>"
            + matrices
        )
    note_err = (
        "<p class=\"note\">The frames' error E(ρ, φ) from the setup's nominal, right-multiplied, along the "
        "frame's own axes (ρ translation, φ rotation vector), ±1σ; these are the estimated parameters and "
        "their stds. † data + prior."
        + (
            f" {_e(', '.join(absorbed))} absorb the convention-held parameters: estimated relative to that datum."
            if absorbed
            else ""
        )
        + "</p>"
    )
    return (
        "<h3>Frames (Table I)</h3>"
        + html_table(
            ("frame", "x [mm]", "y [mm]", "z [mm]", "roll [deg]", "pitch [deg]", "yaw [deg]"),
            rows_abs,
            range(1, 7),
        )
        + note_abs
        + matrices
        + "<h3>Frame corrections from the nominal, ±1σ</h3>"
        + html_table(
            ("frame", "ρx [mm]", "ρy [mm]", "ρz [mm]", "φx [deg]", "φy [deg]", "φz [deg]"),
            rows_err,
            range(1, 7),
        )
        + note_err
    )


def residuals_table(result: CalibrationResult) -> str:
    """Residuals before and after against the noise model and the noise seen (per session too)."""
    noise = result.problem.noise
    rows = []
    for name, unit, b, a, seen, model in (
        (
            "position",
            "mm",
            result.before.position_mm,
            result.after.position_mm,
            result.noise_position_mm,
            m_to_mm(noise.sigma_position_m),
        ),
        (
            "orientation",
            "deg",
            result.before.orientation_deg,
            result.after.orientation_deg,
            result.noise_orientation_deg,
            rad_to_deg(noise.sigma_orientation_rad),
        ),
    ):
        if a is None or b is None:  # orientation not measured: neither before nor after
            rows.append((f"{name} [{unit}]: not measured", *("—" * 7), f"{model:.4g}"))
            continue
        stats = [f"{f(v):.4g}" for v in (b, a) for f in (np.mean, rms, np.max)]
        rows.append((f"{name} [{unit}]", *stats, f"{seen:.4g}", f"{model:.4g}"))
    header = (
        "per-pose norm",
        "before mean",
        "before rms",
        "before max",
        "after mean",
        "after rms",
        "after max",
        "noise seen σ",
        "noise model σ",
    )
    note = (
        f'<p class="note">chi²/dof = {result.chi2_per_dof:.4g} (≈ 1 when the noise model fits); stds from the '
        f"{_e(result.std_from)}. Noise σ per axis; noise seen = from the residuals, dof-corrected.</p>"
    )
    return html_table(header, rows, numeric=range(1, 9)) + note


def outliers_table(result: CalibrationResult) -> str:
    """The flagged poses, worst first, with the test that flagged them."""
    flagged, t = result.outlier_poses(), result.outliers
    if not flagged or t is None:  # no outlier test: none flagged
        return "<p>None flagged.</p>"
    rows = [
        (
            o.pose,
            f"{o.position_mm:.4g}",
            "—" if o.orientation_deg is None else f"{o.orientation_deg:.4g}",
            f"{o.statistic:.1f}",
            f"{o.p_value:.2e}",
        )
        for o in flagged
    ]
    note = (
        f'<p class="note">Studentised pose residual r_iᵀ(I − H_ii)⁻¹r_i, chi-square with {t.dof} dof under the '
        f"noise model; flagged at p &lt; {t.alpha:g}/{result.problem.n_poses} (Bonferroni). Loss: "
        f"{_e(result.loss)}.</p>"
    )
    return (
        html_table(
            ("pose", "position [mm]", "orientation [deg]", "statistic", "p-value"), rows, numeric=(1, 2, 3, 4)
        )
        + note
    )
