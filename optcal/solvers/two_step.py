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
``identifiable: false`` and no std. The stds of everything else come from
the covariance of the joint problem linearised at the two-step solution
(the same datum as ``lm``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..calibration_result import CalibrationResult
from ..datum import to_datum
from ..errors import SetupError
from ..forward_kinematics import fk, fk_jacobian
from ..identifiability import Identifiability, analyse_identifiability
from ..identification_problem import IdentificationProblem
from ..rigid_motion import adjoint_inverse, exp_so3, inverse_transform, log_so3, project_so3, skew
from ..units import rad_to_deg
from .covariance import finish_result

__all__ = ["solve_two_step"]


def _step1(T_base_tool, T_d, use_orientation: bool):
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

    def __init__(self, problem: IdentificationProblem):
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


def _estimator_covariance(one_round: _Round, x: np.ndarray, T_exp: np.ndarray) -> np.ndarray:
    """First-order covariance (n, n) of the two-step fixed point under the noise model.

    The fixed point satisfies ``x = G(x, y)``; so ``dx = (I - G_x)^+ G_y dy``
    with ``dy`` the measurement noise in sigma units (positions, then
    rotation vectors ``R_measured Exp(d)``). Both derivatives by finite
    differences (n + rows rounds); the pseudo-inverse leaves the null
    directions, which the data do not determine, out.
    """
    problem = one_round.problem
    n = x.size
    h = 1e-7
    G0 = one_round(x, T_exp)
    G_x = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        G_x[:, k] = (one_round(x + e, T_exp) - one_round(x - e, T_exp)) / (2 * h)
    rows = []
    sig_p, sig_o = problem.noise.sigma_position_m, problem.noise.sigma_orientation_rad
    for i in range(problem.n_poses):
        for axis in range(6 if problem.use_orientation else 3):
            T = T_exp.copy()
            if axis < 3:
                T[i, axis, 3] += h * sig_p
            else:
                w = np.zeros(3)
                w[axis - 3] = h * sig_o
                T[i, :3, :3] = T[i, :3, :3] @ exp_so3(w)
            rows.append((one_round(x, T) - G0) / h)
    G_y = np.array(rows).T
    D = np.linalg.pinv(np.eye(n) - G_x, rcond=1e-8) @ G_y
    return D @ D.T


def _iterate(round_fn, x: np.ndarray, max_iterations: int, tol: float, accelerate: bool, memory: int = 6):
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


def solve_two_step(
    problem: IdentificationProblem,
    identifiability: Identifiability | None = None,
    x0=None,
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
        raise SetupError(
            "the paper's two-step algorithm estimates offsets, base and tool only; use --method lm "
            'for [model] geometry = "lengths" or "full"'
        )
    ident = analyse_identifiability(problem, x0) if identifiability is None else identifiability
    T_exp = problem.T_world_tool_measured
    one_round = _Round(problem)
    x, converged, largest, iteration = _iterate(
        lambda z: one_round(z, T_exp), x0.copy(), max_iterations, tol, accelerate
    )
    cov_2s = _estimator_covariance(one_round, x, T_exp) if converged else None
    # Each sub-step "estimates" the offsets the data cannot determine: their values only echo
    # the start. Keep them for the record, then report on optcal's datum like lm.
    echoed = {
        reg[i].joint: float(rad_to_deg(x[i]))
        for i, d in enumerate(ident.determined_by)
        if d == "convention" and reg[i].group == "offset"
    }
    x_iterated = x
    x, not_folded = to_datum(problem, ident, x_iterated)
    ident_2s = ident
    if not_folded:  # an orbit optcal cannot fold exactly: report the raw values, without std
        by = tuple(
            "initial guess" if reg[i].name in not_folded else d for i, d in enumerate(ident.determined_by)
        )
        ident_2s = dataclasses.replace(ident, determined_by=by)
    if cov_2s is not None:
        # the datum map annihilates the unidentifiable directions: propagate through it
        h = 1e-7
        D = np.empty((x.size, x.size))
        for k in range(x.size):
            e = np.zeros(x.size)
            e[k] = h
            D[:, k] = (
                to_datum(problem, ident, x_iterated + e)[0] - to_datum(problem, ident, x_iterated - e)[0]
            ) / (2 * h)
        cov_2s = D @ cov_2s @ D.T
    message = (
        f"increments below {tol:g} after {iteration} iterations"
        if converged
        else f"not converged: largest increment {largest:.3g} after {max_iterations} iterations"
    )
    joint = finish_result(
        problem,
        ident_2s,
        x,
        x0,
        "two-step",
        1 if converged else 0,
        message,
        n_evaluations=iteration,
        n_jacobians=iteration,
        iterations=iteration,
        std_from=std_from,
        start=start,
        converged=converged,
    )
    # the studentised outlier test assumes the weighted joint optimum, which two-step is not
    joint = dataclasses.replace(joint, outliers=None)
    if cov_2s is None:
        return dataclasses.replace(joint, extra={"two_step": {"offsets_as_iterated_deg": echoed}})
    # Report the two-step estimator's own precision where the data determine a parameter;
    # the joint problem's (Cramér-Rao) stds stay in the JSON for comparison.
    if std_from == "residuals":
        cov_2s = cov_2s * joint.chi2_per_dof
    own = ident.estimated & np.array([d != "initial guess" for d in ident_2s.determined_by])
    std = np.where(own, np.sqrt(np.clip(np.diag(cov_2s), 0.0, None)), np.nan)
    std[[i for i, d in enumerate(ident.determined_by) if d == "fixed"]] = 0.0
    cov = np.where(np.outer(own, own), cov_2s, np.nan)
    return dataclasses.replace(
        joint,
        std=std,
        covariance=cov,
        extra={
            "two_step": {
                "std_is": "first-order covariance of the two-step estimator (its own precision), on optcal's datum",
                "offsets_as_iterated_deg": echoed,
                "note": "the two-step sub-steps also 'estimate' these offsets; the data cannot, the values "
                "only echo the initial base and tool; the result above folds them into the frames",
                "joint_problem_std": {
                    reg[i].name: (
                        None if not np.isfinite(joint.std[i]) else float(joint.std[i] * reg[i].to_display)
                    )
                    for i in range(len(reg))
                },
            }
        },
    )
