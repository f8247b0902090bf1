"""The calibrated model out: ``offsets.csv`` and ``controller_offsets.yaml`` for a controller, ``calibrated.urdf``.

``calibrated.urdf`` is a kinematic URDF of the calibrated chain: a root link
for the measuring arm's base (``world``), the calibrated base as a fixed
joint, each joint's offset folded into its origin (``origin · Rot(axis, dq)``, or
``origin · Trans(axis · dq)`` for a prismatic joint, which stays prismatic), so the
joint variable is the encoder reading q, and the calibrated tool as a
fixed joint to a ``tool`` link. Joint limits are kept as given (in encoder
terms). Visual and collision geometry are not carried over.
"""

from __future__ import annotations

import csv
import io
import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.files.float_text import yaml_float
from optcal.files.measurement_file import format_float
from optcal.files.units import transform_to_xyz_rpy
from optcal.kinematics.chain import Chain
from optcal.kinematics.rigid_motion import exp_so3
from optcal.results.calibration_result import CalibrationResult

__all__ = ["calibrated_urdf", "controller_offsets_yaml", "offsets_csv"]


def offsets_csv(result: CalibrationResult) -> str:
    """CSV ``joint, offset_deg, std_deg, determined_by`` (t = q + offset; empty std = undetermined).

    A chain with prismatic joints gets two more columns, ``offset_mm, std_mm``, filled on
    their rows (the deg columns are then empty there, and the reverse on revolute rows).
    """
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    reg = result.problem.parameters
    idx = reg.group_indices("offset")
    slides = any(reg[i].kind == "length" for i in idx)
    w.writerow(
        ["joint", "offset_deg", "std_deg", "determined_by"] + (["offset_mm", "std_mm"] if slides else [])
    )
    for i in idx:
        std = result.std[i]
        shown = [
            format_float(result.x[i] * reg[i].to_display),
            format_float(std * reg[i].to_display) if np.isfinite(std) else "",
        ]
        angle = reg[i].kind == "angle"
        row = [reg[i].joint, *(shown if angle else ["", ""]), result.identifiability.determined_by[i]]
        w.writerow(row + ((["", ""] if angle else shown) if slides else []))
    return out.getvalue()


def controller_offsets_yaml(result: CalibrationResult) -> str:
    """``controller_offsets.yaml``: each joint's encoder offset as a controller configuration takes it.

    SI values (rad; m for a prismatic joint) under ``joint_offsets`` (a flat map joint -> dq, for a
    parameter file) and per joint with its type, the value in deg (mm), its std (null: not determined)
    and what determined it. The sign convention is spelled out in the file: ``t = q + dq``.
    """

    def num(v: float) -> str:
        return "null" if not np.isfinite(v) else yaml_float(v)

    reg = result.problem.parameters
    idx = reg.group_indices("offset")
    determined = result.identifiability.determined_by
    lines = [
        "# encoder offsets identified by optcal (calibration.json), per joint of the calibrated chain.",
        "# Convention: t = q + dq. q is the encoder reading, t the joint's true position (the calibrated",
        "# model's joint variable), dq the offset below. A controller that reports q corrects it to q + dq;",
        "# to put the joint at a true position t, command the encoder value q = t - dq. ros2_control's",
        "# SimpleTransmission computes joint = actuator / reduction + offset: add dq to each joint's",
        "# <offset> (on top of the offset it applied while the data were recorded).",
        "# determined_by: convention = not identifiable from the data, held at 0 (its effect is in the",
        "# base or tool frame): write 0, do not invent a value.",
        "convention: t = q + dq",
        "units: {revolute: rad, prismatic: m}",
        "joint_offsets:",
    ]
    lines += [f"  {json.dumps(reg[i].joint)}: {yaml_float(result.x[i])}" for i in idx]  # quoted: any name reads
    lines.append("joints:")
    for i in idx:
        p = reg[i]
        prismatic = p.kind == "length"
        unit = "mm" if prismatic else "deg"
        lines += [
            f"  {json.dumps(p.joint)}:",
            f"    type: {'prismatic' if prismatic else 'revolute'}",
            f"    offset: {yaml_float(result.x[i])}",
            f"    std: {num(result.std[i])}",
            f"    offset_{unit}: {yaml_float(result.x[i] * p.to_display)}",
            f"    std_{unit}: {num(result.std[i] * p.to_display)}",
            f"    determined_by: {determined[i]}",
        ]
    return "\n".join(lines) + "\n"


_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-/]*\Z")  # URDF names optcal writes: no markup, no spaces


def _checked_name(name: str, what: str) -> str:
    """A link, joint or robot name safe to write: URDF-like (letters, digits, ``_ . - /``), else an error."""
    if not isinstance(name, str) or not _NAME.match(name) or len(name) > 200:
        raise ModelError(
            f"{what} name {name!r} cannot be written into the calibrated URDF: use letters, digits and _ . - / "
            "only (rename it in the model's URDF)"
        )
    return name


def _derived_name(file_name: str) -> str:
    """The calibrated robot's name made from its URDF's file name (``leg&co.urdf`` -> ``leg_co_calibrated``):
    optcal's own choice, so any character a name cannot hold becomes ``_`` (a name the user wrote is checked)."""
    stem = re.sub(r"[^A-Za-z0-9_.\-/]", "_", file_name.removesuffix(".urdf"))
    if not stem or not re.match(r"[A-Za-z0-9_]", stem):
        stem = "_" + stem
    return stem[:180] + "_calibrated"


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    xyz, rpy = transform_to_xyz_rpy(T)
    ET.SubElement(
        parent, "origin", xyz=" ".join(format_float(v) for v in xyz), rpy=" ".join(format_float(v) for v in rpy)
    )


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, T: np.ndarray) -> ET.Element:
    joint = ET.SubElement(robot, "joint", name=_checked_name(name, "joint"), type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, T)
    return joint


def calibrated_urdf(
    chain: Chain,
    T_world_base: np.ndarray,
    T_foot_tool: np.ndarray,
    offsets_rad: npt.ArrayLike,
    robot_name: str | None = None,
) -> str:
    """URDF text of the calibrated chain (see the module docstring).

    Written by an XML writer (every attribute escaped), names checked against
    URDF-like rules, and the text parsed back before it is returned.
    """
    links = list(chain.link_names)
    if chain.tip_link not in links:
        links.append(chain.tip_link)
    world = "world" if "world" not in links else "calibration_world"
    tool = "tool" if "tool" not in links else "calibration_tool"
    name = robot_name or _derived_name(chain.name)
    robot = ET.Element("robot", name=_checked_name(name, "robot"))
    robot.append(ET.Comment(f" calibrated by optcal from {chain.urdf_path.name!r} ".replace("--", "- -")))
    for n in [world, *links, tool]:
        ET.SubElement(robot, "link", name=_checked_name(n, "link"))
    _joint(robot, "world_to_base", "fixed", world, chain.base_link, T_world_base)
    offsets = np.asarray(offsets_rad, dtype=float)
    prismatic = chain.prismatic
    for k, joint_name in enumerate(chain.joint_names):
        R = np.eye(4)
        if prismatic[k]:
            R[:3, 3] = chain.axes[k] * offsets[k]
        else:
            R[:3, :3] = exp_so3(chain.axes[k] * offsets[k])
        kind = "prismatic" if prismatic[k] else "revolute"
        joint = _joint(
            robot, joint_name, kind, chain.link_names[k], chain.link_names[k + 1], chain.placements[k] @ R
        )
        ET.SubElement(joint, "axis", xyz=" ".join(format_float(v) for v in chain.axes[k]))
        ET.SubElement(
            joint,
            "limit",
            lower=format_float(chain.lower_rad[k]),
            upper=format_float(chain.upper_rad[k]),
            effort="100",
            velocity="1",
        )
    last = chain.link_names[-1]
    if chain.tip_link != last:
        _joint(robot, "last_to_tip", "fixed", last, chain.tip_link, chain.T_last_tip)
    _joint(robot, "tip_to_tool", "fixed", chain.tip_link, tool, T_foot_tool)
    ET.indent(robot, space="  ")
    text = '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
    parsed = ET.fromstring(text)  # what we write must read back as the robot we built
    if parsed.tag != "robot" or len(parsed.findall("joint")) != len(robot.findall("joint")):
        raise ModelError("the calibrated URDF did not parse back as written (please report it)")
    return text
