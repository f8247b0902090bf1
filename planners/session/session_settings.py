"""The setup's ``[session]`` table: how fast the lab session may move and how long it measures.

Keys (all optional)::

    [session]
    speed_deg_s = { q4 = 40, a4 = 60 }  # joint speed limits [deg/s]: the limb's (default 60 each),
                                        # the measurer's (default: its model data beside the URDF)
    speed_fraction = 0.2                # share of the speed limits the session uses, (0, 1]
    acceleration_deg_s2 = { q4 = 90 }   # joint acceleration limits [deg/s²]: the limb's (default: its
                                        # model data, else 120 each), the measurer's (its model data)
    acceleration_fraction = 0.2         # share of the acceleration limits the session uses, (0, 1]
    elbow_band_deg = 10                 # the measurer's elbow angle may stray this far from the plan, [0, 90]
    dwell_s = 5                         # standing time per measurement [s], >= 0
    resolution_deg = 1                  # largest joint step between checked waypoints, (0, 1]
    target_std = { offset_deg = 0.01, base_mm = 0.05, "offset.q4" = 0.02 }
                                        # the stopping rule of `optcal next` [deg, mm], > 0: per group
                                        # (offset_deg, offset_mm, base_mm, base_deg, tool_mm, tool_deg,
                                        # geom_mm, geom_deg) or per parameter name (wins over its group)

The measurer's speed limits are model data (``optcal/models/<name>.speeds.toml``,
named by the registry entry); a measurer without them needs all its joints in
``speed_deg_s``. Acceleration limits are model data too, beside the URDF
(:mod:`optcal.planners.session.acceleration_limits`: the iiwa 14's 10 rad/s² per
joint); a measurer without them needs all its joints in ``acceleration_deg_s2``.
The limb's come from its model data where present, else 120 deg/s² per joint.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.errors import SetupError
from optcal.files.units import deg_to_rad
from optcal.kinematics.chain import Chain
from optcal.models import MODELS, speeds_path
from optcal.planners.session.acceleration_limits import model_acceleration_limits

if TYPE_CHECKING:
    from optcal.files.setup_file import Setup

__all__ = [
    "DEFAULT_ACCELERATION_FRACTION",
    "DEFAULT_DWELL_S",
    "DEFAULT_ELBOW_BAND_DEG",
    "DEFAULT_LIMB_ACCELERATION_DEG_S2",
    "DEFAULT_LIMB_SPEED_DEG_S",
    "DEFAULT_RESOLUTION_DEG",
    "DEFAULT_SPEED_FRACTION",
    "TARGET_GROUPS",
    "SessionSettings",
    "model_speed_limits_deg_s",
    "parse_session",
    "parse_target_std",
    "session_settings_of",
]

DEFAULT_LIMB_SPEED_DEG_S = 60.0
"""A limb joint's speed limit when the setup gives none [deg/s] (a humanoid leg's servo, conservative)."""
DEFAULT_LIMB_ACCELERATION_DEG_S2 = 120.0
"""A limb joint's acceleration limit when neither its model nor the setup gives one [deg/s²]
(full speed in half a second: conservative for a servo carrying the measurer's flange)."""
DEFAULT_SPEED_FRACTION = 0.2
DEFAULT_ACCELERATION_FRACTION = 0.2
DEFAULT_ELBOW_BAND_DEG = 10.0
"""How far the measurer's uncommanded elbow angle may stray from the planned one [deg]: every
waypoint is checked at the planned angle and at both ends of this band."""
DEFAULT_DWELL_S = 5.0
DEFAULT_RESOLUTION_DEG = 1.0

_KEYS = (
    "acceleration_deg_s2",
    "acceleration_fraction",
    "dwell_s",
    "elbow_band_deg",
    "resolution_deg",
    "speed_deg_s",
    "speed_fraction",
    "target_std",
    "tool_per_session",
)
TARGET_GROUPS = ("offset_deg", "offset_mm", "base_mm", "base_deg", "tool_mm", "tool_deg", "geom_mm", "geom_deg")
"""``target_std`` group keys: ``<parameter group>_<display unit>`` (deg for angles, mm for lengths)."""
_NAME_GROUPS = ("offset", "base", "tool", "geom", "marker", "compliance")
# tool_per_session belongs to the core's model (optcal/files/setup_file.py reads it); it is accepted here


@dataclass(frozen=True)
class SessionSettings:
    """The ``[session]`` table in SI.

    Attributes:
        limb_speed_rad_s: (n_limb,) the limb's joint speed limits [rad/s].
        measurer_speed_rad_s: (n_measurer,) the measurer's [rad/s].
        speed_fraction: share of the limits the session moves at.
        dwell_s: standing time per measurement [s].
        resolution_rad: largest joint step between checked waypoints [rad].
        limb_acceleration_rad_s2: (n_limb,) the limb's joint acceleration limits [rad/s²].
        measurer_acceleration_rad_s2: (n_measurer,) the measurer's [rad/s²].
        acceleration_fraction: share of the acceleration limits the session uses.
        elbow_band_rad: how far the measurer's elbow angle may stray from the planned one [rad].
    """

    limb_speed_rad_s: np.ndarray
    measurer_speed_rad_s: np.ndarray
    speed_fraction: float
    dwell_s: float
    resolution_rad: float
    limb_acceleration_rad_s2: np.ndarray | None = None
    measurer_acceleration_rad_s2: np.ndarray | None = None
    acceleration_fraction: float = DEFAULT_ACCELERATION_FRACTION
    elbow_band_rad: float = float(np.deg2rad(DEFAULT_ELBOW_BAND_DEG))

    @property
    def usable_speed_rad_s(self) -> np.ndarray:
        """(n_limb + n_measurer,) the speeds the session moves at [rad/s], limb first."""
        return self.speed_fraction * np.concatenate([self.limb_speed_rad_s, self.measurer_speed_rad_s])

    @property
    def usable_acceleration_rad_s2(self) -> np.ndarray:
        """(n_limb + n_measurer,) the accelerations the session moves at [rad/s²], limb first."""
        return self.acceleration_fraction * np.concatenate(
            [self.limb_acceleration_rad_s2, self.measurer_acceleration_rad_s2]
        )


def model_speed_limits_deg_s(chain: Chain) -> dict[str, float] | None:
    """A built-in model's joint speed limits (joint name -> deg/s), or None when it has none."""
    entry = MODELS.get(chain.name)
    path = None if entry is None else speeds_path(entry)
    if path is None:
        return None
    with open(path, "rb") as f:
        table = tomllib.load(f)["speed_deg_s"]
    return {str(k): float(v) for k, v in table.items()}


def _number(value: object, what: str, where: str, low: float, high: float, low_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SetupError(f"{where}: [session] {what} must be a finite number, got {value!r}")
    if (value <= low if low_open else value < low) or value > high:
        lo = f"> {low:g}" if low_open else f">= {low:g}"
        hi = "" if math.isinf(high) else f" and <= {high:g}"
        raise SetupError(f"{where}: [session] {what} must be {lo}{hi}, got {value!r}")
    return float(value)


def parse_target_std(table: object, where: str = "<string>") -> dict[str, float]:
    """``[session] target_std`` (the raw table or None) checked: key -> target 1-sigma [deg, mm].

    Keys are :data:`TARGET_GROUPS` or parameter names (``"offset.q4"``); whether a name
    exists in the setup's model is checked where the model is known
    (:func:`optcal.planners.scoring.next_best_poses.parameter_targets`).
    """
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise SetupError(
            f"{where}: [session] target_std must be a table, e.g. {{ offset_deg = 0.01, base_mm = 0.05 }}"
        )
    out: dict[str, float] = {}
    for key, v in table.items():
        if key not in TARGET_GROUPS and key.split(".")[0] not in _NAME_GROUPS:
            raise SetupError(
                f"{where}: unknown key '{key}' in [session] target_std; valid keys: {', '.join(TARGET_GROUPS)}, "
                'or a parameter name such as "offset.q4"'
            )
        out[str(key)] = _number(v, f"target_std.{key}", where, 0.0, math.inf, True)
    return out


def parse_session(table: object, limb: Chain, measurer: Chain, where: str = "<string>") -> SessionSettings:
    """Parse the raw ``[session]`` TOML table (or None) for the limb and the measurer chains."""
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise SetupError(f"{where}: [session] must be a table")
    for key in table:
        if key not in _KEYS:
            raise SetupError(f"{where}: unknown key '{key}' in [session]; valid keys: {', '.join(_KEYS)}")
    parse_target_std(table.get("target_std"), where)
    speeds = table.get("speed_deg_s", {})
    if not isinstance(speeds, dict):
        raise SetupError(f"{where}: [session] speed_deg_s must be a table joint = deg/s, e.g. {{ q4 = 40 }}")
    names = list(limb.joint_names) + list(measurer.joint_names)
    for name, v in speeds.items():
        if name not in names:
            raise SetupError(
                f"{where}: [session] speed_deg_s names unknown joint '{name}'; joints: {', '.join(names)}"
            )
        _number(v, f"speed_deg_s.{name}", where, 0.0, math.inf, True)
    limb_deg = [float(speeds.get(n, DEFAULT_LIMB_SPEED_DEG_S)) for n in limb.joint_names]
    model = model_speed_limits_deg_s(measurer) or {}
    missing = [n for n in measurer.joint_names if n not in speeds and n not in model]
    if missing:
        raise SetupError(
            f"{where}: the measurer '{measurer.name}' has no speed limits in its model data: give "
            f"[session] speed_deg_s = {{ {', '.join(f'{n} = ...' for n in missing)} }}"
        )
    arm_deg = [float(speeds.get(n, model.get(n, 0.0))) for n in measurer.joint_names]
    limb_acc, arm_acc = _accelerations(table, limb, measurer, where)
    return SessionSettings(
        limb_speed_rad_s=deg_to_rad(np.array(limb_deg)),
        measurer_speed_rad_s=deg_to_rad(np.array(arm_deg)),
        speed_fraction=_number(
            table.get("speed_fraction", DEFAULT_SPEED_FRACTION), "speed_fraction", where, 0.0, 1.0, True
        ),
        dwell_s=_number(table.get("dwell_s", DEFAULT_DWELL_S), "dwell_s", where, 0.0, math.inf, False),
        resolution_rad=float(
            deg_to_rad(
                _number(
                    table.get("resolution_deg", DEFAULT_RESOLUTION_DEG),
                    "resolution_deg",
                    where,
                    0.0,
                    1.0,
                    True,
                )
            )
        ),
        limb_acceleration_rad_s2=limb_acc,
        measurer_acceleration_rad_s2=arm_acc,
        acceleration_fraction=_number(
            table.get("acceleration_fraction", DEFAULT_ACCELERATION_FRACTION),
            "acceleration_fraction",
            where,
            0.0,
            1.0,
            True,
        ),
        elbow_band_rad=float(
            deg_to_rad(
                _number(table.get("elbow_band_deg", DEFAULT_ELBOW_BAND_DEG), "elbow_band_deg", where, 0.0, 90.0, False)
            )
        ),
    )


def _accelerations(
    table: dict[str, Any], limb: Chain, measurer: Chain, where: str
) -> tuple[np.ndarray, np.ndarray]:
    """``(limb, measurer)`` acceleration limits [rad/s²]: ``acceleration_deg_s2``, else model data
    (:func:`~optcal.planners.session.acceleration_limits.model_acceleration_limits`), else the
    limb's default; a measurer joint with none is an error naming the key to set."""
    given = table.get("acceleration_deg_s2", {})
    if not isinstance(given, dict):
        raise SetupError(
            f"{where}: [session] acceleration_deg_s2 must be a table joint = deg/s², e.g. {{ q4 = 90 }}"
        )
    names = list(limb.joint_names) + list(measurer.joint_names)
    for name, v in given.items():
        if name not in names:
            raise SetupError(
                f"{where}: [session] acceleration_deg_s2 names unknown joint '{name}'; joints: {', '.join(names)}"
            )
        _number(v, f"acceleration_deg_s2.{name}", where, 0.0, math.inf, True)
    out = []
    for chain, default in ((limb, DEFAULT_LIMB_ACCELERATION_DEG_S2), (measurer, None)):
        model = model_acceleration_limits(chain)
        rad = np.array(
            [
                deg_to_rad(float(given[n])) if n in given else model[k]
                for k, n in enumerate(chain.joint_names)
            ]
        )
        missing = [n for n, v in zip(chain.joint_names, rad, strict=True) if not np.isfinite(v)]
        if missing and default is None:
            raise SetupError(
                f"{where}: the measurer '{chain.name}' has no acceleration limits in its model data: give "
                f"[session] acceleration_deg_s2 = {{ {', '.join(f'{n} = ...' for n in missing)} }}"
            )
        out.append(np.where(np.isfinite(rad), rad, deg_to_rad(default or 0.0)))
    return out[0], out[1]


def session_settings_of(setup: Setup) -> SessionSettings:
    """The ``[session]`` table of a :class:`~optcal.files.setup_file.Setup`, parsed (it needs a measurer)."""
    if setup.measurer is None:
        raise SetupError(f'{setup.path}: a session needs a measurer (e.g. measurer = "iiwa14")')
    return parse_session(setup.raw.get("session"), setup.chain, setup.measurer, setup.path)
