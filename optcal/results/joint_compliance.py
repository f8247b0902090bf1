"""Joint compliances in an estimate: each joint's ``c`` and stiffness ``1/c`` in SI and display units.

A compliance ``c`` is the joint's deflection per unit of applied torque in
``t = q + dq + c·tau`` (:mod:`optcal.statics.joint_torque`). Read from the estimate's
vector and stds, so the calibration result's JSON and the compliance files
(:mod:`optcal.results.compliance_result`) share one reading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optcal.files.json_document import JsonObject
from optcal.identification.identifiability import Identifiability
from optcal.identification.parameters import ParameterRegistry

__all__ = ["JointCompliance", "compliance_section", "compliances_at"]


@dataclass(frozen=True)
class JointCompliance:
    """One joint's identified compliance.

    Attributes:
        joint: the joint's name.
        prismatic: whether it slides (units m/N and mm/N) rather than turns.
        compliance_si: c [rad/(N·m); m/N]; std_si: its 1-sigma (NaN where undetermined).
        compliance_display, std_display: the same in deg/(N·m) [mm/N].
        unit: ``"deg/(N·m)"`` or ``"mm/N"``.
        determined_by: ``"data"``, ``"prior"``, ``"fixed"`` or ``"convention"`` (held at 0).
    """

    joint: str
    prismatic: bool
    compliance_si: float
    std_si: float
    compliance_display: float
    std_display: float
    unit: str
    determined_by: str

    @property
    def stiffness_si(self) -> float:
        """``1/c`` [N·m/rad; N/m]; inf where c is 0."""
        return float(np.inf) if self.compliance_si == 0.0 else 1.0 / self.compliance_si

    @property
    def stiffness_display(self) -> float:
        """``1/c`` [N·m/deg; N/mm]; inf where c is 0."""
        return float(np.inf) if self.compliance_display == 0.0 else 1.0 / self.compliance_display

    @property
    def stiffness_unit(self) -> str:
        return "N/mm" if self.prismatic else "N·m/deg"


def compliances_at(
    parameters: ParameterRegistry, x: np.ndarray, std: np.ndarray, identifiability: Identifiability
) -> list[JointCompliance]:
    """The compliances in an estimate ``x`` (n,) with stds ``std`` (n,) [SI], chain order
    (empty without compliance parameters)."""
    out = []
    for i in parameters.group_indices("compliance"):
        p = parameters[i]
        out.append(
            JointCompliance(
                p.joint,
                p.kind == "compliance_length",
                float(x[i]),
                float(std[i]),
                float(x[i] * p.to_display),
                float(std[i] * p.to_display),
                p.unit,
                identifiability.determined_by[i],
            )
        )
    return out


def _num(v: float) -> float | None:
    return None if not np.isfinite(v) else float(v)


def compliance_section(
    parameters: ParameterRegistry, x: np.ndarray, std: np.ndarray, identifiability: Identifiability
) -> JsonObject:
    """calibration.json's ``compliance``: ``joint -> {value_deg_per_Nm, std_deg_per_Nm,
    stiffness_Nm_per_deg, identifiable, determined_by}`` (``mm_per_N`` and ``N_per_mm`` for a
    prismatic joint)."""
    doc = {}
    for c in compliances_at(parameters, x, std, identifiability):
        i = parameters.index(f"compliance.{c.joint}")
        unit, stiff = ("mm_per_N", "N_per_mm") if c.prismatic else ("deg_per_Nm", "Nm_per_deg")
        doc[c.joint] = {
            f"value_{unit}": c.compliance_display,
            f"std_{unit}": _num(c.std_display),
            f"stiffness_{stiff}": _num(c.stiffness_display),
            "identifiable": bool(identifiability.identifiable[i]),
            "determined_by": c.determined_by,
        }
    return doc
