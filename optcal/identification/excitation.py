"""How much each joint moved in the data, and the warning before a geometry fit it cannot carry.

A joint that moves over a small fraction of its range barely excites its own
geometry errors (the placement after it is then nearly a constant frame, which
the neighbours absorb): ``lengths`` and ``full`` fits run away on it, with
large, correlated errors. The fraction is ``(max q - min q) / (upper - lower)``
over the poses (a joint with infinite limits: over one turn, or 1 m).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from optcal.files.setup_file import Setup
    from optcal.kinematics.chain import Chain

__all__ = ["MIN_FRACTION", "excitation_warnings", "joint_excitation"]

MIN_FRACTION = 0.05  # below this fraction of its range a joint is "too little excited"


def joint_excitation(chain: Chain, q_rad: npt.ArrayLike) -> np.ndarray:
    """(n_joints,) fraction of each joint's range the poses ``q_rad`` (N, n_joints) cover."""
    q = np.asarray(q_rad, dtype=float)
    span = np.ptp(q, axis=0)
    full = np.asarray(chain.upper_rad, float) - np.asarray(chain.lower_rad, float)
    turn = np.where(chain.prismatic, 1.0, 2 * np.pi)
    full = np.where(np.isfinite(full) & (full > 0), full, turn)
    return span / full


def excitation_warnings(setup: Setup, q_rad: np.ndarray) -> list[str]:
    """One sentence per joint too little excited for the setup's geometry level (none at ``offsets``)."""
    reg = setup.parameters
    geom_joints = {p.joint for p in reg if p.group == "geom"}
    if not geom_joints:
        return []
    fraction = joint_excitation(setup.chain, q_rad)
    out = []
    for k, joint in enumerate(setup.chain.joint_names):
        if joint in geom_joints and fraction[k] < MIN_FRACTION:
            out.append(
                f"joint {joint} moves over {100 * fraction[k]:.2g} % of its range in the data, too little "
                f"for its geometry errors (geom.{joint}.*): measure poses spread over its range, or set "
                '[model] geometry_prior_mm and geometry_prior_deg, or geometry = "offsets"'
            )
    return out
