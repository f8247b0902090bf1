"""Solver ``two-step``: the paper's alternating algorithm (Khusainov et al., eq. 8-15), the baseline.

Each iteration:
- **Step 1** (eq. 8-13), offsets held: the base error (``p_base``, small
  rotation ``phi_base``) and ``u_tool = R_base p_tool`` from the linear
  least squares ``p_d - p_r = [I | [p_r x]^T | R_r] [p_base; phi_base; u_tool]``
  on positions, then the tool rotation from ``R_d = R_base R_r R_tool``
  (the least-squares mean of ``R_r^T R_base^T R_d``, projected onto SO(3));
- **Step 2** (eq. 14-15), base and tool held: ``delta_q`` from the
  linearised position residuals ``p_d - p_r = J delta_q``.
Repeated until every increment is below ``tol``.

Where it differs from ``lm``: it is unweighted, uses positions only for the
base and the offsets (orientations only for the tool rotation), and never
solves the joint problem, so its estimate is not the joint optimum (the
result reports the distance as ``final_step_over_std`` of the joint problem).
Each sub-step is full rank, so it happily "estimates" ``offset.q1`` and
``offset.q6`` although the data cannot: those values only echo the initial
base and tool. optcal reports them with ``determined_by: "initial guess"``,
``identifiable: false`` and no std.

The stds are the two-step estimator's own (``std_kind: "two_step_own"``): the
first-order covariance of its fixed point, the root of the estimating
equations of :mod:`.two_step_equations`, on optcal's datum, with the part its
nearly flat valley carries re-measured by a score-type interval
(:mod:`.two_step_valley`; where first order holds, the first order itself). Converged means a
fixed point that is not spurious: least squares on the alternation's own
objective (the position residuals) from the fixed point, the start and the
closed-form frames must not find it lower, and the joint problem's
Gauss-Newton step there must stay within ``SPURIOUS_STEP_OVER_STD`` of its own
std; otherwise the result says why and points to ``lm``. Without a fixed point
(``max_iterations`` hit) there are no stds (``std_kind: "none"``), never the
joint problem's Cramér-Rao ones in their place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.files.units import rad_to_deg
from optcal.identification.datum import to_datum
from optcal.identification.identifiability import Identifiability, analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fk, fk_jacobian
from optcal.kinematics.rigid_motion import (
    adjoint_inverse,
    exp_so3,
    inverse_transform,
    log_so3,
    project_so3,
    skew,
)
from optcal.option_words import option
from optcal.results.calibration_result import CalibrationResult
from optcal.results.fit_records import TwoStepChecks, TwoStepRecord
from optcal.solvers.covariance import finish_result
from optcal.solvers.two_step_checks import (
    FIRST_ORDER_STD_CHANGE,
    SPURIOUS_STEP_OVER_STD,
    joint_step_over_own_std,
    position_objective_check,
    spurious_fixed_point,
    std_change_per_sigma,
)
from optcal.solvers.two_step_equations import fixed_point_covariance
from optcal.solvers.two_step_valley import ValleyCovariance, valley_covariance

if TYPE_CHECKING:
    from optcal.identification.parameters import ParameterRegistry

__all__ = ["SPURIOUS_STEP_OVER_STD", "solve_two_step"]


def _step1(
    T_base_tool: np.ndarray, T_d: np.ndarray, use_orientation: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Base error (p, phi) and tool error (p, R) from eq. 9-13."""
    p_r, R_r = T_base_tool[:, :3, 3], T_base_tool[:, :3, :3]
    N = p_r.shape[0]
    A = np.zeros((N, 3, 9))
    A[:, :, :3] = np.eye(3)
    A[:, :, 3:6] = np.swapaxes(skew(p_r), 1, 2)
    A[:, :, 6:] = R_r
    dp = T_d[:, :3, 3] - p_r
    sol, *_ = np.linalg.lstsq(A.reshape(3 * N, 9), dp.reshape(3 * N), rcond=None)
    p_base, phi_base, u_tool = sol[:3], sol[3:6], sol[6:]
    R_base = exp_so3(phi_base)
    p_tool = R_base.T @ u_tool
    R_tool = np.eye(3)
    if use_orientation:
        R_tool = project_so3(np.mean(np.swapaxes(R_r, 1, 2) @ R_base.T @ T_d[:, :3, :3], axis=0))
    return p_base, phi_base, p_tool, R_tool


class _Round:
    """One Step 1 + Step 2 round of ``problem`` as a map of parameters and measurements."""

    def __init__(self, problem: IdentificationProblem) -> None:
        self.problem = problem
        reg = problem.parameters
        self.off_idx = reg.group_indices("offset")
        self.off_joint = np.array([problem.chain.joint_names.index(reg[i].joint) for i in self.off_idx])
        self.base_idx, self.tool_idx = reg.group_indices("base"), reg.group_indices("tool")

    def __call__(self, x: np.ndarray, T_exp: np.ndarray) -> np.ndarray:
        problem, chain = self.problem, self.problem.chain
        T_wb, T_ft = problem.frames(x)
        t = problem.q_rad.copy()
        t[:, self.off_joint] += x[self.off_idx]
        T_d = inverse_transform(T_wb) @ T_exp
        p_b, phi_b, p_t, R_t = _step1(fk(chain, t) @ T_ft, T_d, problem.use_orientation)
        E_b, E_t = np.eye(4), np.eye(4)
        E_b[:3, :3], E_b[:3, 3] = exp_so3(phi_b), p_b
        E_t[:3, :3], E_t[:3, 3] = R_t, p_t
        T_wb, T_ft = T_wb @ E_b, T_ft @ E_t
        # Step 2: positions in the updated base frame, offsets only
        T_d = inverse_transform(T_wb) @ T_exp
        T_bf, J_tip = fk_jacobian(chain, t)
        T_bt = T_bf @ T_ft
        J_pos = T_bt[:, :3, :3] @ (adjoint_inverse(T_ft) @ J_tip[:, :, self.off_joint])[:, :3, :]
        dp = T_d[:, :3, 3] - T_bt[:, :3, 3]
        delta, *_ = np.linalg.lstsq(J_pos.reshape(-1, len(self.off_joint)), dp.reshape(-1), rcond=None)
        out = np.zeros_like(x)
        out[self.off_idx] = x[self.off_idx] + delta
        for idx, T0, T in (
            (self.base_idx, problem.T_world_base0, T_wb),
            (self.tool_idx, problem.T_foot_tool0, T_ft),
        ):
            E = inverse_transform(T0) @ T
            out[idx] = np.concatenate([E[:3, 3], log_so3(E[:3, :3])])
        return out


def _iterate(
    round_fn: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    max_iterations: int,
    tol: float,
    accelerate: bool,
    memory: int = 6,
) -> tuple[np.ndarray, bool, float, int]:
    """Fixed-point iteration ``x <- round_fn(x)``, optionally Anderson-accelerated (type II).

    Returns ``(x, converged, largest increment, rounds)``. Anderson mixing
    only changes the path, not the fixed point; a non-finite mixed step
    falls back to the plain round and restarts the history.
    """
    G_hist: list[np.ndarray] = []
    F_hist: list[np.ndarray] = []
    largest = np.inf
    for k in range(1, max_iterations + 1):
        g = round_fn(x)
        f = g - x
        largest = float(np.abs(f).max())
        if largest < tol:
            return g, True, largest, k
        x = g
        if not accelerate:
            continue
        G_hist.append(g)
        F_hist.append(f)
        if len(F_hist) > memory + 1:
            G_hist.pop(0)
            F_hist.pop(0)
        if len(F_hist) >= 2:
            dF = np.diff(np.array(F_hist), axis=0).T
            dG = np.diff(np.array(G_hist), axis=0).T
            gamma, *_ = np.linalg.lstsq(dF, f, rcond=None)
            mixed = g - dG @ gamma
            if np.all(np.isfinite(mixed)):
                x = mixed
            else:
                G_hist, F_hist = [], []
    return x, False, largest, max_iterations


def _on_datum(
    problem: IdentificationProblem, ident: Identifiability, x: np.ndarray
) -> tuple[np.ndarray, Identifiability, np.ndarray, dict[str, float]]:
    """``(x on optcal's datum, the identifiability with echoed values as "initial guess", the
    parameters the two-step determines (n,) bool, the offsets as iterated [deg])``.

    Each sub-step "estimates" the offsets the data cannot determine: their values only echo
    the start. Kept for the record, then reported on optcal's datum like lm.
    """
    reg = problem.parameters
    echoed = {
        reg[i].joint: float(rad_to_deg(x[i]))
        for i, d in enumerate(ident.determined_by)
        if d == "convention" and reg[i].group == "offset"
    }
    x, not_folded = to_datum(problem, ident, x)
    # an orbit optcal cannot fold exactly, or one only a prior resolves (the two-step ignores
    # priors, so its value there is an echo of the start too): the raw values, without std
    echo = set(not_folded) | {
        reg[i].name
        for i, d in enumerate(ident.determined_by)
        if d == "prior" and reg[i].group == "offset" and not ident.identifiable[i]
    }
    ident_2s = ident
    if echo:
        by = tuple("initial guess" if reg[i].name in echo else d for i, d in enumerate(ident.determined_by))
        ident_2s = dataclasses.replace(ident, determined_by=by)
    own = ident.estimated & np.array([d != "initial guess" for d in ident_2s.determined_by])
    return x, ident_2s, own, echoed


def _own_covariance(
    problem: IdentificationProblem,
    ident: Identifiability,
    x: np.ndarray,
    own: np.ndarray,
    std_from: str,
    chi2_per_dof: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, ValleyCovariance]:
    """``(std, first-order std, covariance, first-order covariance, valley)`` of the two-step
    estimator itself at its fixed point ``x`` (NaN where it determines nothing, 0 where fixed)."""
    idx = np.flatnonzero(own)
    cov_first = fixed_point_covariance(problem, x, problem.measured_tool_poses[None], idx)[0]
    valley = valley_covariance(problem, x, idx, cov_first[np.ix_(idx, idx)])
    cov_2s = np.zeros_like(cov_first)
    cov_2s[np.ix_(idx, idx)] = valley.covariance
    if std_from == "residuals":
        cov_2s = cov_2s * chi2_per_dof
        cov_first = cov_first * chi2_per_dof
    std = np.where(own, np.sqrt(np.clip(np.diag(cov_2s), 0.0, None)), np.nan)
    std_first = np.where(own, np.sqrt(np.clip(np.diag(cov_first), 0.0, None)), np.nan)
    std[[i for i, d in enumerate(ident.determined_by) if d == "fixed"]] = 0.0
    cov = np.where(np.outer(own, own), cov_2s, np.nan)
    return std, std_first, cov, cov_first, valley


def _checks(
    reg: ParameterRegistry,
    joint: CalibrationResult,
    valley: ValleyCovariance,
    std_first: np.ndarray,
    idx: np.ndarray,
    z: float,
    change: float,
    spurious: str | None,
) -> TwoStepChecks:
    """What the stds are, the valley, the checks, the joint problem's stds (calibration.json's ``two_step``)."""
    return TwoStepChecks(
        valley_interval=(valley.interval[0], valley.interval[1]),
        valley_capped=valley.capped,
        valley_corrected=valley.corrected,
        first_order_std={reg[i].name: float(std_first[i] * reg[i].to_display) for i in idx},
        step_over_own_std=z,
        std_change_per_sigma=change,
        first_order_std_reliable=change <= FIRST_ORDER_STD_CHANGE,
        spurious_fixed_point=spurious is not None,
        joint_problem_std={
            reg[i].name: (None if not np.isfinite(joint.std[i]) else float(joint.std[i] * reg[i].to_display))
            for i in range(len(reg))
        },
    )


def solve_two_step(
    problem: IdentificationProblem,
    identifiability: Identifiability | None = None,
    x0: npt.ArrayLike | None = None,
    std_from: str = "model",
    max_iterations: int = 500,
    tol: float = 1e-12,
    start: str | None = None,
    accelerate: bool = True,
) -> CalibrationResult:
    """The paper's two-step algorithm, iterated to convergence (see the module docstring).

    Args:
        max_iterations: cap on Step 1 + Step 2 rounds; hitting it is reported as not converged.
        tol: convergence when every increment (m, rad) is below it.
        accelerate: Anderson acceleration of the round (same fixed point, far fewer
            rounds: plain alternation converges linearly at a rate set by the
            coupling of q5 and the tool, often thousands of rounds).
    """
    x0 = problem.zero() if x0 is None else np.asarray(x0, dtype=float)
    reg = problem.parameters
    if reg.group_indices("geom").size:
        raise ArgumentError(
            "problem",
            "has geometry parameters; the paper's two-step algorithm estimates offsets, base and tool only: "
            'solve it with solve_lm ([model] geometry = "lengths" or "full")',
        )
    ident = analyse_identifiability(problem, x0) if identifiability is None else identifiability
    T_exp = problem.measured_tool_poses
    one_round = _Round(problem)
    x, converged, largest, iteration = _iterate(
        lambda z: one_round(z, T_exp), x0.copy(), max_iterations, tol, accelerate
    )
    x, ident_2s, own, echoed = _on_datum(problem, ident, x)
    message = (
        f"increments below {tol:g} after {iteration} iterations"
        if converged
        else f"not converged: largest increment {largest:.3g} after {max_iterations} iterations; "
        f"no stds (there is no fixed point to linearise) — use {option('method', 'lm')}"
    )
    joint = finish_result(
        problem, ident_2s, x, x0, "two-step", 1 if converged else 0, message, n_evaluations=iteration,
        n_jacobians=iteration, iterations=iteration, std_from=std_from, start=start, converged=converged,
    )
    # the studentised outlier test assumes the weighted joint optimum, which two-step is not
    joint = dataclasses.replace(joint, outliers=None)
    if not converged:  # never the joint problem's (Cramér-Rao) stds in place of the estimator's own
        std = np.where([d == "fixed" for d in ident.determined_by], 0.0, np.nan)
        nan = np.full_like(joint.covariance, np.nan)
        record = TwoStepRecord(echoed)
        return dataclasses.replace(joint, std=std, covariance=nan, std_kind="none", two_step=record)
    idx = np.flatnonzero(own)
    std, std_first, cov, cov_first, valley = _own_covariance(problem, ident, x, own, std_from, joint.chi2_per_dof)
    z, name = joint_step_over_own_std(problem, ident, x, std, own)
    spurious = position_objective_check(problem, x, x0, own)
    if spurious is None and not len(problem.prior_index):  # priors pull lm, not two-step: no Hausman
        spurious = spurious_fixed_point(z, name)
    change = std_change_per_sigma(problem, x, cov_first, own)
    solver = joint.solver
    if spurious is not None:
        solver = dataclasses.replace(solver, converged=False, message=f"{message}, but {spurious}")
    # Report the two-step estimator's own precision where the data determine a parameter;
    # the joint problem's (Cramér-Rao) stds stay in the JSON for comparison.
    return dataclasses.replace(
        joint,
        std=std,
        covariance=cov,
        solver=solver,
        std_kind="two_step_own",
        two_step=TwoStepRecord(echoed, _checks(reg, joint, valley, std_first, idx, z, change, spurious)),
    )
