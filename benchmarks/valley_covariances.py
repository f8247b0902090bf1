"""Benchmark of the two-step's honesty over corner-recipe placements (the valley covariances), this tree against a base commit.

The work of ``tests/test_corner_recipe_honesty.py``: ``--placements`` (default 1000)
placements of issue 19's corner recipe (:func:`tests.helpers.corner_placements`, drawn before
the clock starts), then :func:`tests.helpers.two_step_fast_paths`: the fixed points from a
first-order start, their first-order covariances and the valley covariances
(:func:`optcal.solvers.two_step_valley.valley_covariances`, ~90 % of the time). It runs in a
fresh process per tree, optcal from that tree: this checkout (``new``) and a git worktree of
``--base`` (``old``, default ``b1e239d``: main before this round), alternating over
``--repeats`` (the fastest printed), with whether the two gave the same estimates, stds and
found flags bit for bit, and the test's statistic (the largest ``|rms(error / std) - 1|``).

Run: ``.venv/bin/python benchmarks/valley_covariances.py [--base REF] [--repeats 2] [--placements 1000]``
(pin BLAS threads: ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from seed_solves import fastest, old_and_new, old_new_parser, print_ratio  # noqa: E402  (this checkout against a base, alternating)

_CHILD = r"""
import hashlib, json, sys, time
tree = sys.argv[1]
sys.path.insert(0, tree)
import numpy as np
import optcal
from optcal.identification.identifiability import analyse_identifiability
sys.path.insert(0, sys.argv[3])  # tests.helpers of this checkout (the same in both trees)
from tests.helpers import corner_placements, two_step_fast_paths
setup, problem, q_rad, x_true, T_true, y = corner_placements(range(int(sys.argv[2])))
own = np.flatnonzero(analyse_identifiability(problem).estimated)
t0, c0 = time.perf_counter(), time.process_time()
X, std_first, std, found = two_step_fast_paths(problem, q_rad, x_true, T_true, y, own)
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
digest = hashlib.sha1()
for v in (X, std_first, std, found):
    digest.update(np.asarray(v, dtype=float).tobytes())
z = (X - x_true)[found][:, own] / std[found]
rms = np.sqrt(np.mean(np.square(z), axis=0))
print(json.dumps({"seconds": seconds, "cpu": cpu, "digest": digest.hexdigest(), "found": int(found.sum()),
                  "worst": float(np.max(np.abs(rms - 1.0))), "optcal": optcal.__file__}))
"""


def main(argv=None) -> None:
    ap = old_new_parser(__doc__, "b1e239d", 2)
    ap.add_argument("--placements", type=int, default=1000, help="corner-recipe placements")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    runs = old_and_new(_CHILD, args.base, args.repeats, str(args.placements), str(ROOT))
    best, same = fastest(runs)
    print(f"{args.placements} placements {'wall s':>8} {'cpu s':>8} {'found':>6} {'max |rms - 1|':>14}")
    for name in ("old", "new"):
        r = best[name]
        print(f"{name:>21} {r['seconds']:>8.2f} {r['cpu']:>8.2f} {r['found']:>6} {r['worst']:>14.4f}")
    print_ratio(best, same)


if __name__ == "__main__":
    main()
