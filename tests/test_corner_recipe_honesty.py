"""Issue 19: the two-step's own stds on the paper's corner recipe, over 1000 placements.

Its own module so that the longest test of the suite (about 2 min) starts early on a worker.
"""

import numpy as np

from optcal.identifiability import analyse_identifiability
from optcal.identification_problem import build_problem
from optcal.solvers.two_step_equations import (
    fixed_point_covariance,
    fixed_point_sensitivity,
    solve_fixed_points,
)
from optcal.solvers.two_step_valley import valley_covariance
from tests.helpers import corner_session, datum_truth, leg_setup, truth_vector


def test_the_two_step_own_stds_are_honest_on_the_corner_recipe_over_1000_placements():
    """Issue 19's design: 1000 placements (corners 0.5-5 deg inside, base 5 mm / 1 deg, tool
    3 mm / 1 deg away, noise 0.15 mm / 0.01 deg, a session each): rms(error / std) of every
    parameter within [0.95, 1.05] with the stds ``solve_two_step`` reports (first order with
    its valley by the score interval), where first order alone is optimistic (rms 1.15-1.19 for
    q5, tool.x, tool.ry, tool.rz). The sampling std of an rms over 1000 sessions is about 0.022.

    The fast path per session: the fixed point by :func:`solve_fixed_points` from a first-order
    start (the alternation's fixed point, held equal in tests/test_two_step.py), its first-order covariance and
    :func:`valley_covariance`, as the solver computes them (about 0.1 s a session).
    """
    setup = leg_setup()
    ident = own = None
    z_first, z = [], []
    n_failed = 0
    for seed in range(1000):
        _, truth, poses = corner_session(seed)
        design = build_problem(setup, poses)
        if own is None:
            ident = analyse_identifiability(design)
            own = np.flatnonzero(ident.estimated)
        x_true = truth_vector(setup, *datum_truth(setup, truth))
        T_true = design.predict(x_true)
        y = np.random.default_rng(5000 + seed).normal(size=(design.n_poses, 6))
        T = design.noise.perturb(T_true, y)
        problem = design.replace(T_world_tool_measured=T)
        x0 = x_true.copy()
        x0[own] += fixed_point_sensitivity(problem, x_true, T_true[None], own)[0] @ y.ravel()
        X, ok = solve_fixed_points(problem, T[None], own, x0=x0[None], tol=1e-10)
        if not ok[0]:  # no fixed point near the truth (the alternation would not converge there)
            n_failed += 1
            continue
        C = fixed_point_covariance(problem, X, T[None], own)[0][np.ix_(own, own)]
        C_valley = valley_covariance(problem, X[0], own, C).covariance
        error = (X[0] - x_true)[own]
        z_first.append(error / np.sqrt(np.diag(C)))
        z.append(error / np.sqrt(np.diag(C_valley)))
    assert n_failed <= 30, n_failed
    rms_first = np.sqrt(np.mean(np.square(z_first), axis=0))
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    names = [setup.parameters[i].name for i in own]
    assert rms_first[names.index("offset.q5")] > 1.1  # the optimism this corrects
    np.testing.assert_allclose(rms, 1.0, atol=0.05, err_msg=str(dict(zip(names, np.round(rms, 3), strict=True))))
    coverage = np.mean(np.abs(np.array(z)) < 1.959964, axis=0)
    np.testing.assert_allclose(coverage, 0.95, atol=0.02)
