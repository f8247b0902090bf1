"""The columns of the stacked regression: where each parameter of a registry acts on the model.

The registry names the parameters; the identification problem needs, per group, their
indices (the Jacobian's columns) and what each moves: the joint an offset or a compliance
adds to, the joint placement a geometry error moves and along which local twist, the
marker a marker error moves, the session a base or tool frame belongs to.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from optcal.errors import ArgumentError
from optcal.identification.parameters import FRAME_COMPONENTS, ParameterRegistry
from optcal.kinematics.chain import Chain
from optcal.kinematics.rigid_motion import frame_error

__all__ = ["ParameterColumns", "parameter_columns"]


@dataclass(frozen=True)
class ParameterColumns:
    """Registry indices of each group, with the chain joints and frames they act on.

    Attributes:
        offset: (k,) indices of the joint offsets; offset_joints: (k,) each one's chain joint.
        compliance: (c,) indices of the joint compliances; compliance_joints: (c,) their joints.
        geometry: (g,) indices of the geometry parameters; geometry_joints: (g,) the joint whose
            placement each moves; geometry_twists: (g, 6) each one's local twist ``[v; w]`` at zero error.
        markers: (K, 3) indices of ``marker.<k>.x/y/z``, one row per marker label.
        base, tool: (1 or S, 6) indices of the frame parameters, one row per session that has its own.
    """

    offset: np.ndarray
    offset_joints: np.ndarray
    compliance: np.ndarray
    compliance_joints: np.ndarray
    geometry: np.ndarray
    geometry_joints: np.ndarray
    geometry_twists: np.ndarray
    markers: np.ndarray
    base: np.ndarray
    tool: np.ndarray

    def joint_errors(self, x: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Joint index -> ``(rho, phi)`` of its placement error at parameters ``x``."""
        errors: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for i, k, twist in zip(self.geometry, self.geometry_joints, self.geometry_twists, strict=True):
            rho, phi = errors.setdefault(int(k), (np.zeros(3), np.zeros(3)))
            rho += twist[:3] * x[i]
            phi += twist[3:] * x[i]
        return errors

    def chain_at(self, chain: Chain, x: np.ndarray) -> Chain:
        """``chain`` with the geometry errors of ``x`` folded into its joint placements."""
        if not self.geometry.size:
            return chain
        placements = chain.placements.copy()
        for k, (rho, phi) in self.joint_errors(np.asarray(x, dtype=float)).items():
            placements[k] = placements[k] @ frame_error(rho, phi)
        return dataclasses.replace(chain, placements=placements)


def _joints_of(chain: Chain, parameters: ParameterRegistry, idx: np.ndarray) -> np.ndarray:
    return np.array([chain.joint_names.index(parameters[i].joint) for i in idx], dtype=int)


def _geometry_twists(chain: Chain, parameters: ParameterRegistry, idx: np.ndarray) -> np.ndarray:
    """(g, 6) the local twist direction of each geometry parameter (a ``length`` moves along the link)."""
    twists = np.zeros((len(idx), 6))
    for j, i in enumerate(idx):
        p = parameters[i]
        if p.component == "length":
            M = chain.placements[chain.joint_names.index(p.joint)]
            twists[j, :3] = M[:3, :3].T @ (M[:3, 3] / np.linalg.norm(M[:3, 3]))
        else:
            twists[j, "x y z rx ry rz".split().index(p.component)] = 1.0
    return twists


def _frame_indices(parameters: ParameterRegistry, group: str, session_names: tuple[str, ...]) -> np.ndarray:
    """(1 or S, 6) registry indices of a frame group, one row per session that has its own."""
    idx = parameters.group_indices(group)
    sessions = list(dict.fromkeys(parameters[i].session for i in idx))
    if sessions == [""] and len(idx) == 6:
        return idx[None, :]
    if session_names and sessions == list(session_names) and len(idx) == 6 * len(sessions):
        return np.array([[parameters.index(f"{group}.{s}.{c}") for c in FRAME_COMPONENTS] for s in sessions])
    raise ArgumentError(
        "parameters",
        f"must hold the six {group} parameters, once or once per session "
        f"({', '.join(session_names) or 'one session'})",
    )


def parameter_columns(
    chain: Chain, parameters: ParameterRegistry, marker_labels: tuple[str, ...], session_names: tuple[str, ...]
) -> ParameterColumns:
    """The columns of ``parameters`` on ``chain``, with markers ``marker_labels`` and sessions ``session_names``."""
    markers = np.zeros((len(marker_labels), 3), dtype=int)
    for k, label in enumerate(marker_labels):
        markers[k] = [parameters.index(f"marker.{label}.{c}") for c in "xyz"]
    if parameters.group_indices("marker").size != 3 * len(marker_labels):
        raise ArgumentError("parameters", "must hold marker.<k>.x, y, z for each of marker_labels and no other")
    offset = parameters.group_indices("offset")
    compliance = parameters.group_indices("compliance")
    geometry = parameters.group_indices("geom")
    return ParameterColumns(
        offset=offset,
        offset_joints=_joints_of(chain, parameters, offset),
        compliance=compliance,
        compliance_joints=_joints_of(chain, parameters, compliance),
        geometry=geometry,
        geometry_joints=_joints_of(chain, parameters, geometry),
        geometry_twists=_geometry_twists(chain, parameters, geometry),
        markers=markers,
        base=_frame_indices(parameters, "base", session_names),
        tool=_frame_indices(parameters, "tool", session_names),
    )
