"""Is a two-step fixed point the estimate? The spurious-fixed-point checks and the first-order stds' reliability.

A fixed point of the alternation (:mod:`optcal.solvers.two_step`) is a stationary point of
its own objective, not necessarily its minimum, and not the joint problem's optimum: a
local solve of that objective must not find it lower, and the joint Gauss-Newton step must
stay within the two-step's own stds. Where its valley is nearly flat, the first-order
covariance changes within one std and is optimistic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import least_squares

from optcal.errors import OptcalError
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.initialisation import initial_frames
from optcal.kinematics.rigid_motion import inverse_transform, log_so3
from optcal.option_words import option
from optcal.solvers.two_step_equations import fixed_point_covariance

if TYPE_CHECKING:
    from optcal.identification.identifiability import Identifiability

__all__ = [
    "FIRST_ORDER_STD_CHANGE",
    "SPURIOUS_RSS_DROP",
    "SPURIOUS_STEP_OVER_STD",
    "joint_step_over_own_std",
    "position_objective_check",
    "spurious_fixed_point",
    "std_change_per_sigma",
]

# A converged two-step estimate further than this from the joint optimum, in its own stds, is spurious
SPURIOUS_STEP_OVER_STD = 10.0
# ... and so is one whose position objective (chi2) a local solve lowers by this, relative (at least 1)
SPURIOUS_RSS_DROP = 1e-6

# Above this relative change of the own stds within one std, first order is not enough (see below)
FIRST_ORDER_STD_CHANGE = 0.1


def joint_step_over_own_std(
    problem: IdentificationProblem, ident: Identifiability, x: np.ndarray, std: np.ndarray, own: np.ndarray
) -> tuple[float, str]:
    """Largest |joint Gauss-Newton step at ``x``| / the two-step's own std, and its parameter.

    The step estimates ``x_lm - x`` (the joint problem's optimum, priors included).
    """
    est = np.flatnonzero(ident.estimated)
    step = np.zeros(problem.n_parameters)
    step[est] = -np.linalg.lstsq(problem.jacobian(x)[:, est], problem.residual(x), rcond=None)[0]
    z = np.where(own & (std > 0), np.abs(step) / np.where(std > 0, std, 1.0), 0.0)
    k = int(np.argmax(z))
    return float(z[k]), problem.parameters[k].name


def std_change_per_sigma(
    problem: IdentificationProblem, x: np.ndarray, cov: np.ndarray, own: np.ndarray
) -> float:
    """Largest relative change of an own std when ``x`` moves 1 sigma along the covariance's principal axis.

    A first-order covariance is only as good as the linearisation: where the
    two-step's objective is nearly flat (q5 with the tool's x and ry on corner
    designs) the covariance changes within one std and the first-order stds
    are optimistic. Measured: 0.03-0.05 where they are honest to 1 % over
    4000 seeds, 0.27-1.6 on the paper's corner recipe (rms z up to 1.16).
    """
    idx = np.flatnonzero(own)
    C = cov[np.ix_(idx, idx)]
    s = np.sqrt(np.diag(C))
    if not idx.size or np.any(s <= 0):
        return 0.0
    lam, V = np.linalg.eigh(C / np.outer(s, s))
    v = np.zeros(x.size)
    v[idx] = V[:, -1] * s * np.sqrt(max(lam[-1], 0.0))
    T = problem.measured_tool_poses[None]
    plus, minus = (
        np.sqrt(np.clip(np.diag(fixed_point_covariance(problem, x + sgn * v, T, idx)[0])[idx], 0.0, None))
        for sgn in (1.0, -1.0)
    )
    return float(np.max(np.abs(plus - minus) / (2.0 * s)))


def _closed_form_start(problem: IdentificationProblem) -> np.ndarray | None:
    """The parameters of the closed-form frames from the data (:mod:`optcal.identification.initialisation`), or None."""
    if not problem.use_orientation:
        return None
    try:
        T_wb, T_ft, _ = initial_frames(problem.chain, problem.q_rad, problem.measured_tool_poses, True)
    except OptcalError:  # poses that barely rotate the limb: no closed form to restart from
        return None
    x = problem.zero()
    reg = problem.parameters
    for group, T0, T in (("base", problem.T_world_base0, T_wb), ("tool", problem.T_foot_tool0, T_ft)):
        E = inverse_transform(T0) @ T
        x[reg.group_indices(group)] = np.concatenate([E[:3, 3], log_so3(E[:3, :3])])
    return x


def position_objective_check(
    problem: IdentificationProblem, x: np.ndarray, x0: np.ndarray, own: np.ndarray
) -> str | None:
    """Words saying why ``x`` is not the minimum of the two-step's own objective, or None.

    A fixed point of the alternation is a stationary point of the unweighted
    position residuals over the base, the tool origin and the offsets (Step 1's
    normal equations and Step 2's are that objective's gradient; the tool rotation
    only fits the orientations). Local least squares on that objective from the
    fixed point itself (a saddle moves), from the start and from the closed-form
    frames must not find it lower.
    """
    pp = problem.replace(use_orientation=False)
    J = pp.data_jacobian(x)
    norms = np.linalg.norm(J, axis=0)
    cols = np.flatnonzero(own & (norms > 1e-9 * norms.max()))

    def full(z: np.ndarray, base: np.ndarray = x) -> np.ndarray:
        out = base.copy()
        out[cols] = z
        return out

    rss_at = float(np.sum(pp.data_residual(x) ** 2))
    starts = [("the fixed point itself", x), ("the start", x0)]
    closed = _closed_form_start(problem)
    if closed is not None:
        starts.append(("the closed-form frames", closed))
    def residual(z: np.ndarray) -> np.ndarray:
        return pp.data_residual(full(z))

    def jacobian(z: np.ndarray) -> np.ndarray:
        return pp.data_jacobian(full(z))[:, cols]

    for name, start in starts:
        sol = least_squares(
            residual,
            start[cols],
            jac=jacobian,
            method="lm",
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
            max_nfev=200,
        )
        rss = 2.0 * float(sol.cost)
        if np.isfinite(rss) and rss < rss_at - SPURIOUS_RSS_DROP * max(rss_at, 1.0):
            return (
                f"at a spurious fixed point: its own objective (position residuals, chi2 {rss_at:.6g}) "
                f"drops to {rss:.6g} by least squares from {name} — a saddle or a non-global minimum, "
                f"not the data's optimum; use {option('method', 'lm')}"
            )
    return None


def spurious_fixed_point(z: float, name: str) -> str | None:
    """Why the fixed point is spurious (words), or None, from :func:`joint_step_over_own_std`.

    Under the noise model ``lm`` is the efficient estimator, so ``x_lm -
    x_two_step`` has covariance ``C_two_step - C_lm`` (Hausman), each component
    within the two-step's own std. A joint Gauss-Newton step above
    ``SPURIOUS_STEP_OVER_STD`` of it (a normal deviate past 10: never by chance;
    the two-step's tail is heavier than Gaussian, up to 5.7 in 1500 simulated
    sessions) says the fixed point is far from the data's optimum. Not applied
    with priors: they pull ``lm``'s estimate, never the two-step's.
    """
    if z <= SPURIOUS_STEP_OVER_STD:
        return None
    return (
        f"at a spurious fixed point: the joint problem's Gauss-Newton step there is {z:.3g} of the "
        f"two-step's own std ({name}; a genuine two-step estimate stays within {SPURIOUS_STEP_OVER_STD:g}) "
        f"— not the data's optimum; use {option('method', 'lm')}"
    )
