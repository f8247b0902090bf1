"""A robot model's per-joint sidecar table: ``<urdf stem>.<kind>.toml`` beside its URDF.

Model data a URDF does not carry (the iiwa's acceleration limits, torque limits)
sit next to it as ``joints = [...]`` and one list of values of the same length
under a key (``acceleration_deg_s2``, ``effort_Nm``).
"""

from __future__ import annotations

import tomllib

from optcal.errors import ModelError
from optcal.kinematics.chain import Chain

__all__ = ["joint_sidecar"]


def joint_sidecar(chain: Chain, kind: str, key: str) -> dict[str, object] | None:
    """joint name -> value from ``<stem>.<kind>.toml``'s ``joints`` and ``key`` lists, or None when
    there is no such file; a :class:`ModelError` naming the file when the lists do not pair up."""
    path = chain.urdf_path.with_name(f"{chain.urdf_path.stem}.{kind}.toml")
    if not path.is_file():
        return None
    table = tomllib.loads(path.read_text(encoding="utf-8"))
    names, values = table.get("joints"), table.get(key)
    if not (isinstance(names, list) and isinstance(values, list) and len(names) == len(values)):
        raise ModelError(f"{path}: needs joints = [...] and {key} = [...] of the same length")
    return {str(n): v for n, v in zip(names, values, strict=True)}
