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
from optcal.solvers.two_step_equations import fixed_point_sensitivity, model_poses, solve_fixed_points

__all__ = [
    "FIRST_ORDER_BAND",
    "VALLEY_T_MAX",
    "ValleyCovariance",
    "valley_covariance",
    "valley_covariances",
    "valley_note",
]

# The interval search stops this far along the valley (in first-order stds): a larger side is capped
VALLEY_T_MAX = 6.0
# An interval within this of one first-order std on both sides: first order holds and is kept. The
# band is the interval's own scatter where first order is honest (24 random poses: median 0.037 off
# 1, 90 % within 0.056; from the std at the estimate, its residuals, to a truth's, its predicted poses)
FIRST_ORDER_BAND = 0.05
_ITERATIONS = 8
# estimates per batch of valley_covariances (bounds the memory of the noise derivatives)
_BLOCK = 64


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
    return valley_covariances(problem, np.asarray(x, dtype=float)[None], unknowns, np.asarray(covariance)[None])[0]


def valley_covariances(
    problem: IdentificationProblem,
    X: npt.ArrayLike,
    unknowns: npt.ArrayLike,
    covariances: npt.ArrayLike,
    q_rad: npt.ArrayLike | None = None,
) -> list[ValleyCovariance]:
    """:func:`valley_covariance` of many estimates ``X`` (S, n) at once (covariances (S, k, k)),
    each at the problem's measurements or, with ``q_rad`` (S, N, n_joints), each at its own
    joint readings (placements of one recipe, as in the statistics over seeds); one batch per
    :data:`_BLOCK` estimates, each estimate's numbers those it gets alone."""
    Xs = np.atleast_2d(np.asarray(X, dtype=float))
    unk = np.asarray(unknowns, dtype=int)
    C = np.asarray(covariances, dtype=float).reshape(Xs.shape[0], unk.size, unk.size)
    s = np.sqrt(np.clip(np.einsum("sii->si", C), 0.0, None))
    out: dict[int, ValleyCovariance] = {}
    trivial = np.array([not si.size or np.any(si <= 0) or not np.all(np.isfinite(Ci)) for si, Ci in zip(s, C, strict=True)])
    for i in np.flatnonzero(trivial):  # nothing to re-measure
        out[int(i)] = ValleyCovariance(C[i].copy(), (1.0, 1.0), False, False)
    todo = np.flatnonzero(~trivial)
    for lo in range(0, todo.size, _BLOCK):
        block = todo[lo : lo + _BLOCK]
        q = None if q_rad is None else np.asarray(q_rad, dtype=float)[block]
        for i, found in zip(block, _valley_block(problem, Xs[block], unk, C[block], s[block], q), strict=True):
            out[int(i)] = found
    return [out[i] for i in range(Xs.shape[0])]


class _Valley:
    """The valleys of a block of estimates ``x`` (P, n): their 1-sigma axes ``v`` (P, k), the
    parameter ``j`` each moves most, the noise direction ``w`` (P, M), and the path ``x(t)``."""

    def __init__(
        self,
        problem: IdentificationProblem,
        x: np.ndarray,
        unknowns: np.ndarray,
        C: np.ndarray,
        s: np.ndarray,
        q_rad: np.ndarray | None,
    ) -> None:
        self.problem, self.x, self.unknowns, self.q_rad = problem, x, unknowns, q_rad
        lam, V = np.linalg.eigh(C / (s[:, :, None] * s[:, None, :]))
        self.v = V[:, :, -1] * s * np.sqrt(lam[:, -1:])  # the valley: a 1-sigma move along the principal axis
        self.j = np.argmax(np.abs(self.v) / s, axis=1)  # the parameter the valley moves most, in its own stds
        self.v_j = self.v[np.arange(x.shape[0]), self.j]
        self.T_model = model_poses(problem, x, q_rad)
        D = fixed_point_sensitivity(problem, x, self.T_model, unknowns, q_rad)
        # the noise that moves the estimate by v (first order)
        self.w = np.stack([np.linalg.lstsq(Dp, vp, rcond=None)[0] for Dp, vp in zip(D, self.v, strict=True)])

    def path(
        self, rows: np.ndarray, t: np.ndarray, X0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Path points ``x(t)`` (R, 2, n) of the estimates ``rows`` (R,) at ``t`` (R, 2) solved from
        ``X0`` (R, 2, n), their valley coordinate, its std, finite mask ((R, 2) each)."""
        problem, unknowns = self.problem, self.unknowns
        R = rows.size
        y = (t[:, :, None] * self.w[rows, None]).reshape(R, 2, problem.n_poses, -1)
        T = problem.noise.perturb(np.broadcast_to(self.T_model[rows, None], (R, 2) + self.T_model.shape[1:]), y)
        q = None if self.q_rad is None else np.repeat(self.q_rad[rows], 2, axis=0)
        # each side its own: the chord matrix is taken at its own start
        X, ok = solve_fixed_points(
            problem, T.reshape((2 * R,) + T.shape[2:]), unknowns, x0=X0.reshape(2 * R, -1), tol=1e-12,
            max_iterations=16, q_rad=q, chord_per_session=True,
        )
        j = np.repeat(self.j[rows], 2)
        v_j = np.repeat(self.v_j[rows], 2)
        rho = np.full(2 * R, np.nan)
        if ok.any():
            q_ok = None if q is None else q[ok]
            Dk = fixed_point_sensitivity(problem, X[ok], model_poses(problem, X[ok], q_ok), unknowns, q_ok)
            rho[ok] = np.linalg.norm(Dk[np.arange(Dk.shape[0]), j[ok], :], axis=1) / np.abs(v_j[ok])
        c = (X - np.repeat(self.x[rows], 2, axis=0))[np.arange(2 * R), unknowns[j]] / v_j
        finite = ok & np.isfinite(rho)
        return X.reshape(R, 2, -1), c.reshape(R, 2), rho.reshape(R, 2), finite.reshape(R, 2)


def _valley_block(
    problem: IdentificationProblem,
    x: np.ndarray,
    unknowns: np.ndarray,
    C: np.ndarray,
    s: np.ndarray,
    q_rad: np.ndarray | None,
) -> list[ValleyCovariance]:
    """The score intervals of a block of estimates ``x`` (P, n) along their valleys."""
    valley = _Valley(problem, x, unknowns, C, s, q_rad)
    P, v = x.shape[0], valley.v
    # each side: t <- t * rho / |c| (|c| grows about like t, rho slowly), then secant steps, until
    # it moves < 0.2 %; each path point solved from the last one (a few chord steps)
    t = np.tile([1.0, -1.0], (P, 1))
    capped = np.zeros((P, 2), dtype=bool)
    X_end = np.repeat(x[:, None], 2, axis=1)
    X_end[:, :, unknowns] += t[:, :, None] * v[:, None]
    t_prev, f_prev = np.zeros((P, 2)), np.zeros((P, 2))
    moving = np.ones(P, dtype=bool)
    for k in range(_ITERATIONS):
        rows = np.flatnonzero(moving)
        if not rows.size:
            break
        tr = t[rows]
        X, c, rho, ok = valley.path(rows, tr, X_end[rows])
        Xe = X_end[rows]
        Xe[ok] = X[ok]
        X_end[rows] = Xe
        f = np.abs(c) - rho  # zero at the interval's end
        grow = np.where(ok & (np.abs(c) > 0), rho / np.where(np.abs(c) > 0, np.abs(c), 1.0), 1.0)
        new = tr * grow
        if k:  # the secant through the last two points, where it stays sensible
            with np.errstate(divide="ignore", invalid="ignore"):
                secant = tr - f * (tr - t_prev[rows]) / (f - f_prev[rows])
            sensible = np.isfinite(secant) & (secant / tr > 0.5) & (secant / tr < 2.0)
            new = np.where(sensible, secant, new)
        t_prev[rows], f_prev[rows] = tr, f
        new = np.clip(new, -VALLEY_T_MAX, VALLEY_T_MAX)
        capped[rows] |= ~ok | (np.abs(new) >= VALLEY_T_MAX)  # no fixed point further, or the cap
        new = np.where(ok & (np.sign(new) == np.sign(tr)), new, tr)
        settled = np.all(np.abs(new - tr) < 2e-3 * np.abs(tr), axis=1)
        moving[rows[settled]] = False
        go = rows[~settled]
        X_end[go[:, None], :, unknowns[None, :]] += ((new - tr)[~settled][:, :, None] * v[go, None]).swapaxes(1, 2)
        t[go] = new[~settled]
    rows = np.flatnonzero(moving)
    if rows.size:  # out of rounds: the ends where t stopped, solved
        X, *_, ok = valley.path(rows, t[rows], X_end[rows])
        Xe = X_end[rows]
        Xe[ok] = X[ok]
        X_end[rows] = Xe
    return [_interval_covariance(C[p], v[p], X_end[p], t[p], capped[p], unknowns) for p in range(P)]


def _interval_covariance(
    C: np.ndarray, v: np.ndarray, X_end: np.ndarray, t: np.ndarray, capped: np.ndarray, unknowns: np.ndarray
) -> ValleyCovariance:
    """One estimate's covariance from its interval's ends ``X_end`` (2, n) at ``t`` (2,)."""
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
