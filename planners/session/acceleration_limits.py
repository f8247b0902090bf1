"""Joint acceleration limits of a chain [rad/s²]: model data beside its URDF, else the URDF's own.

URDF has no acceleration limit in its specification; robots give them as data:

1. a sidecar ``<urdf stem>.accelerations.toml`` beside the URDF (``joints = [...]``,
   ``acceleration_deg_s2 = [...]``): the built-in iiwa 14 ships one (10 rad/s² per
   joint, the lbr_fri_ros2_stack's MoveIt value; KUKA publishes none);
2. else a joint's ``<limit acceleration="...">`` attribute [rad/s²], which some
   URDF writers add (non-standard; read where present);
3. else none (NaN): the session's settings give it (``[session] acceleration_deg_s2``)
   or a documented default (:mod:`optcal.planners.session.session_settings`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from optcal.errors import ModelError
from optcal.files.units import deg_to_rad
from optcal.kinematics.chain import Chain
from optcal.kinematics.joint_sidecar import joint_sidecar

__all__ = ["model_acceleration_limits"]


def _from_sidecar(chain: Chain) -> dict[str, object] | None:
    """joint name -> deg/s² from ``<stem>.accelerations.toml``, or None when there is no such file."""
    return joint_sidecar(chain, "accelerations", "acceleration_deg_s2")


def _from_urdf(chain: Chain) -> dict[str, float]:
    """joint name -> rad/s² from ``<limit acceleration>`` attributes of the URDF (may be empty)."""
    out: dict[str, float] = {}
    for joint in ET.parse(chain.urdf_path).getroot().iter("joint"):
        limit = joint.find("limit")
        text = None if limit is None else limit.get("acceleration")
        if text is not None:
            try:
                out[str(joint.get("name"))] = float(text)
            except ValueError:
                raise ModelError(
                    f"{chain.urdf_path}: joint '{joint.get('name')}' has <limit acceleration=\"{text}\">, "
                    "not a number [rad/s²]"
                ) from None
    return out


def model_acceleration_limits(chain: Chain) -> np.ndarray:
    """(n_joints,) acceleration limits [rad/s²] from the model data; NaN where the model gives none."""
    sidecar = _from_sidecar(chain)
    given = _from_urdf(chain) if sidecar is None else {k: deg_to_rad(v) for k, v in sidecar.items()
                                                          if isinstance(v, int | float)}
    out = np.full(chain.n_joints, np.nan)
    for k, name in enumerate(chain.joint_names):
        v = given.get(name)
        if v is not None and math.isfinite(v) and v > 0:
            out[k] = float(v)
    return out
