"""Benchmark of pose selection: greedy, exchange and the certified D-optimal bound, 1e3..1e5 candidates.

Synthetic pools shaped like calibration Jacobians: each candidate's block
(6 x 18) is a fixed random linear map of smooth trigonometric features of six
random joint angles, with column scales spread over three decades (mixed units,
as m and rad columns are). Prints, per pool size N (k = 30 poses):
- wall time of greedy (D), of exchange started from greedy, of the bound, of
  the relaxation's 16 exchange-polished roundings;
- the bound's kind and status;
- D-efficiency against the bound of greedy, greedy + exchange, + rounding and the random
  baseline (mean and best of 5 random designs), measured in the same run.

Run: ``.venv/bin/python benchmarks/selection.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.planners.design.design_bound import d_efficiency, d_optimal_bound  # noqa: E402
from optcal.planners.design.design_criteria import criterion_value, information_matrix  # noqa: E402
from optcal.planners.design.fedorov_exchange import exchange  # noqa: E402
from optcal.planners.design.greedy_design import greedy, random_design  # noqa: E402
from optcal.planners.design.relaxation_rounding import round_relaxation  # noqa: E402

M, R, K = 18, 6, 30


def synthetic_pool(n: int, seed: int = 0) -> np.ndarray:
    """Blocks (n, 6, 18): smooth in 6 joint angles, columns scaled over 1e-2..1e1."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(n, 6))
    features = np.concatenate(
        [np.cos(q), np.sin(q), np.cos(2 * q + 0.3), np.sin(q[:, ::-1] + q), np.ones((n, 1))], axis=1
    )
    C = rng.standard_normal((R * M, features.shape[1]))
    return (features @ C.T).reshape(n, R, M) * np.geomspace(0.01, 10.0, M)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main() -> None:
    print(f"== pose selection, m = {M}, r = {R}, k = {K} (D criterion; efficiencies against the bound) ==")
    for n in (1_000, 10_000, 100_000):
        A = synthetic_pool(n)

        def logdet(design, A=A):
            return criterion_value(information_matrix(A, design), "D", len(design))

        g, t_greedy = timed(lambda A=A: greedy(A, K))
        x, t_exchange = timed(lambda A=A, g=g: exchange(A, g))
        bound = d_optimal_bound(A, K)
        xr, t_round = timed(lambda A=A, x=x, w=bound.weights: round_relaxation(A, w, x))
        eff_random = [d_efficiency(logdet(random_design(n, K, seed)), bound, M) for seed in range(5)]
        print(f"N = {n:>7d}")
        print(
            f"  greedy {t_greedy:6.2f} s   exchange {t_exchange:6.2f} s ({int((x != g).sum())} poses swapped)"
            f"   bound {bound.seconds:6.2f} s: {bound.kind}, {bound.status}, gap {bound.gap:.1e}"
            f"   rounding {t_round:6.2f} s"
        )
        print(
            f"  D-efficiency: greedy {d_efficiency(logdet(g), bound, M):.4f}"
            f"   greedy+exchange {d_efficiency(logdet(x), bound, M):.4f}"
            f"   +rounding {d_efficiency(logdet(xr), bound, M):.4f}"
            f"   random mean {np.mean(eff_random):.4f} (best of 5 {max(eff_random):.4f})"
        )
        if n == 1_000:
            fw = d_optimal_bound(A, K, method="frank-wolfe")
            print(
                f"  cross-check: Frank-Wolfe bound {fw.logdet_upper:.6f} in {fw.seconds:.2f} s"
                f" vs conic {bound.logdet_upper:.6f} (difference {fw.logdet_upper - bound.logdet_upper:+.1e})"
            )


if __name__ == "__main__":
    main()
