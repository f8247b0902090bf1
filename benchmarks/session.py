"""The runnable session over seeds and placements, and the check's speed, in one run.

Prints:
- for each of three placements of the limb's base (the README's and two others)
  and ``--seeds`` candidate-pool seeds (default 50): how often the chainer
  returns a session for ``--poses`` poses from a pool of ``--pool`` (goal: every
  time; a shorter session, with poses dropped, counts apart), the D-efficiency
  it costs (selected design minus chained session: median and worst), the
  session's move time with the time law (accelerations limited, at rest at
  every measurement) against the speed-only time of the same moves (the model
  before issue 24), and the chaining's wall time;
- the check's rate on the example setup's plan: every pair of its nodes checked
  over the elbow band, moves and waypoints per second (best of 3); the session
  time of the time-optimised order against the travel order (nearest
  neighbour + 2-opt on joint travel) on the same moves.

Run: ``.venv/bin/python benchmarks/session.py [--seeds 50] [--poses 24] [--pool 5000]``; on a shared
machine split it: ``--placement README --first-seed 10 --seeds 10 --no-rate --verbose`` (a line per
seed as it ends), one process per placement.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.app.setup_loading import parse_setup  # noqa: E402
from optcal.errors import OptcalError  # noqa: E402
from optcal.files.setup_file import read_setup_file  # noqa: E402
from optcal.models import default_setup_raw  # noqa: E402
from optcal.planners.plan.session_plan import plan_session  # noqa: E402
from optcal.planners.session.move_graph import move_times  # noqa: E402
from optcal.planners.session.session_arm import session_arm  # noqa: E402
from optcal.planners.session.session_order import session_order, tour_time  # noqa: E402
from optcal.planners.session.session_settings import session_settings_of  # noqa: E402
from optcal.planners.session.travel_order import travel_order  # noqa: E402

PLACEMENTS = {  # the limb's base in the iiwa's frame [m] (the rotation: the README's)
    "README [0.95, 0, 0.55]": [0.95, 0.0, 0.55],
    "left, lower [0.9, 0.12, 0.5]": [0.9, 0.12, 0.5],
    "right, higher [1.0, -0.1, 0.62]": [1.0, -0.1, 0.62],
}


def _setup(xyz):
    raw = default_setup_raw()
    raw["base"] = {"xyz_m": list(xyz), "rpy_rad": [0.0, -1.5708, 0.0]}
    return parse_setup(raw, "<benchmark setup>")


def cost_law(s) -> float:
    """The session's move time with the time law [s]."""
    return float(s.move_time_s.sum())


def _placement(name: str, xyz, seeds: int, poses: int, pool: int, first_seed: int = 0, verbose: bool = False) -> None:
    setup = _setup(xyz)
    full = short = 0
    cost, law, speed, wall, chain, failures = [], [], [], [], [], []
    for seed in range(first_seed, first_seed + seeds):
        t = time.perf_counter()
        try:
            planned = plan_session(setup, poses, pool_size=pool, seed=seed, session=True)
            s = planned.session
        except OptcalError as err:
            failures.append(f"seed {seed}: {' '.join(str(err).split())[:140]}")
            if verbose:
                print(f"  {failures[-1]}", flush=True)
            continue
        wall.append(time.perf_counter() - t)
        chain.append(planned.timings_s.get("session", np.nan))
        if verbose:
            print(f"  seed {seed}: {'shorter' if s.dropped else 'session'}, D-efficiency cost "
                  f"{100 * s.d_efficiency_cost:.2f} points, moves {cost_law(s):.0f} s (speed-only "
                  f"{float(s.move_speed_only_s.sum()):.0f} s), chaining {chain[-1]:.1f} s", flush=True)
        full += not s.dropped
        short += bool(s.dropped)
        cost.append(s.d_efficiency_cost)
        law.append(cost_law(s))
        speed.append(float(s.move_speed_only_s.sum()))
    n = len(cost)
    print(f"{name}: sessions {full + short}/{seeds} ({short} shorter, poses dropped), failures {len(failures)}")
    if n:
        c = 100 * np.array(cost)
        ratio = np.array(law) / np.array(speed)
        print(
            f"  D-efficiency cost of chaining: median {np.median(c):.2f} points, worst {c.max():.2f} points; "
            f"move time with the time law {np.mean(law):.0f} s against {np.mean(speed):.0f} s at the speeds alone "
            f"(ratio median {np.median(ratio):.2f}, worst {ratio.max():.2f}); plan + chain {np.median(wall):.1f} s, "
            f"chaining alone {np.median(chain):.1f} s median per seed (worst {np.max(chain):.1f} s)"
        )
    for line in failures[:5]:
        print(f"  {line}")
    sys.stdout.flush()


def _check_rate() -> None:
    setup = read_setup_file(ROOT / "examples" / "setup.toml")
    settings = session_settings_of(setup)
    s = plan_session(setup, 30, session=True).session
    arm = session_arm(setup, settings, s.branch)
    nodes = np.vstack([s.home_rad[None], s.q_rad])
    psi = np.concatenate([arm.arm.arm_angle(s.measurer_start_rad[None]), s.pose_elbow_rad])  # the session's
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        D, (i, _, v) = move_times(arm, nodes, psi)
        best = min(best, time.perf_counter() - t)
    print(
        f"example, 30 poses: chaining {s.check_seconds:.1f} s ({s.transitions_checked} moves checked); "
        f"all {i.size} pairs over the elbow band in {best:.2f} s = {i.size / best:.0f} moves/s, "
        f"{v.n_points_checked / best:.0f} waypoints/s (best of 3; {int(v.ok.sum())} feasible); session "
        f"{s.total_time_s / 60:.1f} min, moves {s.move_time_s.sum():.0f} s with the time law, "
        f"{s.move_speed_only_s.sum():.0f} s at the speeds alone"
    )
    orders = {
        "time-optimised (optcal plan)": session_order(D, nodes.shape[0]).order,
        "travel order (NN + 2-opt on joint travel)": travel_order(s.q_rad, s.home_rad),
    }
    for name, order in orders.items():  # on the speed-only estimate the order is searched on
        path = np.concatenate([[0], order + 1, [0]])
        bad = int(np.sum(~np.isfinite(D[path[:-1], path[1:]])))
        total = tour_time(D, order) + s.n_poses * settings.dwell_s
        print(f"  {name:45s} session {total / 60:5.1f} min (speed-only moves), {bad} of {path.size - 1} direct "
              "moves infeasible", flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--poses", type=int, default=24)
    parser.add_argument("--pool", type=int, default=5000)
    parser.add_argument("--no-rate", action="store_true", help="skip the check-rate run")
    parser.add_argument("--only-rate", action="store_true", help="the check-rate run alone")
    parser.add_argument("--verbose", action="store_true", help="a line per seed as it ends")
    parser.add_argument("--first-seed", type=int, default=0, help="the first pool seed (default 0)")
    parser.add_argument("--placement", help="only the placements whose name holds this text (default: all three)")
    args = parser.parse_args(argv)
    if not args.no_rate:
        _check_rate()
    if args.only_rate:
        return
    for name, xyz in PLACEMENTS.items():
        if args.placement is None or args.placement in name:
            _placement(name, xyz, args.seeds, args.poses, args.pool, args.first_seed, args.verbose)


if __name__ == "__main__":
    main()
