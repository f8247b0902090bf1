"""Shared fixtures, and one BLAS thread for the whole run (2-core machines oversubscribe otherwise)."""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# no design stored on disk across runs (planners/design/design_store.py): every test computes its own
# (tests/test_design_store.py turns it on in a folder of its own)
os.environ["OPTCAL_CACHE"] = "off"
# parallel test workers keep every core busy: optcal's own forked calls (optcal/forked_calls.py) would
# only oversubscribe them; the tests of the forked paths set the cores they need
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("OPTCAL_CORES", "1")

import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from tests.helpers import leg_setup  # noqa: E402

threadpool_limits(1)  # numpy may already be loaded by a plugin: limit its pools too


@pytest.fixture
def setup():
    return leg_setup()


@pytest.fixture(autouse=True)
def _fresh_designs():
    """Each test starts with no remembered design (planners/design/design_memo.py): a test that
    patches the planner's internals computes with them, not an earlier test's stored result."""
    from optcal.planners.design import design_memo

    design_memo.clear()


# The longest work is handed out first: with two workers, a long module scheduled last (the
# session modules sort late) leaves one worker running it alone at the end.
_LONG_UNGROUPED = ("test_corner_recipe_honesty.py", "test_statistics.py")  # (the first: in the slow set)


def pytest_collection_modifyitems(config, items):
    """Modules grouped on one worker (``xdist_group``: a costly module fixture) and the longest
    ungrouped ones first, each in file order (the sort is stable); the same order on every worker."""

    def rank(item) -> int:
        return 0 if item.get_closest_marker("xdist_group") or item.path.name in _LONG_UNGROUPED else 1

    items.sort(key=rank)
