"""Choosing measurement poses: candidates, feasibility, selection (built on optcal's problem)."""

from __future__ import annotations

from .paper_recipe import corner_poses

__all__ = ["corner_poses"]
