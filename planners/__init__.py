"""Choosing measurement poses: candidates, feasibility, selection (built on optcal's problem).

The quick call is :func:`plan_session`; its parts are importable from their
modules (``optcal.planners.design.greedy_design``, ``optcal.planners.design.design_bound``, ``optcal.planners.pool.shared_workspace``, …).
Exports load lazily, so importing one small module (the setup file reads
``optcal.planners.clearance.capsule_clearance``) does not load the whole planner.
"""

from __future__ import annotations

__all__ = ["SessionPlan", "corner_poses", "plan_session"]

_WHERE = {"SessionPlan": "plan.plan_result", "plan_session": "plan.session_plan", "corner_poses": "pool.paper_recipe"}


def __getattr__(name: str) -> object:
    if name in _WHERE:
        from importlib import import_module

        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module 'optcal.planners' has no attribute '{name}'")
