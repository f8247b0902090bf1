"""Human-readable summaries of results (the command line prints these).

The judgements in them (is the noise model consistent, ...) come from the
same rules as the reports' verdicts, in the same words (:func:`optcal.results.noise_check.noise_verdict`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optcal.files.units import m_to_mm, rad_to_deg, transform_to_xyz_rpy
from optcal.identification.parameters import FRAME_COMPONENTS
from optcal.option_words import option
from optcal.results.compliance_result import compliance_lines
from optcal.results.noise_check import NoiseVerdict
from optcal.results.residual_stats import ResidualStats

if TYPE_CHECKING:  # a type only: a score or a plan summarises no calibration (its module costs ~15 ms)
    from optcal.results.calibration_result import CalibrationResult

__all__ = [
    "calibration_summary",
    "comparison_summary",
    "holdout_summary",
    "plan_summary",
    "score_summary",
    "verdict_lines",
]


def _fmt_stats(stats: ResidualStats, which: str) -> str:
    v = stats.position_mm if which == "position" else stats.orientation_deg
    if v is None:
        return "        (not measured)        "
    return f"{v.mean():9.4f} {np.sqrt(np.mean(v**2)):9.4f} {v.max():9.4f}"


def _frame_lines(result: CalibrationResult, group: str, T: np.ndarray, prefix: str | None = None) -> list[str]:
    reg = result.problem.parameters
    prefix = group if prefix is None else prefix
    xyz, rpy = transform_to_xyz_rpy(T)
    std = []
    for c in FRAME_COMPONENTS:
        i = reg.index(f"{prefix}.{c}")
        s = result.std[i] * reg[i].to_display
        std.append("  —   " if not np.isfinite(s) else f"{s:.4g}")
    words = result.frame_names
    label = (
        f"{words.base_transform}: {words.base_words}" if group == "base" else f"{words.tool_transform}: {words.tool_words}"
    )
    if prefix != group:
        label = f"session {prefix.split('.', 1)[1]}, {label}"
    return [
        f"  {group} ({label}): xyz_mm = [{', '.join(f'{v:.4f}' for v in m_to_mm(xyz))}], "
        f"rpy_deg = [{', '.join(f'{v:.5f}' for v in rad_to_deg(rpy))}]",
        f"      ± x, y, z: {', '.join(std[:3])} mm   ± rx, ry, rz: {', '.join(std[3:])} deg",
    ]


def _above(result: CalibrationResult) -> bool:
    """Residuals above the noise model (the warning below then gives the robust-loss advice itself)."""
    return result.noise_check.verdict in ("above", "far above")


def verdict_lines(verdict: NoiseVerdict) -> list[str]:
    """The noise verdict as the command line prints it (nothing when it is ok): the same text as the
    reports' (:func:`optcal.results.noise_check.noise_verdict`)."""
    if verdict.level == "ok":
        return []
    word = "warning" if verdict.level == "warn" else "note"
    lines = [f"  {word}: {verdict.text}"]
    if verdict.actions:
        lines.append(f"    what to do: {'; '.join(verdict.actions)}")
    return lines


def _status_lines(result: CalibrationResult) -> list[str]:
    """How the solver ended, the data, the rank and the start; what the data cannot identify."""
    p = result.problem
    ident = result.identifiability
    s = result.solver
    status = "converged" if s.converged else "NOT CONVERGED"
    step = (
        f"final Gauss-Newton step {s.final_step_over_std:.1e} σ"
        if s.method == "lm"
        else f"the weighted optimum lies {s.final_step_over_std:.1e} σ from it: the {s.method} estimator is not it"
    )
    lines = [
        f"optcal calibrate ({s.method}): {status} — {s.message} ({s.n_evaluations} evaluations, {step})",
        f"{p.n_poses} poses, {'full pose' if p.use_orientation else 'position only'}; "
        f"rank {ident.rank} of {ident.n_parameters} parameters; start: {result.start}",
    ]
    if ident.unidentifiable:
        lines.append("Not identifiable from the data (resolved by the datum rule or a prior):")
        lines += [f"  {u}" for u in ident.unidentifiable]
    return lines


def _offset_lines(result: CalibrationResult, truth_offsets_rad) -> list[str]:
    """Each joint offset ± std and what determines it (with the truth beside it when known)."""
    p = result.problem
    ident = result.identifiability
    header = "Joint offsets dq (t = q + dq), deg" + (" (prismatic: mm):" if p.chain.prismatic.any() else ":")
    if truth_offsets_rad is not None:
        header += "                      true"
    lines = [header]
    for k, i in enumerate(p.parameters.group_indices("offset")):
        par = p.parameters[i]
        value = result.x[i] * par.to_display  # deg, or mm for a prismatic joint
        how = ident.determined_by[i]
        if np.isfinite(result.std[i]) and how != "fixed":
            text = f"{value:+9.4f} ± {result.std[i] * par.to_display:.4f}"
            note = "" if how == "data" else f"  ({how})"
        else:
            text = f"{value:+9.4f}         "
            note = "  (held at 0 by convention: not identifiable)" if how == "convention" else f"  ({how})"
        width = max(6, *(len(j) for j in p.chain.joint_names))
        row = f"  {par.joint:<{width}} {text}{note}"
        if truth_offsets_rad is not None:
            row = f"{row:<46} {truth_offsets_rad[k] * par.to_display:+9.4f}"
        lines.append(row)
    echoed = None if result.two_step is None else result.two_step.offsets_as_iterated_deg
    if echoed:
        lines.append(
            "  two-step's sub-steps also 'estimated' "
            + ", ".join(f"{j} = {v:+.4f}" for j, v in echoed.items())
            + " deg: the data cannot; those values only echo the start and are folded into the frames above"
        )
    return lines


def _residual_lines(result: CalibrationResult) -> list[str]:
    """Residuals per pose before and after, for all poses and per session."""
    p = result.problem
    lines = [
        "Residuals per pose            mean       rms       max",
        f"  position mm     before {_fmt_stats(result.before, 'position')}",
        f"                  after  {_fmt_stats(result.after, 'position')}",
        f"  orientation deg before {_fmt_stats(result.before, 'orientation')}",
        f"                  after  {_fmt_stats(result.after, 'orientation')}",
    ]
    for name, (before, after) in result.session_residuals().items():
        n = int(np.count_nonzero(p.session_index == p.session_names.index(name)))
        lines += [
            f"  session {name} ({n} poses)",
            f"    position mm     before {_fmt_stats(before, 'position')}",
            f"                    after  {_fmt_stats(after, 'position')}",
            f"    orientation deg before {_fmt_stats(before, 'orientation')}",
            f"                    after  {_fmt_stats(after, 'orientation')}",
        ]
    return lines


def _noise_lines(result: CalibrationResult) -> list[str]:
    """The noise seen against the model, chi²/dof, what the stds are."""
    from optcal.results.calibration_result import STD_KINDS  # lazily: see the imports

    noise = result.problem.noise
    ori = f", {result.noise_orientation_deg:.4g} deg" if result.noise_orientation_deg is not None else ""
    lines = [
        f"Noise from residuals: {result.noise_position_mm:.4g} mm{ori} "
        f"(model {m_to_mm(noise.sigma_position_m):.4g} mm, {rad_to_deg(noise.sigma_orientation_rad):.4g} deg); "
        f"chi2/dof = {result.chi2_per_dof:.3f}; stds from the {result.std_from}, "
        f"kind {result.std_kind}: {STD_KINDS[result.std_kind]}"
    ]
    from optcal.solvers.two_step_valley import valley_note  # lazily: it imports every solver (scipy.optimize)

    valley = valley_note(result.two_step)
    if valley:
        lines.append(f"  two-step stds: {valley}")
    estimated = result.noise_from_data
    if estimated is not None:
        ori = "" if estimated.orientation_deg is None else f", {estimated.orientation_deg:.4g} deg"
        lines.append(
            f"Noise from the data (robust, used for the weights, stds and outlier test): "
            f"{estimated.position_mm:.4g} mm{ori} (the setup's model: {estimated.setup_position_mm:.4g} mm, "
            f"{estimated.setup_orientation_deg:.4g} deg)"
        )
    return lines


def _outlier_lines(result: CalibrationResult) -> list[str]:
    flagged = result.outlier_poses()
    if not flagged:
        return []
    p = result.problem
    loss = "" if result.loss == "linear" else f" (robust loss {result.loss}: they carry little weight)"
    alpha = "?" if result.outliers is None else result.outliers.alpha  # flagged: there is an outlier test
    lines = [f"Outlier poses (studentised residual, p < {alpha}/{p.n_poses}){loss}:"]
    for o in flagged[:15]:
        ori = "" if o.orientation_deg is None else f", {o.orientation_deg:.4f} deg"
        lines.append(
            f"  pose {o.pose}: {o.position_mm:.3f} mm{ori}  (t = {o.statistic:.1f}, p = {o.p_value:.1e})"
        )
    if len(flagged) > 15:
        lines.append(f"  … and {len(flagged) - 15} more")
    if result.loss == "linear" and not _above(result):
        lines.append(f"  (rerun with {option('loss', 'huber')} to keep them from pulling the estimate)")
    return lines


def calibration_summary(result: CalibrationResult, truth_offsets_rad=None) -> str:
    """The calibration summary: convergence, identifiability, offsets ±, frames, residuals, the noise verdict."""
    lines = _status_lines(result) + _offset_lines(result, truth_offsets_rad) + compliance_lines(result)
    for prefix, group, _, T in result.frame_list():
        lines += _frame_lines(result, group, T, prefix)
    lines += _residual_lines(result) + _noise_lines(result) + _outlier_lines(result)
    lines += verdict_lines(result.noise_verdict)
    return "\n".join(lines)


def plan_summary(plan) -> str:
    """The plan summary: pool, certificate, predicted precision, baselines."""
    pool = plan.pool
    lines = [
        f"optcal plan: {plan.q_rad.shape[0]} poses, criterion {plan.criterion}",
        f"candidates: {pool.size}, feasible {pool.feasible} ({100 * pool.feasible_fraction:.1f} %); "
        f"reachability: {pool.reachability}; clearance {'checked' if pool.clearance_checked else 'NOT checked'};"
        f" information blocks: {pool.backend or 'numpy'} backend",
    ]
    for why, n in pool.failed.items():
        lines.append(f"  {n:7d} failed: {why}")
    b = plan.bound
    eff = plan.plan.d_efficiency
    lines.append(
        f"D-efficiency {100 * eff:.2f} % of the certified bound ({b.kind}; log det <= {b.logdet_upper:.3f})"
        if eff is not None
        else "D-efficiency: not available"
    )
    lines.append(f"{'predicted std':<14}" + "".join(f"{d.name:>16}" for d in [plan.plan, *plan.baselines]))
    designs = [plan.plan, *plan.baselines]
    lines.append(f"{'(poses)':<14}" + "".join(f"{d.n_poses:>16d}" for d in designs))
    lines.append(
        f"{'D-efficiency':<14}"
        + "".join(
            f"{'—' if d.d_efficiency is None else f'{100 * d.d_efficiency:.1f} %':>16}" for d in designs
        )
    )
    for name in plan.plan.predicted_std:
        unit = plan.setup.parameters[plan.setup.parameters.index(name)].unit
        cells = []
        for d in designs:
            v = d.predicted_std.get(name)
            cells.append(f"{'—' if v is None else f'{v:.4g} {unit}':>16}")
        lines.append(f"{name:<14}" + "".join(cells))
    t = plan.travel
    lines.append(
        f"measuring order: joint travel {np.rad2deg(t.measuring_order_rad):.0f} deg "
        f"(unordered {np.rad2deg(t.selection_order_rad):.0f} deg)"
    )
    lines.append("time: " + ", ".join(f"{k} {v:.2f} s" for k, v in plan.timings_s.items()))
    return "\n".join(lines)


def holdout_summary(holdout) -> str:
    """The held-out validation table (:class:`optcal.results.holdout.HoldoutValidation`): fit and prediction per level."""
    lines = [
        f"Held-out validation: {holdout.n_test} of {holdout.n_train + holdout.n_test} poses held out "
        f"(seed {holdout.seed})",
        f"  {'model':<8} {'estimated':>9} {'fit rms mm':>11} {'held-out rms mm':>16} {'held-out max mm':>16}"
        f" {'held-out rms deg':>17} {'converged':>10}",
    ]
    for row in holdout.levels:
        ho = row.held_out
        ori = "—" if ho.orientation_deg is None else f"{np.sqrt(np.mean(ho.orientation_deg**2)):.5f}"
        best = "  <- best" if row.level == holdout.best_level else ""
        lines.append(
            f"  {row.level:<8} {row.n_estimated:>4d}/{row.n_parameters:<4d} {np.sqrt(np.mean(row.fit.position_mm**2)):11.4f}"
            f" {np.sqrt(np.mean(ho.position_mm**2)):16.4f} {ho.position_mm.max():16.4f}"
            f" {ori:>17} {'yes' if row.converged else 'NO':>10}{best}"
        )
    if holdout.not_ranked:
        lines.append(f"  not ranked (not converged): {', '.join(holdout.not_ranked)}")
    lines.append(f"  held-out poses: {', '.join(holdout.test_labels)}")
    return "\n".join(lines)


def _efficiency_lines(score) -> list[str]:
    """The score summary's D-efficiency: against the bound, and an optimised plan when one was compared."""
    eff = score.efficiency
    if eff is None:
        return []
    vs_plan = eff.vs_optimised_plan
    plan = "" if vs_plan is None else f"{100 * vs_plan:.1f} % of an optimised plan of the same size, "
    lines = [f"D-efficiency {plan}{100 * eff.vs_bound:.1f} % of the certified bound "
             f"({score.in_shared_workspace} of the {score.n_poses} poses lie in the shared workspace)"]
    if not eff.compared_with_a_plan:
        lines.append(f"  (no plan of this size from the pool can beat the bound; "
                     f"{option('compare_plan', True)} also plans one to compare)")
    if eff.beats_the_bound:
        lines.append(
            "  (above 100 %: the bound covers designs drawn from the scored pool, and these poses are not "
            "all from it)"
        )
    return lines


def score_summary(score) -> str:
    """The score summary (:class:`optcal.planners.scoring.dataset_score.DatasetScore`): what the data determine, how well, what to add."""
    ident, crit = score.identifiability, score.criteria
    reg = score.information.problem.parameters
    lines = [
        f"optcal score: {score.n_poses} poses from {score.source} "
        f"({'measured' if score.measured else 'pose list'}; at {score.evaluated_at})",
        f"rank {ident.rank} of {ident.n_parameters}; condition number {crit.condition_number:.1f} "
        f"(scaled); O1 {crit.O1:.4g}, O3 {crit.O3:.4g}; log det {crit.log_det:.2f}",
    ]
    if score.calibration_note:
        lines.append(f"Measurements {score.calibration_note}")
    if ident.unidentifiable:
        lines.append("Not identifiable from these poses:")
        lines += [f"  {u}" for u in ident.unidentifiable]
    lines += _efficiency_lines(score)
    add = score.add
    lines.append("Predicted std (noise model and priors)" + ("                after adding" if add else ""))
    for name, v in score.predicted_std.items():
        if v is None:
            continue
        unit = reg[reg.index(name)].unit
        row = f"  {name:<14} {v:.4g} {unit}"
        if add:
            row = f"{row:<40} {add.predicted_std_after[name]:.4g} {unit}"
        lines.append(row)
    if score.add_note:
        lines.append(f"Poses to add: {score.add_note}")
    if score.efficiency_note:
        lines.append(f"Efficiency: {score.efficiency_note}")
    weak = score.weakest[0]
    lines.append(
        "Weakest direction (scaled singular value "
        f"{weak.singular_value_scaled:.3g}): "
        + ", ".join(f"{k} {v:+.2f}" for k, v in weak.components.items())
    )
    top = score.leverage[:3]
    lines.append(
        "Poses the precision leans on most: "
        + ", ".join(
            f"pose {e.pose} (" + ("indispensable" if e.indispensable else f"log det -{e.log_det_drop:.3f}") + ")"
            for e in top
        )
    )
    meas = score.measurements
    if meas is not None:
        ori = meas.noise_orientation_deg
        n = meas.noise
        lines.append(
            f"Noise from residuals: {meas.noise_position_mm:.4g} mm"
            + ("" if ori is None else f", {ori:.4g} deg")
            + f"; chi2/dof {n.chi2_per_dof:.3f} (p = {n.p_value:.3g}): noise model "
            + ("consistent" if n.consistent else f"NOT consistent with the residuals (residuals {n.verdict} it)")
        )
        lines += verdict_lines(meas.noise_verdict)
        if meas.outliers:
            lines.append("Outlier poses: " + ", ".join(o.pose for o in meas.outliers))
    mc = score.monte_carlo
    if mc is not None:
        ratios = mc.empirical_std / mc.predicted_std
        lines.append(
            f"Monte Carlo ({mc.n_runs} sessions): empirical / predicted std between "
            f"{min(ratios):.3f} and {max(ratios):.3f}"
        )
    return "\n".join(lines)


def comparison_summary(c) -> str:
    """The ``optcal compare`` summary: the two tests, then every parameter's difference ± its std."""

    def test_line(t, what: str) -> str:
        if not t.dof:
            return f"{what}: nothing the data determine in both"
        verdict = "same" if t.same else "DIFFERENT"
        return (
            f"{what}: {verdict} — chi2 = {t.chi2:.3f} on {t.dof} dof, p = {t.p_value:.3g} "
            f"(alpha {t.alpha:g}; {t.covariance} covariance)"
        )

    lines = [
        f"optcal compare: A = {c.labels[0]}, B = {c.labels[1]} ({c.robot['limb']} measured by {c.robot['measurer']})",
        test_line(c.robot_test, "Same robot, same calibration (offsets, geometry)"),
        test_line(c.frames_test, "Frames (base, tool; a re-mounted limb has a new base by design)"),
        "Parameter              B - A        ± combined     z      differs (Bonferroni)",
    ]
    for p in c.parameters:
        if p.tested:
            flag = "  DIFFERS" if p.differs else ""
            lines.append(f"  {p.name:<18} {p.difference:+12.5f} {p.unit:<3} ± {p.std_combined:<10.4g} {p.z:+7.2f}{flag}")
        else:
            lines.append(f"  {p.name:<18} {p.difference:+12.5f} {p.unit:<3} (not tested: {p.reason})")
    if c.only_in_a or c.only_in_b:
        lines.append(
            f"Frame parameters in one calibration only: A {', '.join(c.only_in_a) or '—'}; "
            f"B {', '.join(c.only_in_b) or '—'}"
        )
    differing = [p.name for p in c.differing()]
    lines.append("Parameters that differ: " + (", ".join(differing) if differing else "none"))
    if getattr(c, "independence", "checked") != "checked":
        lines.append("Independence of the two data sets: not checked (a file without its data's digests: recalibrate it)")
    return "\n".join(lines)
