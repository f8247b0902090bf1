"""Joint effort limits of a chain: torque [N·m] (force [N] for a prismatic joint) per joint.

Read from a sidecar ``<urdf stem>.torque_limits.toml`` beside the URDF when there is
one (``joints = [...]``, ``effort_Nm = [...]``: the built-in iiwa 14's data-sheet
limits 320, 320, 176, 176, 110, 40, 40 N·m), else from the URDF's ``<limit effort>``
attributes; a joint without a positive effort is unlimited (inf).
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET

import numpy as np

from optcal.errors import ModelError
from optcal.kinematics.chain import Chain

__all__ = ["effort_limits"]


def _sidecar(chain: Chain) -> dict[str, float] | None:
    path = chain.urdf_path.with_name(chain.urdf_path.stem + ".torque_limits.toml")
    if not path.is_file():
        return None
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    names, values = raw.get("joints"), raw.get("effort_Nm")
    if not isinstance(names, list) or not isinstance(values, list) or len(names) != len(values):
        raise ModelError(f"{path}: needs joints = [...] and effort_Nm = [...] of the same length")
    return dict(zip(names, values, strict=True))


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
