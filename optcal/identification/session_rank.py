"""How many poses a measuring session needs: the rank its own frames reach, checked before a fit.

With several sessions (:mod:`optcal.identification.sessions`) each session's base frame (and
tool, with ``tool_per_session``) is determined by that session's poses only: a session with
too few, or too poorly spread, poses leaves its frame to the datum rule.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import IdentifiabilityError
from optcal.identification.identifiability import numerical_rank
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import r_factor

if TYPE_CHECKING:
    from optcal.identification.identifiability import Identifiability

__all__ = ["minimum_session_poses", "require_session_poses"]


def minimum_session_poses(problem: IdentificationProblem, seed: int = 0) -> int:
    """The fewest poses one session needs for its own frames to be determined (the others
    measured well): the smallest m for which m random poses in one session (24 in each other)
    reach the rank of a rich design, found numerically on the problem's model."""
    if problem.n_sessions < 2:
        return 1
    rng = np.random.default_rng(seed)
    c = problem.chain
    rich = 24

    def rank(m: int) -> int:
        counts = [m] + [rich] * (problem.n_sessions - 1)
        index = np.repeat(np.arange(problem.n_sessions), counts)
        q = rng.uniform(c.lower_rad, c.upper_rad, size=(index.size, c.n_joints))
        design = problem.replace(
            q_rad=q, T_world_tool_measured=None, p_markers_measured=None, pose_labels=None, session_index=index
        )
        return numerical_rank(r_factor(design.data_jacobian(design.zero())))[0]

    full = rank(rich)
    for m in range(1, rich):
        if rank(m) == full:
            return m
    return rich


def require_session_poses(
    problem: IdentificationProblem, identifiability: Identifiability | None = None
) -> None:
    """Raise :class:`~optcal.errors.IdentifiabilityError` naming a session that has fewer poses
    than its base frame needs, or whose poses leave its frame undetermined."""
    if problem.n_sessions < 2:
        return
    minimum = minimum_session_poses(problem)
    counts = np.bincount(problem.session_index, minlength=problem.n_sessions)
    data = "full-pose" if problem.use_orientation else "position-only"
    frames = "base and tool frames" if problem.tool_per_session else "base frame"
    for s, name in enumerate(problem.session_names):
        if counts[s] < minimum:
            raise IdentifiabilityError(
                f"session '{name}' has {counts[s]} pose(s); its {frames} need at least {minimum} "
                f"({data} data): measure more poses in session {name} or remove its rows"
            )
    if identifiability is None:
        return
    reg = problem.parameters
    for name in problem.session_names:
        own = [i for i, p in enumerate(reg) if p.session == name and not p.is_fixed]
        bad = [reg[i].name for i in own if identifiability.determined_by[i] == "convention"]
        if bad:
            raise IdentifiabilityError(
                f"session '{name}': its poses do not determine {', '.join(bad)}; measure at least "
                f"{minimum} poses spread over the joint ranges in session {name}"
            )
