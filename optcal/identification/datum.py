"""Move an estimate along its unidentifiable directions onto optcal's datum.

An offset of the first joint is exactly a rotation of the base about that
joint's axis (``T_robot = P0 Rot(a0, t0 + dq0) … = P0 Rot(a0, dq0) P0^-1 · P0
Rot(a0, t0) …``), an offset of the last joint exactly a rotation of the tool
about its axis. :func:`to_datum` folds such offsets into the frame and sets
them to 0 — the same prediction, in the convention ``lm`` reports in — so that
estimators that land elsewhere on the unidentifiable orbit (the paper's
two-step echoes its start there) can be compared parameter by parameter.
"""

from __future__ import annotations

import numpy as np

from optcal.identification.identifiability import Identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.rigid_motion import frame_error, inverse_transform, log_so3

__all__ = ["to_datum"]


def to_datum(
    problem: IdentificationProblem, ident: Identifiability, x: np.ndarray
) -> tuple[np.ndarray, list[str]]:
    """``(x on the datum, offsets that could not be folded)``; predictions are unchanged."""
    reg, chain = problem.parameters, problem.chain
    x = np.asarray(x, dtype=float).copy()
    T_wb, T_ft = problem.frames(x)
    left = []
    for i, how in enumerate(ident.determined_by):
        p = reg[i]
        if p.group != "offset" or how not in ("convention", "initial guess") or x[i] == 0.0:
            continue
        k = chain.joint_names.index(p.joint)
        groups = {reg[reg.index(n)].group for n in ident.datum_of.get(p.name, [])}
        if k == 0 and groups == {"base"}:
            P0 = chain.placements[0]
            T_wb = T_wb @ P0 @ frame_error(np.zeros(3), chain.axes[0] * x[i]) @ inverse_transform(P0)
        elif k == chain.n_joints - 1 and groups == {"tool"}:
            L = chain.T_last_tip
            T_ft = inverse_transform(L) @ frame_error(np.zeros(3), chain.axes[k] * x[i]) @ L @ T_ft
        else:
            left.append(p.name)
            continue
        x[i] = 0.0
    for group, T0, T in (("base", problem.T_world_base0, T_wb), ("tool", problem.T_foot_tool0, T_ft)):
        E = inverse_transform(T0) @ T
        x[reg.group_indices(group)] = np.concatenate([E[:3, 3], log_so3(E[:3, :3])])
    return x, left
