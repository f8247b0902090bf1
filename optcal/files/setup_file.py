"""The setup file (TOML): robot, measurer, joint limits, nominal frames, priors, noise.

Strict: an unknown key anywhere is an error naming the valid keys. Values
are converted to SI on reading (each table by :mod:`optcal.files.setup_tables`: the only
place a setup's mm/deg become m/rad).

Example (every key but ``robot`` is optional; ``[base]``/``[tool]`` hold the
nominal frames, which calibrate needs)::

    robot = "ar601m-leg"          # or { urdf = "arm.urdf", base_link = "...", tip_link = "..." }
    measurer = "iiwa14"

    [joints]
    limits_deg = { q1 = [-30, 30], q4 = [0, 120] }   # overrides the model's limits (revolute joints)
    limits_mm = { d1 = [0, 300] }                    # the same for prismatic joints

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
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from optcal.errors import OptcalError, SetupError
from optcal.files.input_file import input_path, read_input_text
from optcal.files.measurement_format import (
    DEFAULT_FORMAT,
    MeasurementFormat,
    check_columns,
    parse_measurement_format,
)
from optcal.files.setup_tables import (
    TABLE_KEYS,
    FrameSpec,
    frame_table,
    joint_limits,
    marker_table,
    model_table,
    noise_table,
    offset_priors,
    robot_chain,
    tool_per_session,
)
from optcal.files.toml_values import check_keys
from optcal.identification.noise_model import NoiseModel
from optcal.identification.parameters import ParameterRegistry, default_registry
from optcal.kinematics.chain import Chain

__all__ = ["FOREIGN_TABLES", "Setup", "read_setup_file", "setup_from_tables", "with_geometry"]

# tables other layers own: kept as written (``Setup.raw``), checked by their owner
# (the planner's ``[plan]``, ``[measurer_tcp]`` and ``[session]``: optcal.planners.plan.plan_settings),
# which optcal.load_setup runs when it loads a setup; [recording]: optcal.recording.recording_settings
FOREIGN_TABLES = ("plan", "measurer_tcp", "session", "recording")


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
    chain: Chain,
    geometry: str,
    priors: Mapping[str, float],
    prior_m: float | None,
    prior_rad: float | None,
    compliance: bool = False,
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
    raw: dict[str, Any]
    measurements: MeasurementFormat = DEFAULT_FORMAT
    noise_from_data: bool = False
    geometry_prior_m: float | None = None
    geometry_prior_rad: float | None = None
    max_evaluations: int | None = None
    marker_xyz_m: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    marker_prior_std_m: float | None = None
    tool_per_session: bool = False
    compliance: bool = False
    gravity: bool = False

    def planning_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """The nominal ``(T_world_base, T_foot_tool)`` (4, 4) each; :class:`~optcal.errors.SetupError`
        naming the tables when the setup gives none (planning needs them)."""
        base, tool = self.base.T_nominal, self.tool.T_nominal
        if base is None or tool is None:
            raise SetupError(
                f"{self.path}: planning needs the nominal [base] and [tool] frames (xyz_m, rpy_rad)"
            )
        return base, tool

    def planning_measurer(self) -> Chain:
        """The measurer's chain; :class:`~optcal.errors.SetupError` naming the key when the setup has none."""
        if self.measurer is None:
            raise SetupError(f'{self.path}: planning needs a measurer (e.g. measurer = "iiwa14")')
        return self.measurer


def setup_from_tables(raw: dict[str, Any], path: str = "<string>", base_dir: Path | None = None) -> Setup:
    """Build a :class:`Setup` from an already parsed TOML table, the planner's tables kept as written
    (:func:`optcal.parse_setup` checks them too)."""
    base_dir = Path(".") if base_dir is None else base_dir
    check_keys("the setup file", raw, {*TABLE_KEYS, *FOREIGN_TABLES}, path)
    if "robot" not in raw:
        raise SetupError(
            f"{path}: 'robot' is required (a built-in name such as \"ar601m-leg\" or a URDF table)"
        )
    try:
        chain = robot_chain(raw["robot"], "robot", base_dir, path)
        measurer = robot_chain(raw["measurer"], "measurer", base_dir, path) if "measurer" in raw else None
    except OptcalError as err:
        raise SetupError(f"{path}: {err}") from err
    chain = joint_limits(chain, raw, path)
    measurements = parse_measurement_format(raw.get("measurements", {}), path)
    check_columns(measurements, chain.joint_names, path)
    base, base_priors = frame_table(raw, "base", path)
    tool, tool_priors = frame_table(raw, "tool", path)
    noise, estimate = noise_table(raw, path)
    model = model_table(raw, chain, path)
    for name in FOREIGN_TABLES:
        if name in raw and not isinstance(raw[name], dict):
            raise SetupError(f"{path}: [{name}] must be a table")
    one_tool_each = tool_per_session(raw, path)
    registry = _registry(
        chain,
        model.geometry,
        {**offset_priors(chain, raw, path), **base_priors, **tool_priors},
        model.geometry_prior_m,
        model.geometry_prior_rad,
        model.compliance,
    )
    measurements = parse_measurement_format(raw.get("measurements", {}), path)
    marker_xyz_m, marker_prior_std_m = marker_table(raw, path)
    return Setup(
        path,
        chain,
        measurer,
        base,
        tool,
        noise,
        registry,
        raw,
        measurements=measurements,
        noise_from_data=estimate,
        geometry_prior_m=model.geometry_prior_m,
        geometry_prior_rad=model.geometry_prior_rad,
        max_evaluations=model.max_evaluations,
        marker_xyz_m=marker_xyz_m,
        marker_prior_std_m=marker_prior_std_m,
        tool_per_session=one_tool_each,
        compliance=model.compliance,
        gravity=model.gravity,
    )


def read_setup_file(path: str | Path) -> Setup:
    """Read and validate a setup file (TOML), the planner's tables kept as written
    (:func:`optcal.load_setup` checks them too)."""
    p = input_path(path, "setup", "a setup file (TOML) or a Setup")
    text = read_input_text(p, "setup file", SetupError)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SetupError(f"{p}: not valid TOML ({err})") from None
    return setup_from_tables(raw, str(p), p.parent)
