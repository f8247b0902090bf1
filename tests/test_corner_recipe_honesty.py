"""Issue 19: the two-step's own stds on the paper's corner recipe, over 1000 placements.

A thousand placements through the valley covariances (36 s at a load of 3-4, b1e239d 51 s; issue 28:
benchmarks/valley_covariances.py): slow-marked, a benchmark-sized
statistic the brief keeps out of the README's command; `.ci/run` runs it with the slow set. The
README's command keeps the two-step's honesty over 4000 seeds (tests/test_two_step.py).
"""

import numpy as np
import pytest

from optcal.identification.identifiability import analyse_identifiability
from tests.helpers import corner_placements, two_step_fast_paths


@pytest.mark.slow
def test_the_two_step_own_stds_are_honest_on_the_corner_recipe_over_1000_placements():
    """Issue 19's design: 1000 placements (corners 0.5-5 deg inside, base 5 mm / 1 deg, tool
    3 mm / 1 deg away, noise 0.15 mm / 0.01 deg, a session each): rms(error / std) of every
    parameter within [0.95, 1.05] with the stds ``solve_two_step`` reports (first order with
    its valley by the score interval), where first order alone is optimistic (rms 1.15-1.19 for
    q5, tool.x, tool.ry, tool.rz). The sampling std of an rms over 1000 sessions is about 0.022.

    The fast path, all placements in one batch (:func:`tests.helpers.two_step_fast_paths`,
    each placement's numbers those :func:`tests.helpers.two_step_fast_path` gives it alone):
    the fixed point from a first-order start, its first-order covariance and the valley's.
    """
    setup, problem, q_rad, x_true, T_true, y = corner_placements(range(1000))
    own = np.flatnonzero(analyse_identifiability(problem).estimated)
    X, std_first, std, found = two_step_fast_paths(problem, q_rad, x_true, T_true, y, own)
    # no fixed point near the truth (the alternation would not converge there)
    assert np.count_nonzero(~found) <= 30, np.count_nonzero(~found)
    error = (X - x_true)[found][:, own]
    z_first, z = error / std_first[found], error / std[found]
    rms_first = np.sqrt(np.mean(np.square(z_first), axis=0))
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    names = [setup.parameters[i].name for i in own]
    assert rms_first[names.index("offset.q5")] > 1.1  # the optimism this corrects
    np.testing.assert_allclose(rms, 1.0, atol=0.05, err_msg=str(dict(zip(names, np.round(rms, 3), strict=True))))
    coverage = np.mean(np.abs(z) < 1.959964, axis=0)
    np.testing.assert_allclose(coverage, 0.95, atol=0.02)
