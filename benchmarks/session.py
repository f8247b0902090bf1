"""The session check and order on the example setup (30 poses, pool 2e4), in one run.

Prints:
- moves checked per second (every pair of the session's nodes, each checked at
  <= 1 deg with the closed-form IK tracked along it), and waypoints per second;
- the session time of the time-optimised order (``optcal plan``) against
  today's order (nearest neighbour + 2-opt on joint travel,
  :func:`optcal.planners.session.travel_order.travel_order`) and a pure nearest neighbour on
  joint travel, all timed on the same move model (moves that are infeasible
  directly take their quickest chain of feasible moves) and with the same dwell;
- how many of each order's direct moves are infeasible (the moves that left the
  shared workspace before issue 13).

Run: ``.venv/bin/python benchmarks/session.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.files.setup_file import load_setup  # noqa: E402
from optcal.planners.plan.session_plan import plan_session  # noqa: E402
from optcal.planners.session.session_chaining import _arm, _moves, session_settings_of  # noqa: E402
from optcal.planners.session.session_order import session_order, tour_time  # noqa: E402
from optcal.planners.session.transition_check import pose_states  # noqa: E402
from optcal.planners.session.travel_order import travel_order  # noqa: E402


def _nearest_neighbour(q: np.ndarray, start: np.ndarray) -> np.ndarray:
    left, order, here = list(range(q.shape[0])), [], start
    while left:
        j = left.pop(int(np.argmin(np.abs(q[left] - here).max(axis=1))))
        order.append(j)
        here = q[j]
    return np.array(order)


def main() -> None:
    setup = load_setup(ROOT / "examples" / "setup.toml")
    settings = session_settings_of(setup)
    t = time.perf_counter()
    plan = plan_session(setup, 30, session=True)
    print(f"plan_session(30 poses, pool 20000, session=True): {time.perf_counter() - t:.1f} s")
    s = plan.session
    print(
        f"  chaining: {s.transitions_checked} moves checked in {s.check_seconds:.1f} s, "
        f"{len(s.swaps)} swaps, D-efficiency {100 * s.d_efficiency_selected:.2f} % -> "
        f"{100 * s.d_efficiency_session:.2f} % (cost {100 * s.d_efficiency_cost:.3f} points)"
    )
    arm = _arm(setup, settings, s.branch)
    nodes = np.vstack([s.home_rad[None], s.q_rad])
    psi, _, _ = pose_states(arm, nodes)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        D, (i, _, v) = _moves(arm, nodes, psi)
        best = min(best, time.perf_counter() - t)
    print(
        f"check: {i.size} moves in {best:.2f} s = {i.size / best:.0f} moves/s, "
        f"{v.n_points_checked / best:.0f} waypoints/s (best of 3; {v.ok.sum()} feasible, "
        f"mean {v.n_waypoints[v.ok].mean():.0f} waypoints per feasible move)"
    )
    dwell = s.n_poses * settings.dwell_s
    orders = {
        "time-optimised (optcal plan)": session_order(D, nodes.shape[0]).order,
        "travel order (NN + 2-opt on joint travel)": travel_order(s.q_rad, s.home_rad),
        "nearest neighbour on joint travel": _nearest_neighbour(s.q_rad, s.home_rad),
    }
    for name, order in orders.items():
        path = np.concatenate([[0], order + 1, [0]])
        direct_bad = int(np.sum(~np.isfinite(D[path[:-1], path[1:]])))
        total = tour_time(D, order) + dwell
        print(
            f"{name:45s} session {total:7.1f} s ({total / 60:5.1f} min), "
            f"{direct_bad} of {path.size - 1} direct moves infeasible"
        )


if __name__ == "__main__":
    main()
