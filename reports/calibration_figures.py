"""Figures of a calibration result: residuals against the noise model, correlations, coverage (the offsets:
:mod:`optcal.reports.offset_figure`).

Each reads a :class:`optcal.results.calibration_result.CalibrationResult` and draws it
(through the generic figures of :mod:`optcal.reports.pose_figures` where they share a
layout); none estimates anything. Units: positions in mm, angles in degrees
(converted from the SI result through the parameter registry's display factors).

The noise model's expected level of a per-pose residual norm: with
independent Gaussian noise of sigma per axis (3 axes), ``|e| / sigma`` is
chi-distributed with 3 degrees of freedom; its mean ``2 sqrt(2/pi) = 1.596``
is drawn as a dashed line and its 5-95 % range as a band.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator
from scipy.special import gammaincinv, gammaln

from optcal.files.units import m_to_mm, rad_to_deg
from optcal.reports.figure_layout import fit_grid, text_size_pt
from optcal.reports.figure_style import (
    AFTER,
    BEFORE,
    INK,
    NOISE,
    OUTLIER,
    TEXT_PT,
    TITLE_PT,
    new_figure,
    pose_ticks,
    style_axes,
)
from optcal.reports.pose_figures import joint_strip_values, joint_strips
from optcal.reports.positions_figure import positions_3d, spread_picks
from optcal.reports.robot_sticks import chain_sticks_mm
from optcal.results.calibration_result import CalibrationResult

__all__ = [
    "correlation_heatmap",
    "joint_coverage",
    "limb_sticks_mm",
    "pose_residual_bars",
    "residual_histograms",
    "tool_positions_3d",
]

# E|e| / sigma for 3 Gaussian axes and its 5-95 % range: the chi distribution's mean and quantiles
# with 3 degrees of freedom, in scipy.stats.chi's own closed forms (its import alone costs 0.4 s)
_NOISE_MEAN = float(np.sqrt(2) * np.exp(gammaln(2.0) - gammaln(1.5)))
_NOISE_BAND = (float(np.sqrt(2 * gammaincinv(1.5, 0.05))), float(np.sqrt(2 * gammaincinv(1.5, 0.95))))


def _channels(result: CalibrationResult):
    """``(name, unit, before, after, sigma)`` per measured channel (position, then orientation)."""
    noise = result.problem.noise
    out = [
        (
            "position",
            "mm",
            result.before.position_mm,
            result.after.position_mm,
            float(m_to_mm(noise.sigma_position_m)),
        )
    ]
    before_deg, after_deg = result.before.orientation_deg, result.after.orientation_deg
    if before_deg is not None and after_deg is not None:
        out.append(
            (
                "orientation",
                "deg",
                before_deg,
                after_deg,
                float(rad_to_deg(noise.sigma_orientation_rad)),
            )
        )
    return out


def _mark_noise(ax, sigma: float, unit: str, vertical: bool) -> None:
    lo, hi = (b * sigma for b in _NOISE_BAND)
    mean = _NOISE_MEAN * sigma
    label = f"noise model: mean {mean:.3g} {unit} (σ = {sigma:.3g} {unit}/axis), 5–95 % band"
    if vertical:  # the histograms, side by side: each legend in half the page's width
        label = label.replace(" (σ", "\n(σ")
        ax.axvspan(lo, hi, color=NOISE, alpha=0.10, linewidth=0, zorder=0)
        ax.axvline(mean, color=NOISE, linestyle="--", linewidth=1.3, label=label)
    else:
        ax.axhspan(lo, hi, color=NOISE, alpha=0.10, linewidth=0, zorder=0)
        ax.axhline(mean, color=NOISE, linestyle="--", linewidth=1.3, label=label)


def residual_histograms(result: CalibrationResult) -> Figure:
    """Histograms of per-pose residual norms before and after calibration (log x).

    One panel for position [mm] and, when orientation was measured, one for
    orientation [deg]; the noise model's expected level is marked.
    """
    channels = _channels(result)
    fig = new_figure(9.0, 3.4)
    axes = fig.subplots(1, len(channels), squeeze=False)[0]
    for ax, (name, unit, before, after, sigma) in zip(axes, channels, strict=True):
        values = np.concatenate([before, after, [sigma * _NOISE_BAND[0], sigma * _NOISE_BAND[1]]])
        positive = values[values > 0]
        lo = positive.min() / 1.5 if positive.size else 1e-6
        hi = max(positive.max() * 1.5 if positive.size else 1.0, lo * 10)
        bins = np.geomspace(lo, hi, 41)
        # each histogram one filled outline (stepfilled), not a patch per bin: the same area, a tenth of the artists
        ax.hist(
            np.clip(before, lo, hi), bins=bins, histtype="stepfilled", color=BEFORE,
            label=f"before (rms {_rms(before):.3g} {unit})",
        )
        ax.hist(
            np.clip(after, lo, hi),
            bins=bins,
            histtype="stepfilled",
            color=AFTER,
            alpha=0.85,
            label=f"after (rms {_rms(after):.3g} {unit})",
        )
        _mark_noise(ax, sigma, unit, vertical=True)
        ax.set_xscale("log")
        # 0.1, 1, 10 (the sweep's style), not 10^-1, 10^0, 10^1 typeset as math (its parser: 3 % of the demo's figures)
        ax.xaxis.set_major_formatter(FuncFormatter(_plain_number))
        ax.set_xlabel(f"per-pose {name} residual norm [{unit}]", fontsize=9)
        ax.set_ylabel("poses", fontsize=9)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_title(f"{name.capitalize()} residuals, {len(after)} poses", fontsize=TITLE_PT, color=INK, y=1.0)
        style_axes(ax)
        ax.legend(fontsize=TEXT_PT, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fit_grid(fig)  # the legends go just under the x labels
    return fig


def _plain_number(v: float, _pos=None) -> str:
    return f"{v:g}"


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def correlation_heatmap(result: CalibrationResult) -> Figure:
    """Correlation matrix of the estimated parameters (diverging colormap, -1 to 1).

    Off-diagonal cells with ``|r| >= 0.5`` carry their value (2 decimals, 1 in smaller cells, none
    where 9 pt text would not fit: then the colour alone); ``|r| > 0.95`` in bold.
    """
    names, R = result.correlation()
    n = len(names)
    size = min(8.0, max(4.0, 0.36 * n + 2.2))  # at most the page's width (9 in with the colour bar)
    cell_in = (size - 2.2) / max(n, 1)
    decimals = 2 if cell_in >= 0.34 else 1 if cell_in >= 0.24 else None  # 9 pt numbers that fit their cell
    fig = new_figure(size + 1.0, size)
    ax = fig.add_subplot()
    if n == 0:
        ax.text(
            0.5, 0.5, "no estimated parameter with a std", ha="center", va="center", transform=ax.transAxes
        )
        ax.set_axis_off()
        fit_grid(fig)
        return fig
    image = ax.imshow(np.nan_to_num(R), cmap="RdBu_r", vmin=-1.0, vmax=1.0, interpolation="nearest")
    ax.set_xticks(range(n), names, rotation=90, fontsize=TEXT_PT)
    ax.set_yticks(range(n), names, fontsize=TEXT_PT)
    for a in range(n):
        for b in range(n):
            r = R[a, b]
            if decimals is not None and a != b and np.isfinite(r) and abs(r) >= 0.5:
                ax.text(
                    b,
                    a,
                    f"{r:.{decimals}f}",
                    ha="center",
                    va="center",
                    fontsize=TEXT_PT,
                    color="white" if abs(r) > 0.7 else INK,
                    fontweight="bold" if abs(r) > 0.95 else "normal",
                )
    ax.set_title("Correlation of the estimated parameters", fontsize=TITLE_PT, color=INK, y=1.0)
    _colour_bar_right(fig, ax, image, "correlation")
    return fig


def _colour_bar_right(fig, ax, image, label: str) -> None:
    """The grid laid out with room on the right for a colour bar, the bar beside the image (80 % of its height)."""
    bar_pt, pad_pt = 14.0, 10.0
    ticks = max(text_size_pt(s, TEXT_PT)[0] for s in ("−1.00", "0.75"))
    room = bar_pt + pad_pt + 7.0 + ticks + 4.0 + text_size_pt(label, TEXT_PT)[1]
    fit_grid(fig, [ax], reserve_pt=(0.0, room, 0.0, 0.0))
    ax.apply_aspect()
    pos = ax.get_position(original=False)
    W, _ = (v * 72.0 for v in fig.get_size_inches())
    cax = fig.add_axes((pos.x1 + pad_pt / W, pos.y0 + 0.1 * pos.height, bar_pt / W, 0.8 * pos.height))
    cbar = fig.colorbar(image, cax=cax)
    cbar.ax.tick_params(labelsize=TEXT_PT)
    cbar.set_label(label, fontsize=TEXT_PT)


def pose_residual_bars(result: CalibrationResult) -> Figure:
    """Per-pose residual norms after calibration; outlier poses in another colour and labelled."""
    channels = _channels(result)
    labels = result.problem.pose_labels
    flagged = (
        np.zeros(len(labels), bool) if result.outliers is None else np.asarray(result.outliers.flagged, bool)
    )
    colors = np.where(flagged, OUTLIER, AFTER)
    fig = new_figure(9.0, 2.3 * len(channels) + 0.6)
    axes = fig.subplots(len(channels), 1, squeeze=False, sharex=True)[:, 0]
    x = np.arange(len(labels))
    for ax, (name, unit, _, after, sigma) in zip(axes, channels, strict=True):
        ax.bar(x, after, width=0.8, color=colors)
        _mark_noise(ax, sigma, unit, vertical=False)
        for i in np.flatnonzero(flagged):
            ax.annotate(
                f"pose {labels[i]}",
                (i, after[i]),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                fontsize=TEXT_PT,
                color=OUTLIER,
            )
        ax.set_ylabel(f"{name} [{unit}]", fontsize=9)
        ax.set_ylim(0, max(float(after.max(initial=0.0)), _NOISE_BAND[1] * sigma) * 1.18)
        style_axes(ax)
        ax.grid(False, axis="x")
    handles = [Patch(color=AFTER, label="pose")]
    if flagged.any():
        handles.append(Patch(color=OUTLIER, label=f"outlier pose ({int(flagged.sum())})"))
    for ax in axes:
        ax.legend(
            handles=[*handles, *ax.get_legend_handles_labels()[0]],
            fontsize=TEXT_PT,
            frameon=False,
            loc="lower left",
            bbox_to_anchor=(0.0, 1.0),
            ncols=3,
        )
    fig.suptitle("Residual per pose after calibration", fontsize=TITLE_PT, color=INK)
    pose_ticks(axes[-1], labels)
    axes[-1].set_xlabel("pose", fontsize=9)
    fit_grid(fig)
    return fig


def joint_coverage(result: CalibrationResult) -> Figure:
    """One strip per joint: the measured encoder readings [deg] against the joint limits."""
    chain = result.problem.chain
    q, lower, upper, names = joint_strip_values(
        result.problem.q_rad, chain.lower_rad, chain.upper_rad, chain.joint_names, chain.prismatic
    )
    return joint_strips(
        q, lower, upper, names,
        title=f"Joint coverage: {q.shape[0]} poses (encoder readings) against the joint limits",
    )


def limb_sticks_mm(result: CalibrationResult, poses) -> list[np.ndarray]:
    """The calibrated limb as stick figures at ``poses`` (indices): (n_joints + 2, 3) polylines [mm].

    Each runs from the limb's base through its joint frames' origins (at t = q + dq)
    to the tool, in the iiwa base frame (:func:`optcal.reports.robot_sticks.chain_sticks_mm`).
    """
    problem = result.problem
    idx = np.asarray(list(poses), dtype=int)
    if idx.size == 0:
        return []
    T_wb, T_ft = result.frames()
    return chain_sticks_mm(problem.chain_at(result.x), problem.joint_angles(result.x)[idx], T_wb, T_ft)


def tool_positions_3d(result: CalibrationResult, stick_poses=None) -> Figure:
    """Measured tool positions in the iiwa base frame [mm], coloured by the residual after.

    Args:
        stick_poses: indices of the poses at which the calibrated limb is drawn as a
            stick figure (base, joint origins, tool); None: the first pose and the two
            farthest from it and each other; ``()`` draws none.
    """
    T = result.problem.measured_tool_poses
    resid = result.after.position_mm
    flagged = (
        np.zeros(len(resid), bool) if result.outliers is None else np.asarray(result.outliers.flagged, bool)
    )
    p_mm = m_to_mm(T[:, :3, 3])
    if stick_poses is None:
        stick_poses = spread_picks(p_mm, min(2, len(p_mm)), np.zeros(0, int))
    sticks = limb_sticks_mm(result, stick_poses)
    words = ", ".join(str(result.problem.pose_labels[i]) for i in stick_poses)
    return positions_3d(
        p_mm,
        resid,
        value_label="position residual after [mm]",
        highlight=flagged,
        labels=result.problem.pose_labels,
        highlight_label="outlier poses",
        title="Measured tool positions, iiwa base frame",
        vmin=0.0,
        sticks={f"limb at pose {words}": sticks} if sticks else None,
        landmarks={"iiwa base": np.zeros(3)},
    )
