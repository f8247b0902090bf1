"""The planner on the example setup, pools of 2e3, 2e4 and 2e5 candidates, in one run.

Prints per pool: feasibility throughput (the closed-form IK alone, and the
whole shared-workspace check with clearance) against the numeric IK baseline
(measured on 1000 targets in the same run; the IK best of 3 runs), and for 30
poses the selection time and D-efficiency against the certified bound of
greedy, greedy + exchange, + the relaxation's exchange-polished roundings (what
``optcal plan`` does for D) and both baselines (random feasible poses, the
paper's recipe).
Targets (issue 4): IK >= 2e5 targets/s; 30 of 2e5 selected in <= 2 s; at 2e4,
D-efficiency >= 0.999 of the certified bound.

Run: ``.venv/bin/python benchmarks/plan.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.files.setup_file import read_setup_file  # noqa: E402
from optcal.identification.identifiability import analyse_identifiability  # noqa: E402
from optcal.kinematics.forward_kinematics import fk  # noqa: E402
from optcal.planners.design.design_bound import d_efficiency, d_optimal_bound  # noqa: E402
from optcal.planners.design.design_criteria import information_matrix  # noqa: E402
from optcal.planners.design.fedorov_exchange import exchange  # noqa: E402
from optcal.planners.design.greedy_design import greedy, random_design  # noqa: E402
from optcal.planners.design.relaxation_rounding import round_relaxation  # noqa: E402
from optcal.planners.plan.plan_design import design_problem  # noqa: E402
from optcal.planners.plan.plan_settings import plan_settings  # noqa: E402
from optcal.planners.pool.candidates import candidate_pool  # noqa: E402
from optcal.planners.pool.paper_recipe import corner_poses  # noqa: E402
from optcal.planners.pool.shared_workspace import shared_workspace  # noqa: E402
from optcal.planners.reachability.measurer import measurer_reachability  # noqa: E402
from optcal.planners.reachability.numeric_ik import numeric_reachability  # noqa: E402

K = 30


def main() -> None:
    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    chain, arm = setup.chain, setup.measurer
    q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, 1000, plan_settings(setup).joint_margin_rad, seed=9)
    T = setup.base.T_nominal @ fk(chain, q) @ setup.tool.T_nominal
    t = time.perf_counter()
    numeric_reachability(arm, T, arm.lower_rad, arm.upper_rad, plan_settings(setup).measurer_margin_rad)
    numeric_rate = 1000 / (time.perf_counter() - t)
    print(
        f"numeric IK baseline (8 seeds, batched projected Levenberg-Marquardt): {numeric_rate:.0f} targets/s"
    )
    print(
        f"{'pool':>7} {'IK targets/s':>13} {'x numeric':>10} {'workspace cand/s':>17} {'feasible':>9}"
        f" {'greedy s':>9} {'+exch s':>8} {'bound s':>8} {'+round s':>9} {'bound kind':<30} {'D-eff greedy':>12}"
        f" {'+exchange':>10} {'+rounding':>10} {'random':>7} {'recipe':>7}"
    )
    corners = corner_poses(chain.lower_rad, chain.upper_rad, np.deg2rad(5.0))
    for n in (2000, 20000, 200000):
        q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, n, plan_settings(setup).joint_margin_rad, seed=0)
        T = setup.base.T_nominal @ fk(chain, q) @ setup.tool.T_nominal
        ik_s = []
        for _ in range(3):  # best of 3: a shared machine's other load only slows a run down
            t = time.perf_counter()
            measurer_reachability(arm, T, arm.lower_rad, arm.upper_rad, plan_settings(setup).measurer_margin_rad)
            ik_s.append(time.perf_counter() - t)
        ik_rate = n / min(ik_s)
        t = time.perf_counter()
        feas = shared_workspace(setup, q)
        ws_rate = n / (time.perf_counter() - t)
        ok = np.flatnonzero(feas.ok)
        problem = design_problem(setup, q[ok])
        est = np.flatnonzero(analyse_identifiability(problem).estimated)
        blocks = problem.pose_jacobians(problem.zero())[:, :, est]
        t = time.perf_counter()
        g = greedy(blocks, K)
        t_greedy = time.perf_counter() - t
        t = time.perf_counter()
        gx = exchange(blocks, g)
        t_exchange = time.perf_counter() - t
        t = time.perf_counter()
        bound = d_optimal_bound(blocks, K)
        t_bound = time.perf_counter() - t
        t = time.perf_counter()
        gr = round_relaxation(blocks, bound.weights, gx)
        t_round = time.perf_counter() - t
        m = est.size

        def eff(idx, b=blocks, bound=bound, m=m):
            return d_efficiency(np.linalg.slogdet(information_matrix(b, idx))[1], bound, m)

        rnd = np.mean([eff(random_design(ok.size, K, s)) for s in range(5)])
        cok = shared_workspace(setup, corners).ok
        cp = design_problem(setup, corners[cok])
        cblocks = cp.pose_jacobians(cp.zero())[:, :, est]
        k_c = int(cok.sum())
        b_c = d_optimal_bound(blocks, k_c, gap_tol=1e-3)
        recipe = d_efficiency(np.linalg.slogdet(information_matrix(cblocks, np.arange(k_c)))[1], b_c, m)
        print(
            f"{n:7d} {ik_rate:13.0f} {ik_rate / numeric_rate:10.0f} {ws_rate:17.0f} {ok.size:9d}"
            f" {t_greedy:9.2f} {t_exchange:8.2f} {t_bound:8.2f} {t_round:9.2f} {bound.kind[:30]:<30} {eff(g):12.4f}"
            f" {eff(gx):10.4f} {eff(gr):10.4f} {rnd:7.3f} {recipe:7.3f}"
        )
    print(
        f"(recipe: the {k_c} feasible corners of the 64, against the bound for {k_c} poses; random: mean of 5)"
    )


if __name__ == "__main__":
    main()
