"""The tables of a setup file, each read and checked into SI: robot, joints, frames, offsets, noise, model, markers.

Strict: an unknown key is an error naming the valid keys (:func:`~optcal.files.toml_values.check_keys`).
Values beyond their physical ranges (a frame 100 m away, a joint limit of ten turns) are
typos or unit mistakes, refused with the key named.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from optcal.errors import SetupError
from optcal.files.toml_values import check_keys, finite_vector, nonneg_number, positive_number
from optcal.files.units import deg_to_rad, mm_to_m, transform_from_xyz_rpy
from optcal.identification.noise_model import NoiseModel
from optcal.identification.parameters import FRAME_COMPONENTS, GEOMETRY_LEVELS
from optcal.kinematics.chain import Chain, load_chain, load_registered_chain
from optcal.statics.gravity_torque import link_masses

__all__ = [
    "DEFAULT_NOISE",
    "MAX_JOINT_DEG",
    "MAX_LENGTH_M",
    "MAX_NOISE",
    "MAX_RPY_RAD",
    "TABLE_CHECKS",
    "TABLE_KEYS",
    "FrameSpec",
    "ModelTable",
    "frame_table",
    "joint_limits",
    "marker_table",
    "model_table",
    "noise_table",
    "offset_priors",
    "robot_chain",
    "tool_per_session",
]

DEFAULT_NOISE = {"position_mm": 0.15, "orientation_deg": 0.01}
# physical ranges: a setup value beyond them is a typo or a unit mistake, not a robot
MAX_LENGTH_M = 100.0  # frame translations [m]
MAX_RPY_RAD = 4 * np.pi  # frame angles [rad]
MAX_JOINT_DEG = 3600.0  # joint limits [deg] (ten turns)
MAX_NOISE = {"position_mm": 1000.0, "orientation_deg": 90.0}

TABLE_CHECKS: dict[str, set[str]] = {  # the valid keys of each table checked here
    "joints": {"limits_deg"},
    "base": {"xyz_m", "rpy_rad", "prior_std_xyz_mm", "prior_std_rot_deg"},
    "tool": {"xyz_m", "rpy_rad", "prior_std_xyz_mm", "prior_std_rot_deg"},
    "offsets": {"prior_std_deg", "prior_std_mm"},
    "noise": {"position_mm", "orientation_deg", "estimate"},
    "model": {"geometry", "geometry_prior_mm", "geometry_prior_deg", "max_evaluations", "compliance", "gravity"},
    "markers": {"xyz_mm", "prior_std_mm"},
}
# each table of the core with its valid keys (None: checked elsewhere; [measurements] by
# optcal.files.measurement_format)
TABLE_KEYS: dict[str, set[str] | None] = {
    "robot": None,
    "measurer": None,
    **TABLE_CHECKS,
    "measurements": None,
}
URDF_KEYS = {"urdf", "base_link", "tip_link"}


@dataclass(frozen=True)
class FrameSpec:
    """A nominal frame with its optional prior.

    Attributes:
        T_nominal: (4, 4) nominal transform, or None when the setup omits it.
        prior_std_xyz_m: (3,) prior std of rho [m] (0 = fixed) or None (free).
        prior_std_rot_rad: (3,) prior std of phi [rad] (0 = fixed) or None (free).
    """

    T_nominal: np.ndarray | None
    prior_std_xyz_m: np.ndarray | None = None
    prior_std_rot_rad: np.ndarray | None = None



def robot_chain(spec: object, key: str, base_dir: Path, path: str) -> Chain:
    if isinstance(spec, str):
        return load_registered_chain(spec)
    if isinstance(spec, dict):
        check_keys(f"'{key}'", spec, URDF_KEYS, path)
        missing = URDF_KEYS - set(spec)
        if missing:
            raise SetupError(f"{path}: '{key}' table needs keys {', '.join(sorted(missing))}")
        urdf = Path(spec["urdf"])
        if not urdf.is_absolute():
            urdf = base_dir / urdf
        return load_chain(urdf, spec["base_link"], spec["tip_link"])
    raise SetupError(
        f"{path}: '{key}' must be a model name or {{ urdf = ..., base_link = ..., tip_link = ... }}"
    )


def frame_table(raw: Mapping[str, Any], group: str, path: str) -> tuple[FrameSpec, dict[str, Any]]:
    table = raw.get(group)
    if table is None:
        return FrameSpec(None), {}
    check_keys(f"[{group}]", table, TABLE_CHECKS[group], path)
    T = None
    if "xyz_m" in table or "rpy_rad" in table:
        if "xyz_m" not in table or "rpy_rad" not in table:
            raise SetupError(f"{path}: [{group}] needs both xyz_m and rpy_rad")
        T = transform_from_xyz_rpy(
            finite_vector(table["xyz_m"], 3, f"[{group}] xyz_m", path, bound=MAX_LENGTH_M),
            finite_vector(table["rpy_rad"], 3, f"[{group}] rpy_rad", path, bound=MAX_RPY_RAD),
        )
    std_xyz = std_rot = None
    priors: dict[str, float] = {}
    if "prior_std_xyz_mm" in table:
        std_xyz = mm_to_m(
            finite_vector(table["prior_std_xyz_mm"], 3, f"[{group}] prior_std_xyz_mm", path, True, 1000 * MAX_LENGTH_M)
        )
        priors.update({f"{group}.{c}": float(s) for c, s in zip(FRAME_COMPONENTS[:3], std_xyz, strict=True)})
    if "prior_std_rot_deg" in table:
        std_rot = deg_to_rad(
            finite_vector(table["prior_std_rot_deg"], 3, f"[{group}] prior_std_rot_deg", path, True, 180.0)
        )
        priors.update({f"{group}.{c}": float(s) for c, s in zip(FRAME_COMPONENTS[3:], std_rot, strict=True)})
    if priors and T is None:
        raise SetupError(f"{path}: [{group}] has a prior but no nominal xyz_m / rpy_rad to centre it on")
    return FrameSpec(T, std_xyz, std_rot), priors


def joint_limits(chain: Chain, raw: Mapping[str, Any], path: str) -> Chain:
    table = raw.get("joints")
    if table is None:
        return chain
    check_keys("[joints]", table, TABLE_CHECKS["joints"], path)
    limits = table.get("limits_deg", {})
    if not isinstance(limits, dict):
        raise SetupError(f"{path}: [joints] limits_deg must be a table joint = [min, max]")
    lower, upper = chain.lower_rad.copy(), chain.upper_rad.copy()
    for name, pair in limits.items():
        if name not in chain.joint_names:
            raise SetupError(
                f"{path}: [joints] limits_deg names unknown joint '{name}'; "
                f"joints of {chain.name}: {', '.join(chain.joint_names)}"
            )
        lo, hi = finite_vector(pair, 2, f"[joints] limits_deg.{name}", path, bound=MAX_JOINT_DEG)
        if lo > hi:
            raise SetupError(
                f"{path}: [joints] limits_deg.{name} = [{lo:g}, {hi:g}] has min > max; write [min, max]"
            )
        k = chain.joint_names.index(name)
        lower[k], upper[k] = deg_to_rad(lo), deg_to_rad(hi)
    return chain.with_limits(lower, upper)


def offset_priors(chain: Chain, raw: Mapping[str, Any], path: str) -> dict[str, float]:
    table = raw.get("offsets")
    if table is None:
        return {}
    check_keys("[offsets]", table, TABLE_CHECKS["offsets"], path)
    out = {}
    for key, prismatic, to_si, bound in (
        ("prior_std_deg", False, deg_to_rad, 180.0),
        ("prior_std_mm", True, mm_to_m, 1000.0 * MAX_LENGTH_M),
    ):
        stds = table.get(key, {})
        if not isinstance(stds, dict):
            raise SetupError(f"{path}: [offsets] {key} must be a table joint = std")
        for name, std in stds.items():
            if name not in chain.joint_names:
                raise SetupError(
                    f"{path}: [offsets] {key} names unknown joint '{name}'; "
                    f"joints: {', '.join(chain.joint_names)}"
                )
            if chain.is_prismatic(name) != prismatic:
                other = "prior_std_mm" if chain.is_prismatic(name) else "prior_std_deg"
                kind = "prismatic" if chain.is_prismatic(name) else "revolute"
                raise SetupError(f"{path}: [offsets] {key}.{name}: {name} is {kind}; give it in {other}")
            (s,) = finite_vector([std], 1, f"[offsets] {key}.{name}", path, True, bound)
            out[f"offset.{name}"] = float(to_si(s))
    return out



def noise_table(raw: Mapping[str, Any], path: str) -> tuple[NoiseModel, bool]:
    """``([noise] as a noise model in SI, [noise] estimate)``."""
    table = raw.get("noise", {})
    check_keys("[noise]", table, TABLE_CHECKS["noise"], path)
    values = {**DEFAULT_NOISE, **table}
    estimate = values.pop("estimate", False)
    if not isinstance(estimate, bool):
        raise SetupError(f"{path}: [noise] estimate must be true or false, got {estimate!r}")
    position = positive_number(values["position_mm"], "[noise] position_mm", path, MAX_NOISE["position_mm"])
    orientation = positive_number(
        values["orientation_deg"], "[noise] orientation_deg", path, MAX_NOISE["orientation_deg"]
    )
    return NoiseModel(float(mm_to_m(position)), float(deg_to_rad(orientation))), estimate


@dataclass(frozen=True)
class ModelTable:
    """The ``[model]`` table in SI (attributes as :class:`~optcal.files.setup_file.Setup`'s)."""

    geometry: str = "offsets"
    geometry_prior_m: float | None = None
    geometry_prior_rad: float | None = None
    max_evaluations: int | None = None
    compliance: bool = False
    gravity: bool = False


def _flag(model: Mapping[str, Any], key: str, path: str) -> bool:
    value = model.get(key, False)
    if not isinstance(value, bool):
        raise SetupError(f"{path}: [model] {key} must be true or false, got {value!r}")
    return value


def model_table(raw: Mapping[str, Any], chain: Chain, path: str) -> ModelTable:
    """The ``[model]`` table: geometry level, geometry priors, the solver's cap, compliance, gravity."""
    model = raw.get("model", {})
    check_keys("[model]", model, TABLE_CHECKS["model"], path)
    geometry = model.get("geometry", "offsets")
    if geometry not in GEOMETRY_LEVELS:
        raise SetupError(
            f"{path}: [model] geometry = {geometry!r} is not a model level; valid: {', '.join(GEOMETRY_LEVELS)}"
        )
    prior_m = prior_rad = max_evaluations = None
    if "geometry_prior_mm" in model:
        prior_m = float(mm_to_m(positive_number(model["geometry_prior_mm"], "[model] geometry_prior_mm", path)))
    if "geometry_prior_deg" in model:
        prior_rad = float(
            deg_to_rad(positive_number(model["geometry_prior_deg"], "[model] geometry_prior_deg", path))
        )
    if "max_evaluations" in model:
        max_evaluations = model["max_evaluations"]
        if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) or max_evaluations < 1:
            raise SetupError(
                f"{path}: [model] max_evaluations must be a whole number >= 1, got {max_evaluations!r}"
            )
    compliance = _flag(model, "compliance", path)
    gravity = _flag(model, "gravity", path)
    if gravity and not compliance:
        raise SetupError(f"{path}: [model] gravity = true loads the joints' compliances; set [model] compliance = true too")
    if gravity and link_masses(chain).total_kg <= 0.0:
        raise SetupError(
            f"{path}: [model] gravity = true needs the links' masses, but {chain.urdf_path.name} has no "
            "<inertial><mass> on the chain's links; add them to the URDF or set [model] gravity = false"
        )
    return ModelTable(geometry, prior_m, prior_rad, max_evaluations, compliance, gravity)


def marker_table(raw: Mapping[str, Any], path: str) -> tuple[dict[str, np.ndarray], float | None]:
    table = raw.get("markers", {})
    check_keys("[markers]", table, TABLE_CHECKS["markers"], path)
    xyz = table.get("xyz_mm", {})
    if not isinstance(xyz, dict):
        raise SetupError(
            f"{path}: [markers] xyz_mm must be a table marker = [x, y, z], e.g. {{ 1 = [0, 0, 50] }}"
        )
    out = {}
    for label, v in xyz.items():
        if not str(label).isdigit():
            raise SetupError(f"{path}: [markers] xyz_mm: '{label}' is not a marker number (1, 2, …)")
        out[str(int(label))] = mm_to_m(finite_vector(v, 3, f"[markers] xyz_mm.{label}", path))
    std = None
    if "prior_std_mm" in table:
        std = float(mm_to_m(nonneg_number(table["prior_std_mm"], "[markers] prior_std_mm", path)))
        if not out:
            raise SetupError(f"{path}: [markers] prior_std_mm needs xyz_mm, the positions it is centred on")
    return out, std



def tool_per_session(raw: Mapping[str, Any], path: str) -> bool:
    """``[session] tool_per_session`` (the core's one key in the planner's ``[session]`` table;
    its other keys are the planner's to check)."""
    value = raw.get("session", {}).get("tool_per_session", False) if isinstance(raw.get("session"), dict) else False
    if not isinstance(value, bool):
        raise SetupError(
            f"{path}: [session] tool_per_session must be true (a tool frame per session) or false "
            f"(one tool shared by every session), got {value!r}"
        )
    return value
