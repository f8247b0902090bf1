"""The ``compensate`` job: joint commands that bring the calibrated limb where the nominal model would be.

::

    import optcal
    comp = optcal.compensate("examples/setup.toml", "out/cal/calibration.json", targets="examples/plan.csv")
    comp.write("out/comp")        # compensated.csv, compensation.json
    print(comp.summary())

Targets (:mod:`optcal.results.compensation`): a CSV read like a measurement
file (the setup's ``[measurements]`` units) whose joints are the commanded
joints and, when it has ``x, y, z`` (and ``a, b, c``), tool poses to reach
(else the nominal model's poses at the commanded joints, the nominal robot in
the calibrated frames); its wrench columns load the targets. Or a joint
trajectory (``leg_trajectory.yaml``, a ROS 2 ``JointTrajectory``): every
point's positions are compensated, velocities and accelerations mapped by the
derivative of the compensation (forward differences of the solved map), times
kept; written as ``compensated_trajectory.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optcal.app.job_inputs import as_setup
from optcal.app.job_result import WrittenResult
from optcal.errors import ArgumentError, DataError
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.measurement_file import read_poses, write_pose_list_text
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.files.units import m_to_mm, rad_to_deg
from optcal.identification.identification_problem import IdentificationProblem
from optcal.results.calibration_file import CalibratedModel, calibrated_model
from optcal.results.compensation import CompensationResult, compensate_targets

if TYPE_CHECKING:
    from optcal.planners.session.controller_interpolation import JointTrajectory

__all__ = ["SCHEMA", "Compensation", "compensate"]

SCHEMA = "optcal.compensation/1"
_STEP = 1e-6  # [rad or m] along a velocity, for the derivative of the compensation


@dataclass(frozen=True)
class Compensation(WrittenResult):
    """The ``compensate`` job's result.

    Attributes:
        setup, model: the setup and the calibration read back.
        result: per target the compensated joints, residual and predicted error.
        targets_from: ``"nominal"`` (the nominal model at the commanded joints) or ``"poses"`` (given tool poses).
        trajectory: the compensated joint trajectory (:class:`~optcal.planners.session.controller_interpolation.JointTrajectory`), or None.
        inputs: the files read.
    """

    setup: Setup
    model: CalibratedModel
    result: CompensationResult
    targets_from: str
    trajectory: JointTrajectory | None = None
    inputs: tuple[str, ...] = ()

    def _display(self, q: np.ndarray) -> np.ndarray:
        slides = self.setup.chain.prismatic
        return np.where(slides, m_to_mm(q), rad_to_deg(q))

    def to_json(self) -> JsonObject:
        """``compensation.json`` (schema ``optcal.compensation/1``; deg, mm for prismatic joints)."""
        r, chain = self.result, self.setup.chain
        units = ["mm" if s else "deg" for s in chain.prismatic]
        ori = r.orientation_error_deg
        q_c, q, defl = self._display(r.q_commanded_rad), self._display(r.q_rad), self._display(r.deflection_rad)
        targets: list[JsonValue] = []
        for i, label in enumerate(r.labels):
            targets.append(
                {
                    "target": label,
                    "commanded": dict(zip(chain.joint_names, q_c[i].tolist(), strict=True)),
                    "compensated": dict(zip(chain.joint_names, q[i].tolist(), strict=True)),
                    "correction": dict(zip(chain.joint_names, (q[i] - q_c[i]).tolist(), strict=True)),
                    "deflection": dict(zip(chain.joint_names, defl[i].tolist(), strict=True)),
                    "residual_position_mm": float(r.position_error_mm[i]),
                    "residual_orientation_deg": None if ori is None else float(ori[i]),
                    "predicted_std_xyz_mm": [float(v) for v in r.predicted_std_mm[i]],
                    "predicted_std_rot_deg": [float(v) for v in r.predicted_std_deg[i]],
                }
            )
        return {
            "schema": SCHEMA,
            "calibration": self.model.source,
            "targets_from": self.targets_from,
            "convention": "commands are encoder values q (t = q + dq); the targets are the nominal model's tool "
            "poses at the commanded joints (nominal robot, calibrated base and tool)"
            if self.targets_from == "nominal"
            else "commands are encoder values q (t = q + dq); the targets are the given tool poses",
            "encoder_side": self.setup.measurements.encoder_side,
            "units": dict(zip(chain.joint_names, units, strict=True)),
            "n_targets": len(r.labels),
            "iterations": r.iterations,
            "max_residual_position_mm": float(r.position_error_mm.max()),
            "max_residual_orientation_deg": None if ori is None else float(ori.max()),
            "max_correction": self._max_correction(),
            "targets": targets,
        }

    def files(self) -> dict:
        """File name -> text: ``compensated.csv`` (a pose list of the compensated joints, deg / mm, with the
        residuals and the predicted error), ``compensation.json`` and, for a trajectory,
        ``compensated_trajectory.yaml``."""
        r = self.result
        extra = {"target": list(r.labels), "position_residual_mm": list(r.position_error_mm)}
        if r.orientation_error_deg is not None:
            extra["orientation_residual_deg"] = list(r.orientation_error_deg)
        extra["predicted_std_mm"] = list(np.linalg.norm(r.predicted_std_mm, axis=1))
        extra["predicted_std_deg"] = list(np.linalg.norm(r.predicted_std_deg, axis=1))
        chain = self.setup.chain
        out = {
            "compensated.csv": write_pose_list_text(chain.joint_names, r.q_rad, extra, prismatic=chain.prismatic),
            "compensation.json": json_text(self.to_json()),
        }
        if self.trajectory is not None:
            from optcal.planners.session.trajectory_yaml import joint_trajectory_yaml

            out["compensated_trajectory.yaml"] = joint_trajectory_yaml(self.trajectory)
        return out

    def _max_correction(self) -> dict[str, float]:
        """Joint -> the largest correction over the targets [deg; mm for a prismatic joint]."""
        r = self.result
        q_c, q = self._display(r.q_commanded_rad), self._display(r.q_rad)
        return dict(zip(self.setup.chain.joint_names, np.abs(q - q_c).max(axis=0).tolist(), strict=True))

    def summary(self) -> str:
        r, chain = self.result, self.setup.chain
        units = dict(zip(chain.joint_names, ["mm" if s else "deg" for s in chain.prismatic], strict=True))
        worst = (
            ", ".join(f"{k} {v:.3g} {units[k]}" for k, v in self._max_correction().items() if v > 0) or "none"
        )
        ori = None if r.orientation_error_deg is None else float(r.orientation_error_deg.max())
        return "\n".join(
            [
                f"compensated {len(r.labels)} targets ({'the nominal model at the commanded joints' if self.targets_from == 'nominal' else 'given tool poses'}) "
                f"in {r.iterations} Gauss-Newton steps, every joint within its limits",
                f"  largest correction per joint: {worst}",
                f"  residual: max {float(r.position_error_mm.max()):.3g} mm"
                + ("" if ori is None else f", {ori:.3g} deg")
                + f"; predicted error of the compensated poses (calibration's covariance): up to "
                f"{np.linalg.norm(r.predicted_std_mm, axis=1).max():.3g} mm",
            ]
        )


def _problem(setup: Setup, model: CalibratedModel, poses: PoseSet, session) -> tuple[IdentificationProblem, str]:
    """The calibrated model on the targets (given tool poses, else the nominal model's at the joints)."""
    problem = model.problem(setup, poses, session)
    if poses.T_world_tool is not None:
        # (imported here: it loads scipy.optimize, 0.4 s, which targets at the commanded joints do not need)
        from optcal.solvers.calibration import check_file_conventions

        check_file_conventions(setup, poses)  # targets in metres read as mm: "not reached" would hide the unit
        return problem, "poses"
    T = problem.predict(problem.zero())  # nominal robot (rigid), calibrated frames, at the commanded joints
    return problem.replace(T_world_tool_measured=T, use_orientation=True), "nominal"


def _solve(setup, model, poses, session) -> tuple[CompensationResult, str]:
    problem, source = _problem(setup, model, poses, session)
    x = model.x_on(problem)
    try:
        result = compensate_targets(problem, x, poses.q_rad, model.covariance_on(problem), not problem.use_orientation)
    except DataError as err:  # name the file the target came from
        raise DataError(f"{poses.source}: {err}") from None
    return result, source


def _trajectory(setup: Setup, model: CalibratedModel, path, session):
    from optcal.planners.plan.trajectory_file import read_joint_trajectory
    from optcal.planners.session.controller_interpolation import JointTrajectory

    names = setup.chain.joint_names
    traj, cols = read_joint_trajectory(path, names)
    labels = tuple(f"point {k + 1} (t = {t:.9g} s)" for k, t in enumerate(traj.t_s))
    q_c = traj.positions[:, cols]
    result, _ = _solve(setup, model, PoseSet(names, q_c, labels=labels, source=str(path)), session)

    def mapped(rates):  # derivative of the compensation along each point's rates
        if rates is None:
            return None
        r = rates[:, cols]
        size = np.linalg.norm(r, axis=1)
        h = np.where(size > 0, _STEP / np.where(size > 0, size, 1.0), 0.0)
        moved, _ = _solve(setup, model, PoseSet(names, q_c + h[:, None] * r, labels=labels, source=str(path)), session)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = (moved.q_rad - result.q_rad) / h[:, None]
        return np.where(size[:, None] > 0, out, 0.0)

    vel = traj.velocities
    acc = traj.accelerations
    return result, JointTrajectory(names, traj.t_s, result.q_rad, mapped(vel), mapped(acc))


def compensate(setup, calibration, *, targets=None, trajectory=None, session: str | None = None) -> Compensation:
    """Compensated joint commands (``optcal compensate``): give ``targets`` (a CSV or :class:`PoseSet`) or
    ``trajectory`` (a ``leg_trajectory.yaml``); ``session`` names the calibration's mounting when it has several."""
    if (targets is None) == (trajectory is None):
        raise ArgumentError("targets", "or trajectory: give exactly one (a target CSV or a joint trajectory YAML)")
    setup = as_setup(setup)
    model = calibrated_model(setup, calibration)
    inputs = tuple(p for p in (setup.path, model.source) if p != "<memory>")
    if trajectory is not None:
        result, traj = _trajectory(setup, model, trajectory, session)
        return Compensation(setup, model, result, "nominal", traj, (*inputs, str(trajectory)))
    if isinstance(targets, PoseSet):
        poses = targets
    else:
        poses = read_poses(
            targets, setup.chain.joint_names, fmt=setup.measurements, prismatic=setup.chain.prismatic, argument="targets"
        )
    result, source = _solve(setup, model, poses, session)
    return Compensation(setup, model, result, source, None, (*inputs, poses.source))
