"""One BLAS thread per process for the command line: faster on the planners' small matrices, and the same numbers on any machine.

OpenBLAS (numpy's and scipy's) splits a matrix product between threads when the
matrices are large enough, and its result then depends on how many threads
share it (another order of the sums): unpinned, ``optcal plan`` on the example
took 6.9 s against 4.6 s pinned on 2 cores (its threads spin beside the forked
workers), and its plan came out in another order with a bound 1e-5 apart. The
command line therefore runs BLAS on one thread unless the user set a thread
count (any of :data:`USER_COUNTS`; OpenBLAS falls back on ``OMP_NUM_THREADS``): the
variables are read when the libraries load, so they are set before numpy is
imported, and forked workers and child processes inherit them. ``OMP_NUM_THREADS``
itself is left alone (torch's own threads follow it). A Python caller that
imported numpy keeps its own choice.
"""

from __future__ import annotations

import os
import sys

__all__ = ["THREAD_VARIABLES", "USER_COUNTS", "one_blas_thread"]

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")  # set to 1
USER_COUNTS = (*THREAD_VARIABLES, "GOTO_NUM_THREADS", "OMP_NUM_THREADS")  # any set: the user's choice stands


def one_blas_thread() -> bool:
    """Set every :data:`THREAD_VARIABLES` to 1 where none of :data:`USER_COUNTS` is set and numpy is not
    loaded yet; whether it did."""
    if "numpy" in sys.modules or any(os.environ.get(name, "").strip() for name in USER_COUNTS):
        return False
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    return True
