"""The rehearsal's settings: the engine's step, the limb's servo, the measurer's zero-impedance mode, the recording.

Every default is stated here and in ``docs/rehearse.md``; none is measured on
the lab's robots, so each can be set (``optcal.rehearse(..., settings=...)``,
``optcal rehearse --elbow-stiffness``).

- The limb is position-controlled by a stiff PD servo on its encoders,
  ``tau = kp (q_ref - q) + kv (qd_ref - qd)``, the references sampled from
  ``leg_trajectory.yaml`` as a ``joint_trajectory_controller`` samples them.
- The measurer is in zero-impedance mode: gravity compensated exactly (MuJoCo's
  ``gravcomp``), viscous joint damping, no stiffness, except an optional
  null-space stiffness that pulls the elbow toward the session's planned
  configuration (``elbow_stiffness_Nm_rad``; 0 = a free elbow).
- Masses: a link without an ``<inertial>`` in its URDF gets the mass and
  inertia of its capsules filled at ``density_kg_m3`` (1000 kg/m³ gives the
  iiwa 14 about 30 kg, its data sheet's 29.5 kg, and the AR-601M leg about
  10 kg); a link with neither gets ``min_link_mass_kg``. Every joint carries
  ``armature_kg_m2`` of reflected rotor inertia.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from optcal.errors import ArgumentError
from optcal.files.json_document import JsonObject

__all__ = ["RehearsalSettings"]


@dataclass(frozen=True)
class RehearsalSettings:
    """Settings of one rehearsal (SI units; defaults: the module docstring).

    Attributes:
        timestep_s: the engine's step [s] (the measurer's joint states are recorded at every step
            of a 1 ms step).
        control_period_s: how often the elbow's null-space torque and the load torques are
            recomputed [s] (held constant in between, as a 100 Hz controller would).
        limb_stiffness_Nm_rad, limb_damping_Nms_rad: the limb servo's kp [N·m/rad] and kv
            [N·m·s/rad] (N/m and N·s/m for a prismatic joint).
        measurer_damping_Nms_rad: the measurer's joint damping in zero-impedance mode [N·m·s/rad].
        elbow_stiffness_Nm_rad: null-space stiffness toward the planned configuration [N·m/rad];
            0 leaves the elbow free.
        armature_kg_m2: reflected rotor inertia of every joint [kg·m²].
        density_kg_m3: density of the capsules of links without an ``<inertial>`` [kg/m³].
        min_link_mass_kg: mass of a link with neither an inertial nor a capsule [kg].
        weld_time_constant_s, weld_impedance: the foot-flange weld's time constant [s] and impedance
            (MuJoCo ``solref`` and ``solimp``: a bolted flange is stiff, so as stiff as the step allows).
        distance_cutoff_m: distances between bodies farther apart than this read as this [m].
        limb_rate_hz, measurer_rate_hz, pose_rate_hz: rates of the recorded topics [Hz].
        limb_jitter_rad, measurer_jitter_rad: white noise per recorded joint sample [rad].
    """

    timestep_s: float = 0.001
    control_period_s: float = 0.01
    limb_stiffness_Nm_rad: float = 2.0e4
    limb_damping_Nms_rad: float = 400.0
    measurer_damping_Nms_rad: float = 5.0
    elbow_stiffness_Nm_rad: float = 0.0
    armature_kg_m2: float = 0.1
    density_kg_m3: float = 1000.0
    min_link_mass_kg: float = 0.01
    weld_time_constant_s: float = 0.002
    weld_impedance: float = 0.999
    distance_cutoff_m: float = 1.0
    limb_rate_hz: float = 500.0
    measurer_rate_hz: float = 1000.0
    pose_rate_hz: float = 100.0
    limb_jitter_rad: float = 1.4e-5
    measurer_jitter_rad: float = 1.0e-6

    def __post_init__(self) -> None:
        zero_ok = {"elbow_stiffness_Nm_rad", "measurer_damping_Nms_rad", "armature_kg_m2"}
        zero_ok |= {"limb_jitter_rad", "measurer_jitter_rad"}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ArgumentError(f.name, f"must be a finite number, got {v!r}")
            if v < 0 or (v == 0 and f.name not in zero_ok):
                raise ArgumentError(f.name, f"must be {'>= 0' if f.name in zero_ok else '> 0'}, got {v!r}")
        if not 0.0 < self.weld_impedance < 1.0:
            raise ArgumentError("weld_impedance", f"must lie in (0, 1), got {self.weld_impedance!r}")
        if self.weld_time_constant_s < 2 * self.timestep_s - 1e-15:
            raise ArgumentError(
                "weld_time_constant_s", f"must be at least twice timestep_s ({2 * self.timestep_s:g} s) to be stable"
            )
        for name in ("control_period_s", "limb_rate_hz", "measurer_rate_hz", "pose_rate_hz"):
            steps = self.steps_per(name)
            if steps < 1 or abs(steps - self._ratio(name)) > 1e-9:
                raise ArgumentError(name, f"must make a whole number of {self.timestep_s:g} s steps, got {getattr(self, name)!r}")

    def _ratio(self, name: str) -> float:
        v = getattr(self, name)
        return v / self.timestep_s if name.endswith("_s") else 1.0 / (v * self.timestep_s)

    def steps_per(self, name: str) -> int:
        """Engine steps per control period or per recorded sample of a rate (``"limb_rate_hz"`` …)."""
        return round(self._ratio(name))

    @property
    def elbow_held(self) -> bool:
        return self.elbow_stiffness_Nm_rad > 0

    def to_json(self) -> JsonObject:
        return {f.name: getattr(self, f.name) for f in fields(self)}
