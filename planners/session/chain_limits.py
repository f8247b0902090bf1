"""What a chain of moves runs into: the home pose inside the limb's limits, the settings that would widen the shared workspace.

Shared by the chainer (:mod:`.session_chaining`) and the check of a given list
(:mod:`.session_check`): a home pose outside the limb's limits is refused naming
the joint, the value and the limits; a session that does not chain suggests
the settings that would widen the shared workspace, never one already at its
limit (``clearance_mm = 0``, ``measurer_margin_deg = 0``, an elbow band of 0).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.files.units import rad_to_deg
from optcal.planners.plan.plan_settings import plan_settings

__all__ = ["check_home", "widen_hint"]


def check_home(setup: Setup, home_rad: npt.ArrayLike | None) -> np.ndarray | None:
    """The home pose (n,) [rad] checked inside the limb's limits (None passes through)."""
    if home_rad is None:
        return None
    h = np.asarray(home_rad, dtype=float)
    lo, hi = setup.chain.lower_rad, setup.chain.upper_rad
    out = np.flatnonzero((h < lo - 1e-12) | (h > hi + 1e-12))
    if out.size:
        j = int(out[0])
        name = setup.chain.joint_names[j]
        raise SetupError(
            f"{setup.path}: [plan] home_deg.{name} = {rad_to_deg(h[j]):g} is outside the joint limits "
            f"[{rad_to_deg(lo[j]):g}, {rad_to_deg(hi[j]):g}] deg; give a home pose inside them"
        )
    return h


def widen_hint(setup: Setup) -> str:
    """The settings that would widen the shared workspace, leaving out those already at their limit."""
    p = plan_settings(setup)
    keys = [k for k, v in (("clearance_mm", p.clearance_m), ("measurer_margin_deg", p.measurer_margin_rad)) if v > 0]
    band = (setup.raw.get("session") or {}).get("elbow_band_deg")
    if band is None or band > 0:
        keys.append("[session] elbow_band_deg")
    return ("lower " + ", ".join(keys) + " (the shared workspace)") if keys else "move the limb's base ([base] xyz_m)"
