"""Shared fixtures, and one BLAS thread for the whole run (2-core machines oversubscribe otherwise)."""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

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
