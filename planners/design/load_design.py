"""Loads for an elastostatic calibration: which wrench to apply at which pose.

For each pose a candidate set of wrenches the measurer may apply to the limb's
tool (:func:`candidate_wrenches`: none, and ``± wrench_N`` along each of the
tool's axes, ``± wrench_Nm`` about each) is kept where it respects both robots'
joint torque limits with a margin (:func:`feasible_loads`): the limb's
``|J_limb^T w| <= (1 - margin) · effort`` (its URDF's efforts) and the
measurer's ``|J_measurer^T w| <= (1 - margin) · limit`` at its configuration
(the iiwa 14's data-sheet limits, :mod:`optcal.statics.effort_limits`; gravity and the
measurer's own dynamics are not counted: the margin covers them). The design
then picks ``k`` (pose, load) rows by greedy D-optimality on the identification
problem with compliance (:func:`plan_loads`); several rows at one pose are
several loads measured without moving.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.files.json_document import JsonObject
from optcal.identification.design_information import design_information
from optcal.identification.identifiability import analyse_identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.design.greedy_design import greedy
from optcal.planners.plan.plan_settings import DEFAULT_LOAD_MARGIN, PlanSettings
from optcal.statics.effort_limits import effort_limits
from optcal.statics.joint_torque import joint_torques

if TYPE_CHECKING:
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import Setup

__all__ = [
    "LoadPlan",
    "candidate_wrenches",
    "feasible_loads",
    "loaded_problem",
    "plan_loads",
    "plan_session_loads",
    "predicted_std",
]


def candidate_wrenches(wrench_N: float, wrench_Nm: float) -> np.ndarray:
    """(L, 6) candidate wrenches ``[f; m]`` in the tool frame's axes [N, N·m]: row 0 none, then
    ``± wrench_N`` along x, y, z and ``± wrench_Nm`` about x, y, z (a magnitude of 0 drops its rows)."""
    for name, v in (("wrench_N", wrench_N), ("wrench_Nm", wrench_Nm)):
        if not np.isfinite(v) or v < 0:
            raise ArgumentError(name, f"must be a finite number >= 0, got {v!r}")
    rows = [np.zeros(6)]
    for k, mag in ((0, wrench_N), (3, wrench_Nm)):
        if mag > 0:
            for axis in range(3):
                for sign in (1.0, -1.0):
                    w = np.zeros(6)
                    w[k + axis] = sign * mag
                    rows.append(w)
    return np.array(rows)


def feasible_loads(
    setup: Setup,
    q_rad: npt.ArrayLike,
    a_rad: npt.ArrayLike,
    wrenches_tool: npt.ArrayLike,
    T_flange_tcp: npt.ArrayLike | None = None,
    margin: float = DEFAULT_LOAD_MARGIN,
) -> np.ndarray:
    """(N, L) bool: wrench l (tool axes, (L, 6)) is within both robots' torque limits at pose i.

    ``q_rad`` (N, n) the limb's readings, ``a_rad`` (N, 7) the measurer's configuration
    (NaN rows: unknown, only the unloaded candidate kept). The torques are evaluated
    on the nominal model.
    """
    if not 0.0 <= margin < 1.0:
        raise ArgumentError("margin", f"must lie in [0, 1), got {margin!r}")
    q = np.asarray(q_rad, dtype=float)
    W = np.asarray(wrenches_tool, dtype=float)
    N, L = q.shape[0], W.shape[0]
    ok = np.ones((N, L), bool)
    limb_limit = (1.0 - margin) * effort_limits(setup.chain)
    T_world_base, T_foot_tool = setup.planning_frames()
    T_tcp = np.eye(4) if T_flange_tcp is None else np.asarray(T_flange_tcp, dtype=float)
    arm = setup.measurer
    a = None if arm is None else np.asarray(a_rad, dtype=float)
    known = np.ones(N, bool) if a is None else np.all(np.isfinite(a), axis=1)
    for c in range(L):
        w = np.broadcast_to(W[c], (N, 6))
        tau = joint_torques(setup.chain, q, T_world_base, T_foot_tool, w, "tool")
        ok[:, c] &= np.all(np.abs(tau) <= limb_limit, axis=1)
        if arm is not None and a is not None and np.any(W[c]):
            arm_limit = (1.0 - margin) * effort_limits(arm)
            tau_arm = np.zeros((N, arm.n_joints))
            if known.any():
                tau_arm[known] = joint_torques(arm, a[known], np.eye(4), T_tcp, w[known], "tool")
            ok[:, c] &= known & np.all(np.abs(tau_arm) <= arm_limit, axis=1)
    return ok


def loaded_problem(
    problem: IdentificationProblem, q_rad: npt.ArrayLike, wrenches: npt.ArrayLike, wrench_frame: str = "world"
) -> IdentificationProblem:
    """The design problem of rows ``(q_rad[i], wrenches[i])`` (a plan: no measurements)."""
    return problem.replace(
        q_rad=np.asarray(q_rad, dtype=float),
        wrench=np.asarray(wrenches, dtype=float),
        wrench_frame=wrench_frame,
        T_world_tool_measured=None,
        p_markers_measured=None,
        pose_labels=None,
        torque_point=None,
    )


def _world(problem: IdentificationProblem, q_rad: np.ndarray, wrenches_tool: npt.ArrayLike) -> np.ndarray:
    """Tool-axes wrenches (N, 6) expressed in the world frame on the nominal model."""
    T = problem.T_world_base0 @ fk(problem.chain, q_rad) @ problem.T_foot_tool0
    R = T[:, :3, :3]
    w = np.asarray(wrenches_tool, dtype=float)
    return np.concatenate(
        [np.einsum("nij,nj->ni", R, w[:, :3]), np.einsum("nij,nj->ni", R, w[:, 3:])], axis=1
    )


@dataclass(frozen=True)
class LoadPlan:
    """A design of (pose, load) rows.

    Attributes:
        pose_index: (k,) which of the given poses each row measures.
        wrench_tool: (k, 6) the wrench of each row in the tool frame's axes [N, N·m].
        wrench_world: (k, 6) the same in the measurer's base frame (nominal model).
        problem: the design's identification problem (a plan), rows in pick order.
        n_candidates: feasible (pose, load) candidates the design chose from.
        criterion: ``"D"`` or ``"G"`` (mean predicted variance of the test poses under their loads).
        test_problem: the test rows (poses and test wrenches) for ``"G"``, else None.
    """

    pose_index: np.ndarray
    wrench_tool: np.ndarray
    wrench_world: np.ndarray
    problem: IdentificationProblem
    n_candidates: int
    criterion: str = "D"
    test_problem: IdentificationProblem | None = None

    def test_position_std_m(self) -> np.ndarray | None:
        """(T,) predicted std of the tool position at each test pose under its test wrench [m]
        (``sqrt(trace(Σ_p) / 3)``, the deflection-compensation error per axis), or None (no test
        poses, or a design that leaves a direction undetermined)."""
        if self.test_problem is None:
            return None
        info = design_information(self.problem)
        C = info.covariance()
        if C is None:
            return None
        est = info.estimated
        B = (
            self.test_problem.pose_jacobians(self.test_problem.zero())[:, :3, est]
            * self.problem.noise.sigma_position_m
        )
        return np.sqrt(np.einsum("tip,pq,tiq->t", B, C, B) / 3.0)

    @property
    def n_loaded(self) -> int:
        return int(np.count_nonzero(np.any(self.wrench_tool != 0, axis=1)))

    def to_json(self, setup: Setup | None = None) -> JsonObject:
        """``plan.json``'s ``loads``: rows, loaded rows, candidates, predicted compliance stds [deg/(N·m)]."""
        reg = self.problem.parameters
        std = self.compliance_std()
        test_std = None if self.test_problem is None else self.test_position_std_m()
        return {
            "n_rows": int(self.pose_index.size),
            "n_loaded": self.n_loaded,
            "n_candidates": self.n_candidates,
            "wrench_frame": None if setup is None else setup.measurements.wrench_frame,
            "criterion": f"{self.criterion} (greedy, every pose's unloaded row kept)",
            "test_position_std_mm": None if test_std is None else [float(v * 1e3) for v in test_std],
            "predicted_compliance_std": {
                reg[i].joint: None if not np.isfinite(v) else float(v * reg[i].to_display)
                for i, v in zip(reg.group_indices("compliance"), std, strict=True)
            },
            "units": {"predicted_compliance_std": "deg/(N·m) (prismatic: mm/N)"},
        }

    def compliance_std(self) -> np.ndarray:
        """(n_joints,) predicted 1-sigma of each compliance [rad/(N·m)] (NaN: undetermined)."""
        return predicted_std(self.problem, "compliance")


def predicted_std(problem: IdentificationProblem, group: str) -> np.ndarray:
    """Predicted 1-sigma (Cramér-Rao, priors included) of one group's parameters; NaN where the
    design leaves them to the datum rule."""
    info = design_information(problem)
    est = info.estimated
    C = info.covariance()
    std = np.full(problem.n_parameters, np.nan)
    if C is not None:
        std[est] = np.sqrt(np.diag(C))
    return std[problem.parameters.group_indices(group)]


def plan_loads(
    problem: IdentificationProblem,
    q_rad: npt.ArrayLike,
    feasible: np.ndarray,
    wrenches_tool: npt.ArrayLike,
    k: int,
    criterion: str = "D",
    keep_unloaded: bool = False,
    test_problem: IdentificationProblem | None = None,
) -> LoadPlan:
    """Pick ``k`` (pose, load) rows of the feasible candidates by greedy ``criterion``.

    ``problem`` is a design problem with ``compliance.<joint>`` parameters (its poses are
    ignored); ``feasible`` (N, L) from :func:`feasible_loads`; ``wrenches_tool`` (L, 6).
    ``keep_unloaded``: every pose's unloaded row (``wrenches_tool[0]`` = 0) is in the design
    (counted in ``k``), the loads are added to them; the rows are then in pose order.
    ``test_problem``: test poses with their test wrenches (:func:`loaded_problem`); with it
    the criterion is ``"G"``: the mean predicted variance of their tool poses.
    """
    if not problem.parameters.group_indices("compliance").size:
        raise ArgumentError("problem", "needs compliance parameters ([model] compliance = true)")
    q = np.asarray(q_rad, dtype=float)
    W = np.asarray(wrenches_tool, dtype=float)
    pose, load = np.nonzero(np.asarray(feasible, bool))
    if pose.size < k:
        raise ArgumentError(
            "k", f"asks for {k} rows but only {pose.size} (pose, load) candidates are feasible"
        )
    cand = loaded_problem(problem, q[pose], _world(problem, q[pose], W[load]))
    ident = analyse_identifiability(cand)
    est = np.flatnonzero(ident.estimated)
    blocks = cand.pose_jacobians(cand.zero())[:, :, est]
    prior = np.zeros(cand.n_parameters)
    prior[cand.prior_index] = 1.0 / cand.prior_std**2
    F0 = np.diag(prior[est])
    forced = np.zeros(0, dtype=int)
    if keep_unloaded:
        if np.any(W[0]):
            raise ArgumentError("wrenches_tool", "row 0 must be the unloaded candidate (zeros) to keep it")
        forced = np.flatnonzero(load == 0)
        if forced.size > k:
            raise ArgumentError("k", f"must be at least the {forced.size} unloaded rows kept")
    test_blocks = None
    if test_problem is not None:
        criterion = "G"
        test_blocks = test_problem.pose_jacobians(test_problem.zero())[:, :, est]
    picked = greedy(
        blocks, k, F0=F0, criterion=criterion, forced=forced, test_blocks=test_blocks, g_mode="mean"
    )
    if keep_unloaded:  # measuring order: pose by pose, the unloaded row first
        picked = picked[np.lexsort((load[picked], pose[picked]))]
    rows = cand.subset(picked)
    wrench = (
        rows.wrench if rows.wrench is not None else np.zeros((rows.n_poses, 6))
    )  # the candidates carry theirs
    return LoadPlan(pose[picked], W[load[picked]], wrench, rows, int(pose.size), criterion, test_problem)


def plan_session_loads(
    setup: Setup,
    q_rad: npt.ArrayLike,
    q_measurer_rad: np.ndarray,
    settings: PlanSettings,
    n_loads: int | None = None,
    test_poses: PoseSet | None = None,
) -> LoadPlan:
    """Loads for planned poses (``[plan] wrench_N, wrench_Nm``): each pose measured unloaded,
    plus ``n_loads`` loaded rows (default ``settings.n_loads``, else one per pose) at those
    poses chosen by greedy D-optimality within both robots' torque limits; with
    ``test_poses`` (a :class:`~optcal.files.measurement_file.PoseSet` with a wrench, in the axes of
    ``[measurements] wrench_frame``) by the test-pose criterion G instead."""
    from optcal.files.pose_set import PoseSet
    from optcal.identification.problem_from_setup import build_problem

    q = np.asarray(q_rad, dtype=float)
    W = candidate_wrenches(settings.wrench_N or 0.0, settings.wrench_Nm or 0.0)
    ok = feasible_loads(setup, q, q_measurer_rad, W, settings.T_flange_tcp, settings.load_margin)
    n = n_loads if n_loads is not None else settings.n_loads if settings.n_loads is not None else len(q)
    n = min(n, int(ok[:, 1:].sum()))
    design = build_problem(setup, PoseSet(setup.chain.joint_names, q[:1]))
    test = None
    if test_poses is not None and test_poses.wrench is not None:
        test = loaded_problem(design, test_poses.q_rad, test_poses.wrench, setup.measurements.wrench_frame)
    return plan_loads(design, q, ok, W, len(q) + n, keep_unloaded=True, test_problem=test)
