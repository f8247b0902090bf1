"""The setup file (TOML): robot, measurer, joint limits, nominal frames, priors, noise.

Strict: an unknown key anywhere is an error naming the valid keys. Values
are converted to SI here (the only place a setup's mm/deg become m/rad).

Example (every key but ``robot`` is optional; ``[base]``/``[tool]`` hold the
nominal frames, which calibrate needs)::

    robot = "ar601m-leg"          # or { urdf = "arm.urdf", base_link = "...", tip_link = "..." }
    measurer = "iiwa14"

    [joints]
    limits_deg = { q1 = [-30, 30], q4 = [0, 120] }   # overrides the model's limits

    [base]                        # nominal T_world_base
    xyz_m = [0.95, 0.0, 0.55]
    rpy_rad = [0.0, -1.5708, 0.0]
    prior_std_xyz_mm = [0.05, 0.05, 0.05]   # optional datum; 0 = fixed; absent = free
    prior_std_rot_deg = [0.005, 0.005, 0.005]

    [tool]                        # nominal T_foot_tool (same keys as [base])

    [offsets]
    prior_std_deg = { q1 = 0.1 }  # optional datum on single offsets; 0 = fixed
    prior_std_mm = { d1 = 1.0 }   # the same for prismatic joints

    [noise]                       # 1 sigma per axis (default: 0.15 mm, 0.01 deg)
    position_mm = 0.15
    orientation_deg = 0.01
    estimate = false              # true: stds and outlier test from a robust scale of the residuals

    [model]
    geometry = "offsets"          # or "lengths" (link lengths) or "full" (every joint placement)
    geometry_prior_mm = 1.0       # optional prior std on every geometry length error
    geometry_prior_deg = 0.5      # optional prior std on every geometry angle error
    max_evaluations = 200         # cap on the solver's residual evaluations
    compliance = false            # true: identify joint compliances from loaded poses (fx … mz)
    gravity = false               # true (with compliance): the limb's own weight loads its joints too

    [measurements]                # the measurement file's units and columns (optcal.files.measurement_format)
    length_unit = "mm"

    [markers]                     # several markers: nominal positions in the tool frame (optional)
    xyz_mm = { 1 = [0, 0, 50], 2 = [40, 0, 50] }   # absent markers start from the data
    prior_std_mm = 0.1            # prior std of the given markers' errors (0 = fixed; absent = free)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from optcal.errors import OptcalError, SetupError
from optcal.files.input_file import read_input_text
from optcal.files.measurement_format import DEFAULT_FORMAT, MeasurementFormat, parse_measurement_format
from optcal.files.units import deg_to_rad, mm_to_m, transform_from_xyz_rpy
from optcal.identification.noise_model import NoiseModel
from optcal.identification.parameters import (
    FRAME_COMPONENTS,
    GEOMETRY_LEVELS,
    ParameterRegistry,
    default_registry,
)
from optcal.kinematics.chain import Chain, load_chain, load_registered_chain

__all__ = [
    "DEFAULT_NOISE",
    "FOREIGN_TABLES",
    "FrameSpec",
    "Setup",
    "check_keys",
    "finite_vector",
    "load_setup",
    "parse_setup",
]

DEFAULT_NOISE = {"position_mm": 0.15, "orientation_deg": 0.01}
# physical ranges: a setup value beyond them is a typo or a unit mistake, not a robot
MAX_LENGTH_M = 100.0  # frame translations [m]
MAX_RPY_RAD = 4 * np.pi  # frame angles [rad]
MAX_JOINT_DEG = 3600.0  # joint limits [deg] (ten turns)
MAX_NOISE = {"position_mm": 1000.0, "orientation_deg": 90.0}

_SCHEMA: dict[str, object] = {
    "robot": None,
    "measurer": None,
    "joints": {"limits_deg"},
    "base": {"xyz_m", "rpy_rad", "prior_std_xyz_mm", "prior_std_rot_deg"},
    "tool": {"xyz_m", "rpy_rad", "prior_std_xyz_mm", "prior_std_rot_deg"},
    "offsets": {"prior_std_deg", "prior_std_mm"},
    "noise": {"position_mm", "orientation_deg", "estimate"},
    "model": {"geometry", "geometry_prior_mm", "geometry_prior_deg", "max_evaluations", "compliance", "gravity"},
    "measurements": None,  # keys checked by optcal.files.measurement_format
    "markers": {"xyz_mm", "prior_std_mm"},
}
# tables other layers own: kept as written (``Setup.raw``), checked by their owner
# (the planner's ``[plan]``, ``[measurer_tcp]`` and ``[session]``: optcal.planners.plan.plan_settings),
# which optcal.load_setup runs when it loads a setup
FOREIGN_TABLES = ("plan", "measurer_tcp", "session")
_URDF_KEYS = {"urdf", "base_link", "tip_link"}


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


def with_geometry(setup: Setup, geometry: str) -> Setup:
    """The same setup at another geometry level (priors kept, the geometry priors applied)."""
    priors = {p.name: p.prior_std for p in setup.parameters if p.prior_std is not None}
    registry = _registry(
        setup.chain,
        geometry,
        {k: v for k, v in priors.items() if not k.startswith("geom.")},
        setup.geometry_prior_m,
        setup.geometry_prior_rad,
        setup.compliance,
    )
    return dataclasses.replace(setup, parameters=registry)


def _registry(
    chain: Chain, geometry: str, priors: dict, prior_m, prior_rad, compliance: bool = False
) -> ParameterRegistry:
    """The registry of a geometry level with the given priors and the ``[model]`` geometry priors."""
    registry = default_registry(
        chain.joint_names, geometry, chain.placements, chain.prismatic, compliance=compliance
    )
    geom = {}
    for p in registry:
        if p.group == "geom":
            std = prior_m if p.kind == "length" else prior_rad
            if std is not None:
                geom[p.name] = std
    return registry.with_priors({**geom, **priors})


@dataclass(frozen=True)
class Setup:
    """A parsed setup file, in SI units.

    Attributes:
        path: the file (or ``"<string>"``) it came from, for messages.
        chain: the limb, with the setup's joint limits applied.
        measurer: the measuring arm's chain, or None.
        base: nominal ``T_world_base`` (iiwa base -> limb base) and prior.
        tool: nominal ``T_foot_tool`` (limb tip -> iiwa tool frame) and prior.
        noise: measurement noise (1 sigma per axis).
        parameters: the parameter registry with the setup's priors (and ``[model] geometry`` level).
        raw: the parsed TOML, for the tables other layers own (:data:`FOREIGN_TABLES`).
        measurements: the measurement file's conventions (``[measurements]``).
        noise_from_data: ``[noise] estimate``: stds and the outlier test from a robust
            scale of the residuals instead of the noise model.
        geometry_prior_m, geometry_prior_rad: ``[model] geometry_prior_mm / _deg`` in SI,
            the prior std of every geometry length / angle error (None: free).
        max_evaluations: ``[model] max_evaluations``, the solver's cap (None: its default).
        marker_xyz_m: ``[markers] xyz_mm`` in m: marker label -> (3,) nominal position in
            the tool frame (markers not named start from the data).
        marker_prior_std_m: ``[markers] prior_std_mm`` in m, for the named markers (None: free).
        tool_per_session: ``[session] tool_per_session``: with several measuring sessions, each
            has its own tool frame ``tool.<session>.*`` (default: one tool shared, :mod:`optcal.identification.sessions`).
        compliance: ``[model] compliance``: identify ``compliance.<joint>`` (``t = q + dq + C·tau``).
        gravity: ``[model] gravity``: the limb's gravity torques (URDF masses) join ``tau``.
    """

    path: str
    chain: Chain
    measurer: Chain | None
    base: FrameSpec
    tool: FrameSpec
    noise: NoiseModel
    parameters: ParameterRegistry
    raw: dict
    measurements: MeasurementFormat = DEFAULT_FORMAT
    noise_from_data: bool = False
    geometry_prior_m: float | None = None
    geometry_prior_rad: float | None = None
    max_evaluations: int | None = None
    marker_xyz_m: dict = dataclasses.field(default_factory=dict)
    marker_prior_std_m: float | None = None
    tool_per_session: bool = False
    compliance: bool = False
    gravity: bool = False


def _markers(raw: dict, path: str) -> tuple[dict, float | None]:
    table = raw.get("markers", {})
    check_keys("[markers]", table, _SCHEMA["markers"], path)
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
        std = float(mm_to_m(_nonneg(table["prior_std_mm"], "[markers] prior_std_mm", path)))
        if not out:
            raise SetupError(f"{path}: [markers] prior_std_mm needs xyz_mm, the positions it is centred on")
    return out, std


def check_keys(where: str, table, valid, path: str) -> None:
    if not isinstance(table, dict):
        raise SetupError(f"{path}: {where} must be a table")
    for key in table:
        if key not in valid:
            raise SetupError(
                f"{path}: unknown key '{key}' in {where}; valid keys: {', '.join(sorted(valid))}"
            )


def finite_vector(
    value, n: int, what: str, path: str, nonneg: bool = False, bound: float | None = None
) -> np.ndarray:
    """``value`` as (n,) floats: TOML numbers only (no strings, no booleans), finite, within ``±bound``."""
    if not isinstance(value, list | tuple) or len(value) != n:
        raise SetupError(f"{path}: {what} must be a list of {n} numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SetupError(f"{path}: {what} must be a list of {n} numbers (not text or true/false), got {value!r}")
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SetupError(f"{path}: {what} must be finite numbers, got {value!r}")
    if nonneg and np.any(arr < 0):
        raise SetupError(f"{path}: {what} must be >= 0 (0 = fixed), got {value!r}")
    if bound is not None and np.any(np.abs(arr) > bound):
        raise SetupError(f"{path}: {what} must lie within ±{bound:g} (a physical value), got {value!r}")
    return arr


def _nonneg(value, what: str, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise SetupError(f"{path}: {what} must be a finite number >= 0, got {value!r}")
    return float(value)


def _positive(value, what: str, path: str, bound: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SetupError(f"{path}: {what} must be a number, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise SetupError(f"{path}: {what} must be a finite number > 0, got {value!r}")
    if bound is not None and value > bound:
        raise SetupError(f"{path}: {what} must be at most {bound:g} (a physical value), got {value!r}")
    return float(value)


def _load_robot(spec, key: str, base_dir: Path, path: str) -> Chain:
    if isinstance(spec, str):
        return load_registered_chain(spec)
    if isinstance(spec, dict):
        check_keys(f"'{key}'", spec, _URDF_KEYS, path)
        missing = _URDF_KEYS - set(spec)
        if missing:
            raise SetupError(f"{path}: '{key}' table needs keys {', '.join(sorted(missing))}")
        urdf = Path(spec["urdf"])
        if not urdf.is_absolute():
            urdf = base_dir / urdf
        return load_chain(urdf, spec["base_link"], spec["tip_link"])
    raise SetupError(
        f"{path}: '{key}' must be a model name or {{ urdf = ..., base_link = ..., tip_link = ... }}"
    )


def _frame(raw: dict, group: str, path: str) -> tuple[FrameSpec, dict]:
    table = raw.get(group)
    if table is None:
        return FrameSpec(None), {}
    check_keys(f"[{group}]", table, _SCHEMA[group], path)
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


def _limits(chain: Chain, raw: dict, path: str) -> Chain:
    table = raw.get("joints")
    if table is None:
        return chain
    check_keys("[joints]", table, _SCHEMA["joints"], path)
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


def _offset_priors(chain: Chain, raw: dict, path: str) -> dict[str, float]:
    table = raw.get("offsets")
    if table is None:
        return {}
    check_keys("[offsets]", table, _SCHEMA["offsets"], path)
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


def parse_setup(raw: dict, path: str = "<string>", base_dir: Path | None = None) -> Setup:
    """Build a :class:`Setup` from an already parsed TOML table."""
    base_dir = Path(".") if base_dir is None else base_dir
    check_keys("the setup file", raw, {*_SCHEMA, *FOREIGN_TABLES}, path)
    if "robot" not in raw:
        raise SetupError(
            f"{path}: 'robot' is required (a built-in name such as \"ar601m-leg\" or a URDF table)"
        )
    try:
        chain = _load_robot(raw["robot"], "robot", base_dir, path)
        measurer = _load_robot(raw["measurer"], "measurer", base_dir, path) if "measurer" in raw else None
    except OptcalError as err:
        raise SetupError(f"{path}: {err}") from err
    chain = _limits(chain, raw, path)
    base, base_priors = _frame(raw, "base", path)
    tool, tool_priors = _frame(raw, "tool", path)
    noise_table = raw.get("noise", {})
    check_keys("[noise]", noise_table, _SCHEMA["noise"], path)
    noise_values = {**DEFAULT_NOISE, **noise_table}
    estimate = noise_values.pop("estimate", False)
    if not isinstance(estimate, bool):
        raise SetupError(f"{path}: [noise] estimate must be true or false, got {estimate!r}")
    noise = NoiseModel(
        sigma_position_m=float(mm_to_m(_positive(noise_values["position_mm"], "[noise] position_mm", path, MAX_NOISE["position_mm"]))),
        sigma_orientation_rad=float(
            deg_to_rad(_positive(noise_values["orientation_deg"], "[noise] orientation_deg", path, MAX_NOISE["orientation_deg"]))
        ),
    )
    model = raw.get("model", {})
    check_keys("[model]", model, _SCHEMA["model"], path)
    geometry = model.get("geometry", "offsets")
    if geometry not in GEOMETRY_LEVELS:
        raise SetupError(
            f"{path}: [model] geometry = {geometry!r} is not a model level; valid: {', '.join(GEOMETRY_LEVELS)}"
        )
    prior_m = prior_rad = max_evaluations = None
    if "geometry_prior_mm" in model:
        prior_m = float(mm_to_m(_positive(model["geometry_prior_mm"], "[model] geometry_prior_mm", path)))
    if "geometry_prior_deg" in model:
        prior_rad = float(
            deg_to_rad(_positive(model["geometry_prior_deg"], "[model] geometry_prior_deg", path))
        )
    if "max_evaluations" in model:
        max_evaluations = model["max_evaluations"]
        if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) or max_evaluations < 1:
            raise SetupError(
                f"{path}: [model] max_evaluations must be a whole number >= 1, got {max_evaluations!r}"
            )
    compliance = model.get("compliance", False)
    if not isinstance(compliance, bool):
        raise SetupError(f"{path}: [model] compliance must be true or false, got {compliance!r}")
    gravity = model.get("gravity", False)
    if not isinstance(gravity, bool):
        raise SetupError(f"{path}: [model] gravity must be true or false, got {gravity!r}")
    if gravity and not compliance:
        raise SetupError(f"{path}: [model] gravity = true loads the joints' compliances; set [model] compliance = true too")
    if gravity:
        from optcal.statics.gravity_torque import link_masses

        if link_masses(chain).total_kg <= 0.0:
            raise SetupError(
                f"{path}: [model] gravity = true needs the links' masses, but {chain.urdf_path.name} has no "
                "<inertial><mass> on the chain's links; add them to the URDF or set [model] gravity = false"
            )
    for name in FOREIGN_TABLES:
        if name in raw and not isinstance(raw[name], dict):
            raise SetupError(f"{path}: [{name}] must be a table")
    tool_per_session = _tool_per_session(raw, path)
    registry = _registry(
        chain,
        geometry,
        {**_offset_priors(chain, raw, path), **base_priors, **tool_priors},
        prior_m,
        prior_rad,
        compliance,
    )
    return Setup(
        path,
        chain,
        measurer,
        base,
        tool,
        noise,
        registry,
        raw,
        measurements=parse_measurement_format(raw.get("measurements", {}), path),
        noise_from_data=estimate,
        geometry_prior_m=prior_m,
        geometry_prior_rad=prior_rad,
        max_evaluations=max_evaluations,
        **dict(zip(("marker_xyz_m", "marker_prior_std_m"), _markers(raw, path), strict=True)),
        tool_per_session=tool_per_session,
        compliance=compliance,
        gravity=gravity,
    )


def _tool_per_session(raw: dict, path: str) -> bool:
    """``[session] tool_per_session`` (the core's one key in the planner's ``[session]`` table;
    its other keys are the planner's to check)."""
    value = raw.get("session", {}).get("tool_per_session", False) if isinstance(raw.get("session"), dict) else False
    if not isinstance(value, bool):
        raise SetupError(
            f"{path}: [session] tool_per_session must be true (a tool frame per session) or false "
            f"(one tool shared by every session), got {value!r}"
        )
    return value


def load_setup(path) -> Setup:
    """Read and validate a setup file (TOML)."""
    p = Path(path)
    text = read_input_text(p, "setup file", SetupError)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SetupError(f"{p}: not valid TOML ({err})") from None
    return parse_setup(raw, str(p), p.parent)
