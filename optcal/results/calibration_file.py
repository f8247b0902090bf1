"""A calibration read back: ``calibration.json`` as the calibrated model of a setup's limb.

What validation and compensation need from a finished calibration: the robot's
own parameters (``offset.*``, ``geom.*``, ``compliance.*``) as an SI vector on
a registry built from the setup's chain at the calibration's geometry level,
their covariance (rebuilt from the file's stds and correlation matrix), and the
calibrated frames as absolute transforms (``base``, ``tool``, per session with
several, the markers' positions). The frames' own parameters are then errors
about those frames, zero at the calibration.

The file must calibrate the setup's limb (its ``robot`` block: joints, joint
types, base and tip links), else a :class:`~optcal.errors.DataError` names the
difference.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from optcal.errors import ArgumentError, DataError
from optcal.files.input_file import read_input_text
from optcal.files.json_document import JsonObject
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import FrameSpec
from optcal.files.units import mm_to_m
from optcal.identification.parameters import ParameterRegistry, default_registry
from optcal.identification.problem_from_setup import build_problem
from optcal.kinematics.rigid_motion import project_so3

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.identification.identification_problem import IdentificationProblem

__all__ = [
    "ROBOT_GROUPS",
    "CalibratedModel",
    "CalibrationDocument",
    "calibrated_model",
    "encoder_words",
    "read_calibration_json",
]

ROBOT_GROUPS = ("offset", "geom", "compliance")
"""The robot's own parameter groups: what stays when the limb is re-mounted."""


@dataclass(frozen=True)
class CalibratedModel:
    """A calibration on a setup's limb (see the module docstring).

    Attributes:
        parameters: the registry (one session, no markers) of the calibration's level.
        x: (n,) SI: the robot's parameters as calibrated; the frames' errors 0 (the frames below).
        covariance: (n, n) SI, from the file's stds and correlation (the frames' too: their errors about
            the calibrated frames); 0 where the file gives none.
        T_world_base: (4, 4) the calibrated base, or None when the calibration has several sessions.
        session_bases: session name -> (4, 4) its calibrated base (empty: one session).
        T_foot_tool: (4, 4) the calibrated tool (the first session's with a tool per session).
        marker_xyz_m: marker label -> (3,) its calibrated position in the tool frame [m].
        source: the file (or ``"<memory>"``).
        robot: the file's ``robot`` block.
        encoder_side: ``"link"`` or ``"motor"`` as the calibration recorded it (``"link"`` if absent).
    """

    parameters: ParameterRegistry
    x: np.ndarray
    covariance: np.ndarray
    T_world_base: np.ndarray | None
    T_foot_tool: np.ndarray
    session_bases: dict[str, np.ndarray] = field(default_factory=dict)
    marker_xyz_m: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = "<memory>"
    robot: dict[str, Any] = field(default_factory=dict)
    encoder_side: str = "link"

    @property
    def robot_mask(self) -> np.ndarray:
        """(n,) bool: the robot's own parameters (:data:`ROBOT_GROUPS`)."""
        return np.array([p.group in ROBOT_GROUPS for p in self.parameters], bool)

    @property
    def offsets_rad(self) -> np.ndarray:
        """(n_joints,) the offsets ``dq`` in ``t = q + dq`` [rad; m for a prismatic joint]."""
        return self.x[self.parameters.group_indices("offset")]

    def nominal(self) -> CalibratedModel:
        """The same frames with the robot's parameters at nominal (the model before calibration)."""
        return dataclasses.replace(self, x=np.zeros_like(self.x), covariance=np.zeros_like(self.covariance))

    def problem(self, setup: Setup, poses: PoseSet, session: str | None = None) -> IdentificationProblem:
        """The identification problem of ``poses`` on this model: its registry, the frames of
        ``session`` (the only one by default) as nominals, tau at the calibrated parameters."""
        problem = build_problem(self.on_setup(setup, self.base(session)), poses)
        if problem.parameters.group_indices("compliance").size:
            problem = problem.with_torques_at(self.x_on(problem))
        return problem

    def covariance_on(self, problem: IdentificationProblem) -> np.ndarray:
        """The covariance (n, n) [SI] on ``problem``'s registry, by name (0 for parameters it lacks)."""
        names = self.parameters.names
        idx = np.array([names.index(n) if n in names else -1 for n in problem.parameters.names])
        have = np.flatnonzero(idx >= 0)
        C = np.zeros((problem.n_parameters, problem.n_parameters))
        C[np.ix_(have, have)] = self.covariance[np.ix_(idx[have], idx[have])]
        return C

    def x_on(self, problem: IdentificationProblem) -> np.ndarray:
        """The robot's parameters on ``problem``'s registry, by name (frames, markers: 0)."""
        x = problem.zero()
        for i, p in enumerate(problem.parameters):
            if p.group in ROBOT_GROUPS:
                x[i] = self.value(p.name)
        return x

    def base(self, session: str | None = None) -> np.ndarray:
        """The calibrated base of one mounting: the only one, or the named session's."""
        if session is None and self.T_world_base is not None:
            return self.T_world_base
        if session is None or session not in self.session_bases:
            names = ", ".join(self.session_bases) or "none (one session)"
            rule = "names no session of the calibration" if session is not None else "is needed"
            raise ArgumentError("session", f"{rule}: the calibration's sessions are {names}")
        return self.session_bases[session]

    def value(self, name: str) -> float:
        """One parameter in SI (rad, m)."""
        return float(self.x[self.parameters.index(name)])

    def on_setup(self, setup: Setup, T_world_base: np.ndarray) -> Setup:
        """The setup with this calibration's registry, ``T_world_base`` (4, 4) and its tool as the
        nominal frames (the setup's priors dropped)."""
        return dataclasses.replace(
            setup,
            parameters=self.parameters,
            base=FrameSpec(T_world_base),
            tool=FrameSpec(self.T_foot_tool),
            marker_xyz_m=dict(self.marker_xyz_m),
            marker_prior_std_m=None,
        )


def encoder_words(setup: Setup) -> dict[str, str]:
    """The ``encoders`` entry of calibration.json: which side the readings are, and what the
    compliance term then means (``[measurements] encoder_side`` with ``[model] compliance``)."""
    side = setup.measurements.encoder_side
    if setup.compliance:
        term = (
            "compliance.<joint> is the series elasticity between motor and link: the link angle is the motor "
            "reading plus the offset and the deflection c*tau"
            if side == "motor"
            else "the joint's own spring is already in the link-side readings: compliance.<joint> holds the "
            "deflection after the encoder (links, bearings, play beyond the sensor)"
        )
    else:
        term = (
            "rigid model with motor-side readings: the joints' deflection under load is not modelled; set "
            "[model] compliance = true for a series-elastic limb"
            if side == "motor"
            else "rigid model, link-side readings"
        )
    return {"side": side, "compliance_term": term}


def read_calibration_json(path: str | os.PathLike[str]) -> tuple[dict[str, Any], str]:
    """``(document, source)`` of a ``calibration.json`` (or the folder holding it)."""
    p = Path(path)
    if p.is_dir():
        p = p / "calibration.json"
    text = read_input_text(p, "calibration file", DataError)
    try:
        return json.loads(text), str(p)
    except json.JSONDecodeError as err:
        raise DataError(f"{p}: not valid JSON ({err.msg} at line {err.lineno}); give a calibration.json") from None


def _level(names: Sequence[str]) -> str:
    geom = [n.split(".")[-1] for n in names if n.startswith("geom.")]
    if not geom:
        return "offsets"
    return "lengths" if set(geom) == {"length"} else "full"


def _check_robot(doc: Mapping[str, Any], setup: Setup, source: str) -> dict[str, Any]:
    if not isinstance(doc, dict) or not str(doc.get("schema", "")).startswith("optcal.calibration/"):
        raise DataError(f"{source}: not an optcal calibration (schema optcal.calibration/2); give a calibration.json")
    robot = doc.get("robot") or {}
    chain = setup.chain
    want = {
        "joints": list(chain.joint_names),
        "joint_types": ["prismatic" if v else "revolute" for v in chain.prismatic],
        "base_link": chain.base_link,
        "tip_link": chain.tip_link,
    }
    for key, value in want.items():
        if key in robot and robot[key] != value:
            raise DataError(
                f"{source}: calibrates another limb than the setup's ({key} {robot[key]!r}, the setup's "
                f"{value!r}); give the calibration of {setup.path}'s robot"
            )
    if not isinstance(doc.get("parameters"), dict):
        raise DataError(f"{source}: has no 'parameters' table; give a calibration.json written by optcal calibrate")
    return robot


def _frame(table: Any, what: str, source: str) -> np.ndarray:
    """A frame of the file (any JSON value: what is not one is a DataError naming ``what``)."""
    try:
        T = np.eye(4)
        T[:3, :3] = project_so3(np.array(table["rotation_matrix"], dtype=float).reshape(3, 3))
        T[:3, 3] = mm_to_m(np.array(table["xyz_mm"], dtype=float).reshape(3))
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{source}: {what} needs xyz_mm and rotation_matrix (a calibration.json's frame)") from None
    if not np.all(np.isfinite(T)):
        raise DataError(f"{source}: {what} holds a value that is not a finite number")
    return T


def _values(
    doc: Mapping[str, Any], registry: ParameterRegistry, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """``(x, covariance)`` in SI: the robot's parameters (frames 0: their errors about the calibrated
    frames), the covariance of every parameter the file gives a std for (frames included)."""
    params = doc["parameters"]
    x = np.zeros(len(registry))
    std = np.zeros(len(registry))
    for i, p in enumerate(registry):
        entry = params.get(p.name)
        robot = p.group in ROBOT_GROUPS
        if robot and (not isinstance(entry, dict) or not isinstance(entry.get("value"), int | float)):
            raise DataError(f"{source}: parameter {p.name} is missing (the setup's model has it); recalibrate")
        if not isinstance(entry, dict):
            continue  # a frame of a calibration with several sessions: base.<s>.* (not in this registry)
        if robot:
            x[i] = float(entry["value"]) / p.to_display
        s = entry.get("std")
        std[i] = float(s) / p.to_display if isinstance(s, int | float) and np.isfinite(s) else 0.0
    extra = sorted(
        n for n in params if n.split(".", 1)[0] in ROBOT_GROUPS and n not in registry.names
    )
    if extra:
        raise DataError(f"{source}: parameter {extra[0]} is not in the setup's model; give the setup it was calibrated with")
    C = np.diag(std**2)
    corr = doc.get("correlation") or {}
    names, R = corr.get("names") or [], np.array(corr.get("matrix") or [], dtype=float)
    idx = [registry.index(n) if n in registry.names else -1 for n in names]
    if R.shape == (len(names), len(names)) and names:
        for a, i in enumerate(idx):
            for b, j in enumerate(idx):
                if i >= 0 and j >= 0:
                    C[i, j] = R[a, b] * std[i] * std[j]
    return x, np.nan_to_num(C)


def _document(
    calibration: str | os.PathLike[str] | dict[str, Any] | CalibrationDocument,
) -> tuple[Mapping[str, Any], str]:
    """``(calibration.json's document, its source)`` of what :func:`calibrated_model` takes."""
    if isinstance(calibration, str | os.PathLike):
        return read_calibration_json(calibration)
    if isinstance(calibration, dict):
        return calibration, "<memory>"
    return calibration.to_json(), "<memory>"  # a CalibrationResult (or a job's result)


class CalibrationDocument(Protocol):
    """Anything that gives a ``calibration.json`` document (a calibration result, a job's result)."""

    def to_json(self) -> JsonObject: ...


def calibrated_model(
    setup: Setup, calibration: str | os.PathLike[str] | dict[str, Any] | CalibrationDocument
) -> CalibratedModel:
    """The calibrated model of ``setup``'s limb from ``calibration``: a ``calibration.json`` path
    (or its folder), its parsed document, or an object whose ``to_json()`` gives it (a
    :class:`~optcal.results.calibration_result.CalibrationResult`)."""
    doc, source = _document(calibration)
    robot = _check_robot(doc, setup, source)
    chain = setup.chain
    names = list(doc["parameters"])
    registry = default_registry(
        chain.joint_names,
        _level(names),
        chain.placements,
        chain.prismatic,
        compliance=any(n.startswith("compliance.") for n in names),
    )
    x, C = _values(doc, registry, source)
    sessions = doc.get("sessions") or {}
    bases = {s: _frame(v.get("base"), f"sessions.{s}.base", source) for s, v in sessions.items()}
    T_base = None if bases else _frame(doc.get("base"), "base", source)
    tool = doc.get("tool")
    if tool is None and sessions:
        tool = next(iter(sessions.values())).get("tool")
    markers = {
        str(k): mm_to_m(np.array(v["xyz_mm"], dtype=float)) for k, v in (doc.get("markers") or {}).items()
    }
    return CalibratedModel(
        registry,
        x,
        C,
        T_base,
        _frame(tool, "tool", source),
        bases,
        markers,
        source,
        robot,
        str(doc.get("encoders", {}).get("side", "link")) if isinstance(doc.get("encoders"), dict) else "link",
    )
