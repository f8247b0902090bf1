"""Joint effort limits of a chain: torque [N·m] (force [N] for a prismatic joint) per joint.

Read from a sidecar ``<urdf stem>.torque_limits.toml`` beside the URDF when there is
one (``joints = [...]``, ``effort_Nm = [...]``: the built-in iiwa 14's data-sheet
limits 320, 320, 176, 176, 110, 40, 40 N·m), else from the URDF's ``<limit effort>``
attributes; a joint without a positive effort is unlimited (inf).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from optcal.kinematics.chain import Chain
from optcal.kinematics.joint_sidecar import joint_sidecar

__all__ = ["effort_limits"]


def _sidecar(chain: Chain) -> dict[str, object] | None:
    return joint_sidecar(chain, "torque_limits", "effort_Nm")


def effort_limits(chain: Chain) -> np.ndarray:
    """(n_joints,) effort limits [N·m; N for a prismatic joint], inf where none is given."""
    given = _sidecar(chain)
    if given is None:
        given = {}
        root = ET.parse(chain.urdf_path).getroot()
        for joint in root.iter("joint"):
            limit = joint.find("limit")
            effort = None if limit is None else limit.get("effort")
            if effort is not None:
                given[joint.get("name", "")] = float(effort)
    out = np.full(chain.n_joints, np.inf)
    for k, name in enumerate(chain.joint_names):
        v = given.get(name)
        if isinstance(v, int | float) and math.isfinite(v) and v > 0:
            out[k] = float(v)
    return out
