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

With ``--against REF [--repeats 7]`` (issue 28) instead: the feasible pool of the example setup
(20000 candidates: ``feasible_pool``, its memo cleared) and the measurer's reachability of its
targets alone, in fresh processes of this tree and of a git worktree of REF (its own
``planners/``, as scripts/output_identity.py runs them), alternating old and new, one BLAS thread,
``OPTCAL_CACHE=off``; per step the best and median CPU and wall time of 3 calls a process, old,
new and old / new, the load average, and whether both trees gave the same pool bit for bit.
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


_POOL_PROBE = """
import hashlib, json, time
import numpy as np
from optcal.files.setup_file import read_setup_file
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import inverse_transform
from optcal.planners.design import design_memo
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.pool.candidates import candidate_pool
from optcal.planners.pool.feasible_pool import feasible_pool
from optcal.planners.reachability.measurer import measurer_reachability
setup = read_setup_file("examples/setup.toml")
chain, plan, arm = setup.chain, plan_settings(setup), setup.planning_measurer()
q, _ = candidate_pool(chain.lower_rad, chain.upper_rad, 20000, plan.joint_margin_rad, 0)
T_world_base, T_foot_tool = setup.planning_frames()
T = T_world_base @ fk(chain, q) @ T_foot_tool @ inverse_transform(plan.T_flange_tcp)
def pool():
    design_memo.clear()
    return feasible_pool(setup, 20000, 0)
def reach():
    return measurer_reachability(arm, T, arm.lower_rad, arm.upper_rad, margin_rad=plan.measurer_margin_rad)[0]
out = {}
for name, f in (("feasible pool (20000 candidates)", pool), ("reachability alone", reach)):
    times = []
    for _ in range(3):
        c, t = time.process_time(), time.perf_counter()
        r = f()
        times.append((time.perf_counter() - t, time.process_time() - c))
    out[name] = times
f = pool().feasibility
h = hashlib.sha256()
for a in (f.ok, f.q_measurer_rad, f.measurer_margin_rad, f.clearance_m, f.reason):
    h.update(np.ascontiguousarray(a).tobytes())
out["digest"] = h.hexdigest()
print(json.dumps(out))
"""


def _pool_times(tree: Path) -> dict:
    import json
    import os
    import subprocess

    sys.path.insert(0, str(ROOT / "scripts"))
    from output_identity import TREE_FOLDERS

    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "OPTCAL_CACHE": "off"}
    done = subprocess.run([sys.executable, "-c", TREE_FOLDERS + _POOL_PROBE, str(tree)], cwd=tree, env=env,
                          check=True, capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


def against(ref: str, repeats: int) -> None:
    """The feasible pool, this tree against a worktree of ``ref`` (see the module docstring)."""
    import os
    import statistics
    import subprocess

    base = ROOT / "benchmarks" / "out" / "plan_against"
    if base.exists():
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    base.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), ref], cwd=ROOT, check=True)
    load = os.getloadavg()[0]
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    try:
        for i in range(repeats):
            for tree in ("old", "new") if i % 2 == 0 else ("new", "old"):
                runs[tree].append(_pool_times(base if tree == "old" else ROOT))
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=True)
    print(f"== feasible pool: {ref} (old) against this tree (new), {repeats} processes each, 3 calls a process ==")
    print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    print(f"{'step':<34} {'':>6} {'old wall':>9} {'new wall':>9} {'ratio':>6} {'old CPU':>8} {'new CPU':>8} {'ratio':>6}")
    for step in (k for k in runs["new"][0] if k != "digest"):
        for label, pick in (("best", min), ("median", statistics.median)):
            old, new = ([pick(t[j] for r in runs[tree] for t in r[step]) for j in (0, 1)] for tree in ("old", "new"))
            print(f"{step if label == 'best' else '':<34} {label:>6} {old[0]:9.3f} {new[0]:9.3f} {old[0] / new[0]:6.2f}"
                  f" {old[1]:8.3f} {new[1]:8.3f} {old[1] / new[1]:6.2f}")
    digests = {r["digest"] for tree in runs.values() for r in tree}
    print("the same pool in both trees, bit for bit:", "yes" if len(digests) == 1 else "NO")


if __name__ == "__main__":
    import argparse

    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("--against", metavar="REF", help="time the feasible pool against this commit instead")
    cli.add_argument("--repeats", type=int, default=7, help="processes of each tree (with --against)")
    given = cli.parse_args()
    main() if given.against is None else against(given.against, given.repeats)
