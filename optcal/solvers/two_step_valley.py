"""The two-step's own covariance along its valley: a score-type interval, not the plug-in one.

Where the two-step's objective has a nearly flat valley (on the paper's
corner recipe q5 moves with the tool's x and ry at correlation 1.000, the
smallest singular value of ``psi_x`` 1e-6 of the largest) its first-order
covariance (:mod:`.two_step_equations`) changes along the valley within one
std: an estimate the noise pushed along the valley lands where the two-step
is up to 2× more (or less) precise than at the truth, and its plug-in std is
off by as much. Over 1941 random placements of that recipe rms(error /
first-order std) is 1.19 for q5, tool.x and tool.ry and 1.16 for tool.rz. A
second-order (Taylor) correction predicts 1.03 at the truth, far short (the
series converges slowly near the valley's end), and a parametric bootstrap-t
at the estimate reaches only 1.05: both are local to the estimate.

What works is the old fix for Wald intervals (Wilson's score interval): judge
a hypothesised truth by the std *it* implies. Along the valley:

1. ``v``: the principal axis of the first-order correlation at the estimate,
   as a 1-sigma move in parameters; the valley coordinate is read on the
   parameter ``j`` it moves most in its own stds (``|v_j| / s_j`` about 1);
2. the valley's actual (curved) path ``x(t)``: the fixed points of the
   model's poses at the estimate perturbed by ``t w``, ``w = D^+ v`` the noise
   that moves the estimate by ``v`` to first order;
3. on each side the hypothesised truth ``x(±t)`` one of its own stds away:
   ``|x_j(t) - x_hat_j| = s_j(x(t))``, its first-order std from its own
   predicted poses; ``t+`` and ``t-`` (1 where first order holds);
4. each parameter through that path: the chord slope
   ``beta = (x(t+) - x(-t-)) / (t+ + t-)`` and the interval's larger side
   ``tau = max(t+, t-)`` replace the tangent ``v`` and the unit std::

       C_valley = C - v v^T + tau^2 beta beta^T

``C - v v^T`` is the part of ``C`` the valley does not carry (positive
semidefinite: ``v = C b`` with ``b^T C b = 1``), so ``C_valley`` is a
covariance. Where first order holds the interval is 1 on both sides to a few
% and the first order is kept (:data:`FIRST_ORDER_BAND`). Over the 1941
placements every one of the 16 parameters has rms(error / std) within
0.975-1.017 and 95 % coverage within 0.941-0.957 (``benchmarks/two_step_honesty.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.identification.identification_problem import IdentificationProblem
from optcal.results.fit_records import TwoStepRecord
from optcal.solvers.two_step_equations import fixed_point_sensitivity, solve_fixed_points

__all__ = ["FIRST_ORDER_BAND", "VALLEY_T_MAX", "ValleyCovariance", "valley_covariance", "valley_note"]

# The interval search stops this far along the valley (in first-order stds): a larger side is capped
VALLEY_T_MAX = 6.0
# An interval within this of one first-order std on both sides: first order holds and is kept. The
# band is the interval's own scatter where first order is honest (24 random poses: median 0.037 off
# 1, 90 % within 0.056; from the std at the estimate, its residuals, to a truth's, its predicted poses)
FIRST_ORDER_BAND = 0.05
_ITERATIONS = 8


@dataclass(frozen=True)
class ValleyCovariance:
    """The two-step's own covariance with its valley re-measured (module docstring).

    Attributes:
        covariance: (k, k) over the unknowns [SI], ``C - v v^T + tau^2 beta beta^T``.
        interval: ``(t-, t+)``: the valley's 1-sigma score interval in first-order
            stds (1, 1 where first order holds).
        capped: a side reached :data:`VALLEY_T_MAX` (or its path had no fixed point
            further): the interval is at least that wide there.
        corrected: False where the interval is within :data:`FIRST_ORDER_BAND` of 1 on both
            sides (``covariance`` is then the first order itself).
    """

    covariance: np.ndarray
    interval: tuple[float, float]
    capped: bool
    corrected: bool


def valley_covariance(
    problem: IdentificationProblem, x: npt.ArrayLike, unknowns: np.ndarray, covariance: np.ndarray
) -> ValleyCovariance:
    """The valley-corrected covariance at the two-step estimate ``x`` (n,) [SI].

    ``unknowns``: the parameters the fixed point solves for; ``covariance``
    (k, k): their first-order covariance at ``x`` (as reported).
    """
    x = np.asarray(x, dtype=float)
    unknowns = np.asarray(unknowns, dtype=int)
    C = np.asarray(covariance, dtype=float)
    s = np.sqrt(np.clip(np.diag(C), 0.0, None))
    if not s.size or np.any(s <= 0) or not np.all(np.isfinite(C)):  # nothing to re-measure
        return ValleyCovariance(C.copy(), (1.0, 1.0), False, False)
    lam, V = np.linalg.eigh(C / np.outer(s, s))
    v = V[:, -1] * s * np.sqrt(lam[-1])  # the valley: a 1-sigma move along the principal axis
    j = int(np.argmax(np.abs(v) / s))  # the parameter the valley moves most, in its own stds
    T_model = problem.predict(x)
    D = fixed_point_sensitivity(problem, x, T_model[None], unknowns)[0]
    w = np.linalg.lstsq(D, v, rcond=None)[0]  # the noise that moves the estimate by v (first order)

    def path(t: np.ndarray, X0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path points ``x(t)`` (m, n) solved from ``X0``, their valley coordinate, its std, finite mask."""
        y = (t[:, None] * w[None]).reshape(t.size, problem.n_poses, -1)
        T = problem.noise.perturb(np.broadcast_to(T_model, (t.size,) + T_model.shape), y)
        X, ok = X0.copy(), np.zeros(t.size, dtype=bool)
        for k in range(t.size):  # one side at a time: the chord matrix is taken at its own start
            X[k : k + 1], ok[k : k + 1] = solve_fixed_points(
                problem, T[k : k + 1], unknowns, x0=X0[k : k + 1], tol=1e-12, max_iterations=16
            )
        rho = np.full(t.size, np.nan)
        if ok.any():
            T_at = np.stack([problem.predict(xx) for xx in X[ok]])
            Dk = fixed_point_sensitivity(problem, X[ok], T_at, unknowns)
            rho[ok] = np.linalg.norm(Dk[:, j, :], axis=1) / abs(v[j])
        c = (X - x)[:, unknowns[j]] / v[j]
        return X, c, rho, ok & np.isfinite(rho)

    # each side: t <- t * rho / |c| (|c| grows about like t, rho slowly), then secant steps, until
    # it moves < 0.2 %; each path point solved from the last one (a few chord steps)
    t = np.array([1.0, -1.0])
    capped = np.zeros(2, dtype=bool)
    X_end = np.tile(x, (2, 1))
    X_end[:, unknowns] += t[:, None] * v
    t_prev = f_prev = None
    for _ in range(_ITERATIONS):
        X, c, rho, ok = path(t, X_end)
        X_end[ok] = X[ok]
        f = np.abs(c) - rho  # zero at the interval's end
        grow = np.where(ok & (np.abs(c) > 0), rho / np.where(np.abs(c) > 0, np.abs(c), 1.0), 1.0)
        new = t * grow
        if t_prev is not None:  # the secant through the last two points, where it stays sensible
            with np.errstate(divide="ignore", invalid="ignore"):
                secant = t - f * (t - t_prev) / (f - f_prev)
            sensible = np.isfinite(secant) & (secant / t > 0.5) & (secant / t < 2.0)
            new = np.where(sensible, secant, new)
        t_prev, f_prev = t, f
        new = np.clip(new, -VALLEY_T_MAX, VALLEY_T_MAX)
        capped |= ~ok | (np.abs(new) >= VALLEY_T_MAX)  # no fixed point further, or the cap
        new = np.where(ok & (np.sign(new) == np.sign(t)), new, t)
        if np.all(np.abs(new - t) < 2e-3 * np.abs(t)):
            break
        X_end[:, unknowns] += (new - t)[:, None] * v
        t = new
    else:  # out of rounds: the ends where t stopped, solved
        X, *_, ok = path(t, X_end)
        X_end[ok] = X[ok]
    t_plus, t_minus = float(abs(t[0])), float(abs(t[1]))
    if max(abs(t_plus - 1.0), abs(t_minus - 1.0)) <= FIRST_ORDER_BAND and not capped.any():
        return ValleyCovariance(C.copy(), (t_minus, t_plus), False, False)
    beta = (X_end[0] - X_end[1])[unknowns] / (t_plus + t_minus)
    tau = max(t_plus, t_minus)
    C_valley = C - np.outer(v, v) + tau**2 * np.outer(beta, beta)
    return ValleyCovariance(C_valley, (t_minus, t_plus), bool(capped.any()), True)


def valley_note(two_step: TwoStepRecord | None) -> str | None:
    """One line on how a two-step result's stds were made (its record's checks), or None."""
    checks = None if two_step is None else two_step.checks
    if checks is None:
        return None
    minus, plus = checks.valley_interval
    span = f"-{minus:.3g} / +{plus:.3g} first-order stds"
    if not checks.valley_corrected:
        return f"first order (its flattest direction's score interval is {span}: first order holds)"
    capped = " (capped: wider still)" if checks.valley_capped else ""
    return (
        f"first order, with its flattest direction re-measured by a score-type interval of {span}{capped}; "
        "the first-order stds are kept in two_step.first_order_std"
    )
