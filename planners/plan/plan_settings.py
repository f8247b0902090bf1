"""The planner's settings: the setup's ``[plan]`` and ``[measurer_tcp]`` tables, in SI.

The core reads a setup's robots, frames, priors and noise
(:mod:`optcal.files.setup_file`) and keeps the tables the planner owns as they were
written; this module checks them (strict keys, types, ranges) and converts
them. :func:`optcal.load_setup` calls :func:`plan_settings` when it loads a
setup, so a mistake in ``[plan]`` is reported before any work, by every command.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from optcal.errors import SetupError
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import per_joint_entries
from optcal.files.toml_values import check_keys, finite_vector
from optcal.files.units import (
    deg_to_rad,
    joint_from_display,
    joint_to_display,
    joint_unit,
    mm_to_m,
    transform_from_xyz_rpy,
)
from optcal.planners.clearance.capsule_model import Obstacles, parse_obstacles

__all__ = ["PLAN_DEFAULTS", "PLAN_KEYS", "TCP_KEYS", "PlanSettings", "plan_settings"]

PLAN_DEFAULTS = {
    "joint_margin_deg": 2.0,
    "measurer_margin_deg": 5.0,
    "clearance_mm": 20.0,
    "min_manipulability": 0.0,
    "min_separation_deg": 2.0,
    "branch_margin_deg": 5.0,
    "robust_k": 3.0,
}
LOAD_KEYS = ("wrench_N", "wrench_Nm", "n_loads", "load_margin")
PLAN_KEYS = frozenset({*PLAN_DEFAULTS, "home_deg", "home_mm", "obstacles", *LOAD_KEYS})
DEFAULT_LOAD_MARGIN = 0.2
TCP_KEYS = frozenset({"xyz_m", "rpy_rad"})


@dataclass(frozen=True)
class PlanSettings:
    """The setup's optional ``[plan]`` and ``[measurer_tcp]`` tables, in SI.

    Attributes:
        joint_margin_rad: candidates stay this far inside the limb's limits.
        measurer_margin_rad: the measurer's joints stay this far inside its hard limits.
        clearance_m: bodies keep this surface distance (0 disables the check).
        min_manipulability: floor on the measurer's Yoshikawa manipulability
            ``sqrt(det(J J^T))`` (flange Jacobian, m and rad) at its configuration,
            away from its singularities (0 disables; the iiwa reaches about 0.15).
        home_rad: (n_joints,) where the lab session starts, or None (centre of the joint box).
        min_separation_rad: any two planned poses differ by at least this much in some joint
            (the largest joint difference) [rad]; 0 allows near-copies.
        obstacles: the ``[[plan.obstacles]]`` capsules (world frame).
        T_flange_tcp: (4, 4) the tool frame the measurer reports, in its flange frame.
        wrench_N, wrench_Nm: ``[plan]`` load magnitudes the measurer may apply along / about
            the tool's axes [N, N·m] (None: no loads planned; needs ``[model] compliance``).
        n_loads: loaded rows to plan (None: as many as poses).
        load_margin: fraction of each joint's torque limit kept free (default 0.2).
        branch_margin_rad: along a session the measurer's branch joints (the iiwa's a2, a4, a6)
            stay this far from 0, where its closed form changes branch [rad] (0 disables).
        robust_k: every pose and move also holds on the prior corners, the robots ``robust_k``
            prior stds from the nominal (:mod:`optcal.planners.pool.prior_corners`; 0: the nominal only).
    """

    joint_margin_rad: float
    measurer_margin_rad: float
    clearance_m: float
    min_manipulability: float
    home_rad: np.ndarray | None
    obstacles: Obstacles
    T_flange_tcp: np.ndarray
    wrench_N: float | None = None
    wrench_Nm: float | None = None
    n_loads: int | None = None
    load_margin: float = DEFAULT_LOAD_MARGIN
    min_separation_rad: float = float(np.deg2rad(PLAN_DEFAULTS["min_separation_deg"]))
    branch_margin_rad: float = float(np.deg2rad(PLAN_DEFAULTS["branch_margin_deg"]))
    robust_k: float = PLAN_DEFAULTS["robust_k"]

    @property
    def plans_loads(self) -> bool:
        return self.wrench_N is not None or self.wrench_Nm is not None


def _nonneg(value: object, what: str, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise SetupError(f"{path}: {what} must be a finite number >= 0, got {value!r}")
    return float(value)


def _home(setup: Setup, table: Mapping[str, Any], path: str) -> np.ndarray:
    """``[plan] home_deg`` (revolute joints, deg) and ``home_mm`` (prismatic joints, mm) in SI; others mid-range."""
    chain = setup.chain
    home = (chain.lower_rad + chain.upper_rad) / 2
    keys = ("home_deg", "home_mm")
    for key, name, k, v in per_joint_entries(chain, table, "[plan]", keys, "deg, e.g. { q4 = 30 }", path):
        (value,) = finite_vector([v], 1, f"[plan] {key}.{name}", path)
        prismatic = key == "home_mm"
        si = float(joint_from_display(value, prismatic))
        if not chain.lower_rad[k] - 1e-12 <= si <= chain.upper_rad[k] + 1e-12:
            lo, hi = joint_to_display([chain.lower_rad[k], chain.upper_rad[k]], prismatic)
            raise SetupError(
                f"{path}: [plan] {key}.{name} = {value:g} is outside the joint limits [{lo:g}, {hi:g}] "
                f"{joint_unit(prismatic)}; give a home pose within them"
            )
        home[k] = si
    return home


def _loads(setup: Setup, table: Mapping[str, Any], path: str) -> dict[str, Any]:
    """The ``[plan]`` load keys, checked (see :class:`PlanSettings`)."""
    out: dict[str, Any] = {}
    for key in ("wrench_N", "wrench_Nm"):
        if key in table:
            out[key] = _nonneg(table[key], f"[plan] {key}", path)
    if out and not getattr(setup, "compliance", False):
        raise SetupError(
            f"{path}: [plan] {', '.join(out)} plan loads for identifying compliances; set [model] compliance = true "
            "(or remove them)"
        )
    if "n_loads" in table:
        n = table["n_loads"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SetupError(f"{path}: [plan] n_loads must be a whole number >= 1, got {n!r}")
        out["n_loads"] = n
    if "load_margin" in table:
        m = _nonneg(table["load_margin"], "[plan] load_margin", path)
        if m >= 1.0:
            raise SetupError(
                f"{path}: [plan] load_margin must lie in [0, 1) (a fraction of each torque limit), got {m!r}"
            )
        out["load_margin"] = m
    if ("n_loads" in out or "load_margin" in out) and not ({"wrench_N", "wrench_Nm"} & set(out)):
        raise SetupError(f"{path}: [plan] n_loads and load_margin need wrench_N and/or wrench_Nm")
    return out


def plan_settings(setup: Setup) -> PlanSettings:
    """The planner's settings of ``setup`` (defaults where ``[plan]`` is absent)."""
    path, raw = setup.path, setup.raw
    table = raw.get("plan", {})
    check_keys("[plan]", table, PLAN_KEYS, path)
    values = {**PLAN_DEFAULTS, **{k: v for k, v in table.items() if k in PLAN_DEFAULTS}}
    home = _home(setup, table, path) if {"home_deg", "home_mm"} & set(table) else None
    obstacles = table.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise SetupError(f"{path}: [plan] obstacles must be an array of tables: [[plan.obstacles]]")
    tcp = raw.get("measurer_tcp", {})
    check_keys("[measurer_tcp]", tcp, TCP_KEYS, path)
    T_tcp = np.eye(4)
    if tcp:
        if "xyz_m" not in tcp or "rpy_rad" not in tcp:
            raise SetupError(f"{path}: [measurer_tcp] needs both xyz_m and rpy_rad")
        T_tcp = transform_from_xyz_rpy(
            finite_vector(tcp["xyz_m"], 3, "[measurer_tcp] xyz_m", path),
            finite_vector(tcp["rpy_rad"], 3, "[measurer_tcp] rpy_rad", path),
        )
    loads = _loads(setup, table, path)
    return PlanSettings(
        **loads,
        joint_margin_rad=float(
            deg_to_rad(_nonneg(values["joint_margin_deg"], "[plan] joint_margin_deg", path))
        ),
        measurer_margin_rad=float(
            deg_to_rad(_nonneg(values["measurer_margin_deg"], "[plan] measurer_margin_deg", path))
        ),
        clearance_m=float(mm_to_m(_nonneg(values["clearance_mm"], "[plan] clearance_mm", path))),
        min_manipulability=_nonneg(values["min_manipulability"], "[plan] min_manipulability", path),
        min_separation_rad=float(
            deg_to_rad(_nonneg(values["min_separation_deg"], "[plan] min_separation_deg", path))
        ),
        branch_margin_rad=float(
            deg_to_rad(_nonneg(values["branch_margin_deg"], "[plan] branch_margin_deg", path))
        ),
        robust_k=_nonneg(values["robust_k"], "[plan] robust_k", path),
        home_rad=home,
        obstacles=parse_obstacles(obstacles, path),
        T_flange_tcp=T_tcp,
    )
