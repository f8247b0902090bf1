"""Identified joint compliances out: the JSON section, ``compliance.csv``, ``compliance.yaml``.

A compliance ``c`` is the joint's deflection per unit of applied torque in
``t = q + dq + c·tau`` (:mod:`optcal.statics.joint_torque`); the stiffness is ``1/c``.
Units at the edges: deg/(N·m) and N·m/deg (a prismatic joint: mm/N and N/mm);
the YAML also gives SI (rad/(N·m), N·m/rad; m/N, N/m) for a controller.

URDF ``<dynamics damping friction>`` is not a stiffness, so the calibrated
model's compliances go in ``compliance.yaml`` beside ``calibrated.urdf``.
"""

from __future__ import annotations

import csv
import io
from typing import TYPE_CHECKING

import numpy as np

from optcal.files.float_text import yaml_float
from optcal.files.json_document import JsonObject
from optcal.files.measurement_file import format_float
from optcal.results.joint_compliance import JointCompliance, compliance_section, compliances_at

if TYPE_CHECKING:  # a type only: the summaries import this module where no calibration is made
    from optcal.results.calibration_result import CalibrationResult

__all__ = [
    "JointCompliance",
    "compliance_csv",
    "compliance_json",
    "compliance_lines",
    "compliance_yaml",
    "joint_compliances",
    "loaded_deflections",
]


def joint_compliances(result: CalibrationResult) -> list[JointCompliance]:
    """The compliances of ``result``, chain order (empty without ``[model] compliance``)."""
    return compliances_at(result.problem.parameters, result.x, result.std, result.identifiability)


def compliance_json(result: CalibrationResult) -> JsonObject:
    """``joint -> {value_deg_per_Nm, std_deg_per_Nm, stiffness_Nm_per_deg, identifiable, determined_by}``
    (``mm_per_N`` and ``N_per_mm`` for a prismatic joint)."""
    return compliance_section(result.problem.parameters, result.x, result.std, result.identifiability)


def compliance_csv(result: CalibrationResult) -> str:
    """CSV ``joint, compliance_deg_per_Nm, std_deg_per_Nm, stiffness_Nm_per_deg, determined_by``
    (a prismatic joint's row in mm/N and N/mm, named in a ``unit`` column; empty = undetermined or infinite)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(
        ["joint", "compliance_deg_per_Nm", "std_deg_per_Nm", "stiffness_Nm_per_deg", "determined_by", "unit"]
    )
    for c in joint_compliances(result):
        cells = [c.compliance_display, c.std_display, c.stiffness_display]
        w.writerow(
            [
                c.joint,
                *("" if not np.isfinite(v) else format_float(v) for v in cells),
                c.determined_by,
                c.unit,
            ]
        )
    return out.getvalue()


def compliance_yaml(result: CalibrationResult, urdf_name: str = "calibrated.urdf") -> str:
    """YAML of the compliances beside ``calibrated.urdf`` (SI and display units; null = undetermined)."""

    def num(v: float) -> str:
        return "null" if not np.isfinite(v) else yaml_float(v)

    lines = [
        f"# joint compliances of {urdf_name}, identified by optcal: t = q + dq + c * tau,",
        "# tau = J^T w the joint torque of the wrench w applied to the tool; stiffness = 1 / c.",
        "# (URDF <dynamics> holds damping and friction, not stiffness: hence this file.)",
        "joints:",
    ]
    for c in joint_compliances(result):
        si_c, si_k = ("m_per_N", "N_per_m") if c.prismatic else ("rad_per_Nm", "Nm_per_rad")
        unit, stiff = ("mm_per_N", "N_per_mm") if c.prismatic else ("deg_per_Nm", "Nm_per_deg")
        lines += [
            f"  {c.joint}:",
            f"    compliance_{si_c}: {num(c.compliance_si)}",
            f"    std_{si_c}: {num(c.std_si)}",
            f"    stiffness_{si_k}: {num(c.stiffness_si)}",
            f"    compliance_{unit}: {num(c.compliance_display)}",
            f"    std_{unit}: {num(c.std_display)}",
            f"    stiffness_{stiff}: {num(c.stiffness_display)}",
            f"    determined_by: {c.determined_by}",
        ]
    return "\n".join(lines) + "\n"


def compliance_lines(result: CalibrationResult) -> list[str]:
    """Summary lines: each joint's compliance ± std and stiffness (none without compliances)."""
    rows = joint_compliances(result)
    if not rows:
        return []
    p = result.problem
    lines = [f"Joint compliances c (t = q + dq + c·tau; {p.n_loaded} loaded poses), stiffness 1/c:"]
    width = max(6, *(len(c.joint) for c in rows))
    for c in rows:
        if c.determined_by == "convention" or not np.isfinite(c.std_display):
            lines.append(f"  {c.joint:<{width}} held at 0 by convention: not identifiable from these loads")
            continue
        note = "" if c.determined_by == "data" else f"  ({c.determined_by})"
        stiff = "inf" if not np.isfinite(c.stiffness_display) else f"{c.stiffness_display:.4g}"
        stiff += f" {c.stiffness_unit}"
        if abs(c.compliance_display) < 2.0 * c.std_display:
            stiff += " (c within 2σ of 0: stiffness not resolved)"
        lines.append(
            f"  {c.joint:<{width}} {c.compliance_display:+.4e} ± {c.std_display:.2e} {c.unit}"
            f"   stiffness {stiff}{note}"
        )
    return lines


def loaded_deflections(result: CalibrationResult) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """``(labels, deflection_mm, residual_after_mm)`` of the loaded poses.

    ``deflection_mm`` (k,): how far the calibrated compliance moves each loaded pose's tool
    point (the calibrated model against the same model made rigid) [mm]: what a rigid
    model would leave unexplained. ``residual_after_mm`` (k,): the calibrated model's
    position residual there [mm]. Empty without compliances or loads.
    """
    p = result.problem
    comp = p.parameters.group_indices("compliance")
    loaded = np.flatnonzero(np.any(p.tau_Nm != 0.0, axis=1)) if comp.size else np.array([], dtype=int)
    if not loaded.size:
        return (), np.zeros(0), np.zeros(0)
    rigid = result.x.copy()
    rigid[comp] = 0.0
    d = p.predict(result.x)[loaded, :3, 3] - p.predict(rigid)[loaded, :3, 3]
    labels = tuple(p.pose_labels[i] for i in loaded)
    return labels, 1000.0 * np.linalg.norm(d, axis=1), result.after.position_mm[loaded]
