"""Choosing measurement poses: candidates, feasibility, selection (built on optcal's problem).

The quick call is :func:`plan_session`; its parts are importable from their
modules (``planners.selection``, ``planners.design_bound``, ``planners.workspace``, …).
"""

from __future__ import annotations

from .paper_recipe import corner_poses
from .session_plan import SessionPlan, plan_session

__all__ = ["SessionPlan", "corner_poses", "plan_session"]
