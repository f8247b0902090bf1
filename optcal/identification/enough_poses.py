"""Enough poses? The rank the model can reach, and the error that says what the poses lack.

The model's best rank is that of the data Jacobian at random poses within the joint
limits (:func:`generic_rank`). Poses that determine fewer directions are refused
(:func:`require_enough_poses`) with the fix that helps: *more poses* when there are
fewer than the rank needs, else the poses are **degenerate** (more like them will
not help): the message names the directions they leave undetermined beyond the
model's own (the datum's) and the joints that hardly move.
"""

from __future__ import annotations

import math

import numpy as np

from optcal.errors import IdentifiabilityError
from optcal.identification.excitation import joint_excitation
from optcal.identification.identifiability import Identifiability, analyse_identifiability, numerical_rank
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import r_factor

__all__ = ["STILL_FRACTION", "generic_rank", "require_enough_poses"]

STILL_FRACTION = 0.01  # a joint moving over less of its range than this "hardly moves"


def _design(problem: IdentificationProblem, seed: int) -> IdentificationProblem:
    """The problem at random poses within the joint limits, unmeasured (the model's best design)."""
    rng = np.random.default_rng(seed)
    chain = problem.chain
    n_poses = max(4 * math.ceil(problem.n_parameters / problem.rows_per_pose), 24, 12 * problem.n_sessions)
    q = rng.uniform(chain.lower_rad, chain.upper_rad, size=(n_poses, chain.n_joints))
    return problem.replace(
        q_rad=q,
        T_world_tool_measured=None,
        p_markers_measured=None,
        pose_labels=None,
        wrench=None,
        session_index=np.arange(n_poses) % problem.n_sessions if problem.session_names else None,
    )


def generic_rank(problem: IdentificationProblem, seed: int = 0) -> int:
    """Rank of the data Jacobian at random poses within the joint limits (the model's best),
    without the compliance columns: their directions are the loads' to determine, and named
    where they do not."""
    design = _design(problem, seed)
    rigid = np.setdiff1d(np.arange(problem.n_parameters), problem.parameters.group_indices("compliance"))
    return numerical_rank(r_factor(design.data_jacobian(design.zero())[:, rigid]))[0]


def _degenerate_words(problem: IdentificationProblem, ident: Identifiability) -> str:
    """What degenerate poses lack: the directions beyond the model's own, the joints that hardly move."""
    own = {s.split(" ≡ ")[0] for s in analyse_identifiability(_design(problem, 0)).unidentifiable}
    extra = [s for s in ident.unidentifiable if s.split(" ≡ ")[0] not in own]
    still = [j for j, f in zip(problem.chain.joint_names, joint_excitation(problem.chain, problem.q_rad), strict=True)
             if f < STILL_FRACTION]
    words = []
    if extra:
        words.append("undetermined: " + "; ".join(extra[:4]) + (f"; and {len(extra) - 4} more" if len(extra) > 4 else ""))
    if still:
        words.append(f"{', '.join(still)} hardly move{'s' if len(still) == 1 else ''} (under {100 * STILL_FRACTION:g} % of the range)")
    return ("; " + "; ".join(words)) if words else ""


def require_enough_poses(problem: IdentificationProblem, ident: Identifiability, generic_rank: int) -> None:
    """Raise when the poses determine fewer directions than the model can identify (see the module docstring)."""
    rpp = problem.rows_per_pose
    needed = generic_rank // rpp + 1
    rank = ident.rank
    comp = problem.parameters.group_indices("compliance")
    if comp.size:  # the loads' directions are judged (and named) separately: the rigid model's rank
        rigid = np.setdiff1d(np.arange(problem.n_parameters), comp)
        rank = numerical_rank(r_factor(problem.data_jacobian(problem.zero())[:, rigid]))[0]
    kind = "full-pose" if rpp == 6 else "position-only"
    useful = "30-64" if rpp == 6 else "40-80"
    if problem.n_poses < needed:
        raise IdentifiabilityError(
            f"too few poses: {problem.n_poses} pose(s) determine {rank} of the {generic_rank} parameter directions "
            f"this model can identify from {kind} data; measure at least {needed} poses spread over the joint "
            f"ranges ({useful} for useful precision)"
        )
    if rank < generic_rank:
        raise IdentifiabilityError(
            f"degenerate poses: {problem.n_poses} poses determine {rank} of the {generic_rank} parameter directions "
            f"this model can identify from {kind} data, and more poses like them will not help"
            f"{_degenerate_words(problem, ident)}; measure poses of other kinds, spread over every joint's range "
            f"({useful} poses for useful precision), or give priors on what these cannot determine"
        )
