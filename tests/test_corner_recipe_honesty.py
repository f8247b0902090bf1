"""Issue 19: the two-step's own stds on the paper's corner recipe, over 1000 placements.

Its own module so that the longest test of the suite (about 2 min) starts early on a worker.
"""

import numpy as np

from optcal.identification.identifiability import analyse_identifiability
from tests.helpers import corner_measured, two_step_fast_path


def test_the_two_step_own_stds_are_honest_on_the_corner_recipe_over_1000_placements():
    """Issue 19's design: 1000 placements (corners 0.5-5 deg inside, base 5 mm / 1 deg, tool
    3 mm / 1 deg away, noise 0.15 mm / 0.01 deg, a session each): rms(error / std) of every
    parameter within [0.95, 1.05] with the stds ``solve_two_step`` reports (first order with
    its valley by the score interval), where first order alone is optimistic (rms 1.15-1.19 for
    q5, tool.x, tool.ry, tool.rz). The sampling std of an rms over 1000 sessions is about 0.022.

    The fast path per session (:func:`tests.helpers.two_step_fast_path`, about 0.1 s): the
    fixed point from a first-order start, its first-order covariance and the valley's.
    """
    own = None
    z_first, z = [], []
    n_failed = 0
    for seed in range(1000):
        setup, problem, x_true, T_true, y = corner_measured(seed)
        if own is None:
            own = np.flatnonzero(analyse_identifiability(problem).estimated)
        found = two_step_fast_path(problem, x_true, T_true, y, own)
        if found is None:  # no fixed point near the truth (the alternation would not converge there)
            n_failed += 1
            continue
        x, std_first, std = found
        error = (x - x_true)[own]
        z_first.append(error / std_first)
        z.append(error / std)
    assert n_failed <= 30, n_failed
    rms_first = np.sqrt(np.mean(np.square(z_first), axis=0))
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    names = [setup.parameters[i].name for i in own]
    assert rms_first[names.index("offset.q5")] > 1.1  # the optimism this corrects
    np.testing.assert_allclose(rms, 1.0, atol=0.05, err_msg=str(dict(zip(names, np.round(rms, 3), strict=True))))
    coverage = np.mean(np.abs(np.array(z)) < 1.959964, axis=0)
    np.testing.assert_allclose(coverage, 0.95, atol=0.02)
