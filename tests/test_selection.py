"""Pose selection: criteria on singular values, greedy/exchange against brute force, the certified bound."""

import itertools

import numpy as np
import pytest

from optcal.errors import SolverError
from optcal.planners.design.design_arguments import CRITERIA
from optcal.planners.design.design_bound import Bound, d_efficiency, d_optimal_bound
from optcal.planners.design.design_criteria import criterion_value, information_matrix
from optcal.planners.design.fedorov_exchange import exchange
from optcal.planners.design.greedy_design import greedy, random_design
from optcal.planners.design.relaxation_certificate import certificate

R, M = 6, 12


def synthetic_pool(n: int, seed: int, r: int = R, m: int = M) -> np.ndarray:
    """Blocks (n, r, m) with mixed column scales and every 5th candidate rank 3 (position-like)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, r, m)) * np.geomspace(0.05, 5.0, m)
    A[::5, 3:] = 0.0
    return A


def logdet(A, design, F0=None) -> float:
    return criterion_value(information_matrix(A, design, F0), "D", len(design))


def brute_force(A, k, F0=None) -> tuple[tuple[int, ...], float]:
    best = max(itertools.combinations(range(len(A)), k), key=lambda S: logdet(A, list(S), F0))
    return best, logdet(A, list(best), F0)


@pytest.fixture(scope="module")
def pool():
    return synthetic_pool(300, seed=1)


@pytest.fixture(scope="module")
def bounds(pool):
    return {method: d_optimal_bound(pool, 20, method=method) for method in ("conic", "frank-wolfe")}


# ---------------------------------------------------------------- criteria


def test_indices_use_singular_values_of_the_stacked_jacobian():
    A = synthetic_pool(40, seed=2)
    J = A.reshape(-1, M)
    s = np.linalg.norm(J, axis=0)  # unit column norms: the scale-free indices
    F = information_matrix(A, np.arange(40))
    for scale in (None, s):
        Js = J if scale is None else J / scale
        sv = np.linalg.svd(Js, compute_uv=False)
        lam = np.linalg.eigvalsh(Js.T @ Js)
        value = {c: criterion_value(F, c, 40, scale=scale) for c in ("O1", "O2", "O3", "O4", "E", "D")}
        np.testing.assert_allclose(value["O3"], sv.min(), rtol=1e-10)
        np.testing.assert_allclose(value["O3"], np.sqrt(lam[0]), rtol=1e-10)
        np.testing.assert_allclose(value["O2"], sv.min() / sv.max(), rtol=1e-10)
        np.testing.assert_allclose(value["O4"], sv.min() ** 2 / sv.max(), rtol=1e-10)
        np.testing.assert_allclose(value["O1"], np.log(np.prod(sv) ** (1 / M) / np.sqrt(40)), rtol=1e-10)
        np.testing.assert_allclose(value["E"], lam[0], rtol=1e-10)
        np.testing.assert_allclose(value["D"], np.linalg.slogdet(Js.T @ Js)[1], rtol=1e-12)
        np.testing.assert_allclose(
            criterion_value(F, "A", 40, scale=scale), -np.trace(np.linalg.inv(Js.T @ Js)), rtol=1e-10
        )


def test_g_criterion_is_the_worst_or_mean_predicted_variance_and_scale_free():
    A = synthetic_pool(40, seed=3)
    B = np.random.default_rng(4).standard_normal((7, 3, M))
    F = information_matrix(A, np.arange(40))
    var = np.trace(B @ np.linalg.inv(F) @ B.transpose(0, 2, 1), axis1=1, axis2=2)
    for mode, expected in (("max", var.max()), ("mean", var.mean())):
        got = criterion_value(F, "G", 40, test_blocks=B, g_mode=mode)
        np.testing.assert_allclose(got, -expected, rtol=1e-10)
        scaled = criterion_value(F, "G", 40, scale=np.geomspace(0.1, 10, M), test_blocks=B, g_mode=mode)
        np.testing.assert_allclose(scaled, got, rtol=1e-10)


def test_singular_information_scores_minus_inf_on_every_criterion():
    A = synthetic_pool(40, seed=5)
    F = information_matrix(A, [0, 1])  # 2 poses x 6 rows: rank <= 9 < 12
    B = np.ones((1, 3, M))
    for c in CRITERIA:
        assert criterion_value(F, c, 2, test_blocks=B) == -np.inf, c


def test_adding_a_pose_never_lowers_log_det_nor_the_monotone_criteria():
    A = synthetic_pool(100, seed=6)
    rng = np.random.default_rng(7)
    for _ in range(20):
        S = rng.choice(100, size=8, replace=False)
        small, large = information_matrix(A, S[:-1]), information_matrix(A, S)
        for c in ("D", "A", "E", "O3"):  # O1, O2, O4 are ratios and may fall
            assert criterion_value(large, c, 8) >= criterion_value(small, c, 7), c


# ---------------------------------------------------------------- greedy


def test_greedy_first_pick_is_the_single_best_pose():
    A = synthetic_pool(50, seed=8)
    F0 = np.diag(np.full(M, 0.3))
    best = max(range(50), key=lambda i: logdet(A, [i], F0))
    assert greedy(A, 1, F0)[0] == best


def test_tiny_pool_brute_force_greedy_exchange_and_bound():
    """N=10, k=3 over 20 pools: greedy is near-optimal, exchange(greedy) mostly optimal, bound above all."""
    hits_greedy = hits_exchange = 0
    for seed in range(20):
        A = synthetic_pool(10, seed=100 + seed)
        _, best = brute_force(A, 3)
        g = greedy(A, 3)
        x = exchange(A, g)
        lg, lx = logdet(A, g), logdet(A, x)
        assert lg <= lx <= best + 1e-9
        assert np.exp((lg - best) / M) > 0.85
        hits_greedy += abs(lg - best) < 1e-9
        hits_exchange += abs(lx - best) < 1e-9
        if seed < 5:
            bound = d_optimal_bound(A, 3, method="frank-wolfe")
            assert bound.logdet_upper >= best
    # observed with these seeds: greedy alone 10/20, exchange 18/20 (greedy is not optimal in general)
    assert hits_greedy >= 8
    assert hits_exchange >= 17


def _naive_greedy(A, k, F0, score):
    """Recomputes every candidate's criterion from scratch at every step (no Woodbury)."""
    picked = []
    for _ in range(k):
        free = [i for i in range(len(A)) if i not in picked]
        picked.append(max(free, key=lambda i: score(F0 + information_matrix(A, [*picked, i]))))
    return picked


def test_greedy_woodbury_bookkeeping_matches_recomputing_from_scratch(pool):
    A = pool[:80]
    F0 = np.diag(np.geomspace(0.01, 1.0, M))
    test = np.random.default_rng(9).standard_normal((5, 3, M))
    cases = {
        "D": lambda F: np.linalg.slogdet(F)[1],
        "A": lambda F: -np.trace(np.linalg.inv(F)),
        "G": lambda F: -np.trace(test @ np.linalg.inv(F) @ test.transpose(0, 2, 1), axis1=1, axis2=2).mean(),
    }
    for c, score in cases.items():
        got = greedy(A, 12, F0, c, test_blocks=test, g_mode="mean")
        assert got.tolist() == _naive_greedy(A, 12, F0, score), c


def test_greedy_ridge_start_matches_the_documented_regularisation(pool):
    A = pool[:80]
    k, ridge = 12, 1e-9
    # no prior: ridge times the diagonal expected of the final M (k poses of the pool's mean)
    F0 = ridge * np.diag(k * np.einsum("nrm,nrm->m", A, A) / len(A))
    expected = _naive_greedy(A, k, F0, lambda F: np.linalg.slogdet(F)[1])
    assert greedy(A, k, ridge=ridge).tolist() == expected
    # a 1000-fold smaller ridge does not change the design
    assert greedy(A, k, ridge=1e-12).tolist() == expected


def test_greedy_keeps_forced_poses_first_and_other_criteria_beat_random(pool):
    forced = [3, 17, 250]
    g = greedy(pool, 20, forced=forced)
    assert g[:3].tolist() == forced and np.unique(g).size == 20
    rng_designs = [random_design(300, 20, seed) for seed in range(5)]
    s = np.linalg.norm(pool.reshape(-1, M), axis=0)
    for c in ("A", "E", "O2", "O3", "O4"):
        value = criterion_value(information_matrix(pool, greedy(pool, 20, criterion=c, scale=s)), c, 20, s)
        assert all(value > criterion_value(information_matrix(pool, d), c, 20, s) for d in rng_designs), c


def test_results_do_not_depend_on_candidate_order(pool):
    perm = np.random.default_rng(10).permutation(len(pool))
    shuffled = pool[perm]
    g, gp = greedy(pool, 20), perm[greedy(shuffled, 20)]
    assert g.tolist() == gp.tolist()
    x, xp = (
        exchange(pool, random_design(300, 20, 1)),
        exchange(shuffled, np.argsort(perm)[random_design(300, 20, 1)]),
    )
    assert sorted(x.tolist()) == sorted(perm[xp].tolist())
    b, bp = (
        d_optimal_bound(pool, 20, method="frank-wolfe"),
        d_optimal_bound(shuffled, 20, method="frank-wolfe"),
    )
    np.testing.assert_allclose(b.logdet_upper, bp.logdet_upper, rtol=1e-4)


# ---------------------------------------------------------------- exchange


def test_exchange_never_worsens_and_usually_improves_random_designs(pool):
    test = np.random.default_rng(11).standard_normal((6, 3, M))
    for c in ("D", "A", "E", "O4", "G"):
        improved = 0
        for seed in range(4):
            start = random_design(300, 20, seed)
            out = exchange(pool, start, criterion=c, test_blocks=test)
            before = criterion_value(information_matrix(pool, start), c, 20, test_blocks=test)
            after = criterion_value(information_matrix(pool, out), c, 20, test_blocks=test)
            assert after >= before, c
            improved += after > before
            assert np.unique(out).size == 20
        assert improved == 4, c
    # a design exchange cannot improve comes back unchanged
    x = exchange(pool, greedy(pool, 20))
    assert exchange(pool, x).tolist() == x.tolist()


def test_exchange_keeps_forced_and_draws_from_the_subset(pool):
    start = random_design(300, 20, 3)
    subset = np.arange(0, 300, 2)
    out = exchange(pool, start, forced=start[:4], candidate_subset=subset)
    assert out[:4].tolist() == start[:4].tolist()
    swapped = out[out != start]
    assert swapped.size > 0 and np.isin(swapped, subset).all()


def test_exchange_repairs_a_singular_start(pool):
    start = np.arange(0, 15, 5)  # three rank-3 candidates: rank 9 < 12
    assert logdet(pool, start) == -np.inf
    assert np.isfinite(logdet(pool, exchange(pool, start)))
    assert np.isfinite(
        criterion_value(information_matrix(pool, exchange(pool, start, criterion="E")), "E", 3)
    )


# ---------------------------------------------------------------- bound


def test_bound_is_above_every_design_and_methods_agree(pool, bounds):
    conic, fw = bounds["conic"], bounds["frank-wolfe"]
    assert "CLARABEL" in conic.kind and conic.solver == "CLARABEL" and conic.status == "optimal"
    assert "Frank-Wolfe" in fw.kind and fw.status == "converged"
    g = greedy(pool, 20)
    designs = [g, exchange(pool, g), *(random_design(300, 20, s) for s in range(5))]
    for b in (conic, fw):
        assert b.gap >= 0 and b.logdet_upper >= b.relaxed_logdet
        np.testing.assert_allclose(b.weights.sum(), 20, rtol=1e-9)
        assert b.weights.min() >= 0 and b.weights.max() <= 1
        for d in designs:
            ld = logdet(pool, d)
            assert ld <= b.logdet_upper
            assert 0 < d_efficiency(ld, b, M) <= 1
    assert abs(conic.logdet_upper - fw.logdet_upper) < 1e-3 * abs(conic.logdet_upper)
    assert d_efficiency(logdet(pool, designs[1]), conic, M) > 0.95


def test_certificate_holds_for_any_feasible_weights(pool, bounds):
    """The bound needs no accurate solver: f(w) + gap(w) bounds the optimum for ANY feasible w."""
    best_known = logdet(pool, exchange(pool, greedy(pool, 20)))
    rng = np.random.default_rng(12)
    uniform = np.full(300, 20 / 300)
    random_vertex = np.isin(np.arange(300), random_design(300, 20, 0)).astype(float)
    for w in (uniform, 0.5 * random_vertex + 0.5 * uniform, rng.dirichlet(np.ones(300)) * 20):
        w = np.minimum(w, 1.0)
        w *= 20 / w.sum()
        f, gap, _ = certificate(pool, np.zeros((M, M)), w, 20)
        assert f + gap >= bounds["conic"].logdet_upper - 1e-9 >= best_known


def test_scs_bound_is_certified_too(pool, bounds):
    scs = d_optimal_bound(pool, 20, method="conic", solver="SCS")
    assert scs.solver == "SCS"
    assert scs.logdet_upper >= bounds["conic"].relaxed_logdet - 1e-9
    assert abs(scs.logdet_upper - bounds["conic"].logdet_upper) < 1e-3 * abs(bounds["conic"].logdet_upper)


def test_bound_with_a_prior_and_position_only_blocks():
    A = synthetic_pool(10, seed=13, r=3)
    F0 = np.diag(np.full(M, 0.05))
    _, best = brute_force(A, 2, F0)  # 2 poses x 3 rows << 12: only the prior makes M regular
    ub = [d_optimal_bound(A, 2, F0, method=method).logdet_upper for method in ("conic", "frank-wolfe")]
    assert min(ub) >= best  # loose here (efficiency ~0.4): 2 poses, 12 parameters, the relaxation spreads
    assert abs(ub[0] - ub[1]) < 1e-3 * abs(ub[0])
    assert greedy(A, 2, F0).size == 2


def test_auto_picks_frank_wolfe_above_the_conic_limit(pool):
    b = d_optimal_bound(pool, 20, max_conic_candidates=100)
    assert b.solver == "numpy" and isinstance(b, Bound)


def test_stopped_early_the_bound_is_looser_but_still_certified(pool, bounds):
    b = d_optimal_bound(pool, 20, method="frank-wolfe", time_limit_s=1e-6)
    assert b.status == "time limit"
    assert b.logdet_upper >= bounds["conic"].relaxed_logdet


def test_a_failed_conic_solve_is_loud_or_falls_back(pool, monkeypatch):
    import optcal.planners.design.design_bound as design_bound

    def fail(*args):
        raise SolverError("CLARABEL returned status 'solver_error'")

    monkeypatch.setattr(design_bound, "_conic", fail)
    with pytest.raises(SolverError, match="solver_error"):
        d_optimal_bound(pool, 20, method="conic")
    b = d_optimal_bound(pool, 20, method="auto")
    assert b.solver == "numpy" and b.status.startswith("conic failed") and b.status.endswith("converged")


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda A: greedy(A[0], 3), r"blocks must have shape \(N, r, m\)"),
        (lambda A: greedy(A, 0), r"k must be in \[1, 30\]"),
        (lambda A: greedy(A, 31), r"k must be in \[1, 30\]"),
        (lambda A: greedy(A, 2.5), r"k must be an integer"),
        (lambda A: greedy(A, 3, np.eye(5)), r"F0 must have shape \(m, m\)"),
        (lambda A: greedy(A, 3, -np.eye(M)), r"F0 must be positive semidefinite"),
        (lambda A: greedy(A, 3, criterion="Z"), r"criterion must be one of"),
        (lambda A: greedy(A, 3, criterion="G"), r"test_blocks \(T, r, m\) is required"),
        (
            lambda A: greedy(A, 3, criterion="G", test_blocks=np.ones((2, 3, 4))),
            r"test_blocks must have m = 12",
        ),
        (lambda A: greedy(A, 3, g_mode="min"), r"g_mode must be 'max' or 'mean'"),
        (lambda A: greedy(A, 2, forced=[1, 2, 3]), r"forced has 3 poses, more than"),
        (lambda A: greedy(A, 3, forced=[1, 1]), r"forced has repeated indices"),
        (lambda A: greedy(A, 3, scale=np.zeros(M)), r"scale must be finite and > 0"),
        (lambda A: greedy(A, 3, ridge=0.0), r"ridge must be finite and > 0"),
        (lambda A: exchange(A, [0, 40]), r"selected has indices outside \[0, 29\]"),
        (lambda A: exchange(A, [0, 1], forced=[2]), r"forced must be a subset of `selected`"),
        (lambda A: exchange(A, [0, 1], max_sweeps=-1), r"max_sweeps must be >= 0"),
        (lambda A: exchange(A, [0, 1], candidate_subset=[0.5]), r"candidate_subset must be a 1-D"),
        (lambda A: criterion_value(np.ones((2, 3)), "D", 1), r"M must be a square"),
        (lambda A: criterion_value(np.eye(2), "D", 0), r"n_poses must be >= 1"),
        (lambda A: random_design(10, 11, 0), r"k must be in \[1, 10\]"),
        (lambda A: d_optimal_bound(A, 3, method="newton"), r"method must be one of"),
        (
            lambda A: d_optimal_bound(A, 3, method="conic", solver="MOSEKX"),
            r"solver 'MOSEKX' is not installed",
        ),
        (lambda A: d_optimal_bound(A, 3, time_limit_s=0), r"time_limit_s must be None or finite and > 0"),
        (
            lambda A: d_optimal_bound(A * np.r_[np.ones(M - 1), 0.0], 3),
            r"no information on parameter column\(s\) \[11\]",
        ),
        (lambda A: d_efficiency(1.0, "bound", M), r"bound must be a Bound"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call(synthetic_pool(30, seed=14))


def test_clarabel_bounds_a_planner_pool_of_a_few_hundred_candidates():
    """Issue 19: the leg's 500-candidate pool, seed 2 (247 feasible), bounded for the paper recipe's 28
    poses. Clarabel's default chordal decomposition of cvxpy's log-det cone stalled on it
    ("InsufficientProgress") and the planner fell back to Frank-Wolfe; solved as one dense PSD
    cone it is optimal, valid and as tight as a Frank-Wolfe run to a 1e-7 gap."""
    from optcal.identification.identifiability import analyse_identifiability
    from optcal.planners.plan.plan_design import design_problem
    from optcal.planners.plan.plan_settings import plan_settings
    from optcal.planners.pool.candidates import candidate_pool
    from optcal.planners.pool.shared_workspace import shared_workspace
    from tests.helpers import leg_setup

    setup = leg_setup()
    c = setup.chain
    q, _ = candidate_pool(c.lower_rad, c.upper_rad, 500, plan_settings(setup).joint_margin_rad, 2)
    ok = shared_workspace(setup, q).ok
    problem = design_problem(setup, q[ok])
    est = np.flatnonzero(analyse_identifiability(problem).estimated)
    A = problem.pose_jacobians(problem.zero())[:, :, est]
    assert A.shape == (247, 6, 16)
    conic = d_optimal_bound(A, 28, method="conic")
    fw = d_optimal_bound(A, 28, method="frank-wolfe", gap_tol=1e-7)
    assert conic.solver == "CLARABEL" and conic.status == "optimal" and conic.gap < 1e-5
    # each certificate bounds the other's feasible value: both valid
    assert conic.logdet_upper >= fw.relaxed_logdet and fw.logdet_upper >= conic.relaxed_logdet
    np.testing.assert_allclose(conic.logdet_upper, fw.logdet_upper, atol=1e-5)
    auto = d_optimal_bound(A, 28)  # what the planner calls: no fallback any more
    assert auto.solver == "CLARABEL" and "failed" not in auto.status
