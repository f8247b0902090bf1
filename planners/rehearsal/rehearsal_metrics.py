"""What happened in a rehearsal, accumulated block by block: deviations, clearance, contacts, torques, limits, the branch.

:class:`RehearsalMetrics` reads every :class:`~optcal.planners.rehearsal.session_drive.DriveBlock`
as it comes (a second at a time) and keeps only the running extremes, the
contacts and a 100 Hz time line, so a session of any length fits in memory.
Per step: the measurer's deviation from the planned ``a1 … a7`` (linear
between the waypoints of ``session.csv``), the distances of the checked body
pairs (contact: below 0; touches of one pair less than 0.1 s apart are one
contact), each joint's torque and limits (the limb's from the setup, the
measurer's hard ones; 0.01° of overshoot is the servo's, not a limit passed),
the limb's tracking error and the weld's gap. Per control period (100 Hz): the elbow
angle against the plan's, the branch (the configuration must stay the
closed-form solution of the session's branch at its own elbow angle, to
0.06°), and the foot's commanded against its actual tool frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from optcal.errors import ModelError
from optcal.files.json_document import JsonObject
from optcal.files.setup_file import Setup
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import fk
from optcal.kinematics.rigid_motion import log_so3
from optcal.planners.reachability.spherical_arm_ik import SphericalArm
from optcal.planners.rehearsal.physics_model import PhysicsModel
from optcal.planners.rehearsal.planned_session import PlannedSession
from optcal.planners.rehearsal.rehearsal_result import (
    BranchCheck,
    Contact,
    DwellReport,
    LimitEvent,
    MoveReport,
    RehearsalResult,
    Timeline,
    TorquePeak,
)
from optcal.planners.rehearsal.session_drive import DriveBlock
from optcal.planners.session.transition_check import branch_solution
from optcal.statics.effort_limits import effort_limits

__all__ = ["RehearsalMetrics", "configuration_branch"]

_ON_BRANCH_RAD = 1e-3  # a configuration this close to its branch's solution is on it
_LIMIT_TOL_RAD = np.deg2rad(0.01)  # a servo's overshoot at a limit below this is not flagged
_MERGE_GAP_S = 0.1  # touches of one pair of bodies this close in time are one contact


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


def _branch_distance(
    arm: SphericalArm, q: np.ndarray, branches: Sequence[int] = range(8), psi: np.ndarray | None = None
) -> np.ndarray:
    """(K, B): how far [rad] each configuration (K, 7) is from each branch's solution at its own elbow angle."""
    T = fk(arm.chain, q)
    psi = arm.arm_angle(q) if psi is None else psi
    out = np.empty((q.shape[0], len(branches)))
    for k, b in enumerate(branches):
        with np.errstate(invalid="ignore"):
            d = np.max(np.abs(_wrap(branch_solution(arm, T, b, psi) - q)), axis=1)
        out[:, k] = np.where(np.isfinite(d), d, np.inf)
    return out


def configuration_branch(arm: SphericalArm, q_rad: npt.ArrayLike) -> np.ndarray:
    """The branch (K,) each configuration (K, 7) [rad] sits on (the nearest branch's solution)."""
    return np.argmin(_branch_distance(arm, np.atleast_2d(np.asarray(q_rad, float))), axis=1)


def _angle(R: np.ndarray) -> np.ndarray:
    """Rotation angles (K,) [rad] of rotations (K, 3, 3)."""
    return np.linalg.norm(log_so3(R), axis=-1)


class RehearsalMetrics:
    """The running account of a rehearsal (module docstring); :meth:`add` each block, then :meth:`report`."""

    def __init__(
        self,
        setup: Setup,
        session: PlannedSession,
        pm: PhysicsModel,
        limb: Chain,
        T_world_base: np.ndarray,
        T_foot_tool: np.ndarray,
        offsets_rad: np.ndarray,
        period_steps: int,
    ) -> None:
        self.setup, self.session, self.pm, self.limb = setup, session, pm, limb
        self.T_world_base, self.T_foot_tool, self.dq = T_world_base, T_foot_tool, offsets_rad
        self.period = period_steps
        self.starts = np.array([s.start_s for s in session.segments])
        self.measurer = setup.planning_measurer()
        S, n, m = len(session.segments), limb.n_joints, self.measurer.n_joints
        self.dev, self.dev_joint = np.zeros(S), np.zeros(S, int)
        self.drift = np.full(S, np.nan)
        self.clear, self.clear_pair = np.full(S, np.inf), np.full(S, -1)
        self.foot_m, self.foot_rad = np.zeros(S), np.zeros(S)
        self.limb_lo, self.limb_hi = np.full((S, n), np.inf), np.full((S, n), -np.inf)
        self.arm_lo, self.arm_hi = np.full((S, m), np.inf), np.full((S, m), -np.inf)
        self.limits = np.concatenate([effort_limits(setup.chain), effort_limits(self.measurer)])
        self.peak, self.peak_t = np.zeros(n + m), np.zeros(n + m)
        self.limb_err = np.zeros(n)
        self.weld_m = self.weld_rad = 0.0
        self.min_clear = np.inf
        self.min_clear_t: float | None = None
        self.min_clear_pair = -1
        self.open: dict[int, list[float]] = {}  # pair -> [start_s, depth, where]
        self.contacts: list[Contact] = []
        self.last_contact: dict[int, int] = {}  # pair -> index of its latest contact
        self.limit_events: dict[tuple[str, str], LimitEvent] = {}
        self.series: list[np.ndarray] = []
        self.arm: SphericalArm | None
        try:
            self.arm = SphericalArm.from_chain(self.measurer)
        except ModelError:
            self.arm = None
        branch = session.branch
        if branch is None and self.arm is not None:
            branch = int(configuration_branch(self.arm, session.q_measurer_rad[:1])[0])
        self.branch = BranchCheck(branch)

    def where(self, t_s: float) -> str:
        """The label of the move or dwell at time ``t_s``."""
        k = int(np.clip(np.searchsorted(self.starts, t_s, side="right") - 1, 0, self.starts.size - 1))
        return self.session.segments[k].label

    def add(self, block: DriveBlock) -> None:
        """Account for one block of steps."""
        seg = np.clip(np.searchsorted(self.starts, block.t_s, side="right") - 1, 0, self.starts.size - 1)
        a_plan = self.session.planned_measurer_rad(block.t_s)
        dev = np.abs(block.q_measurer_rad - a_plan)
        self._per_segment(seg, dev, block)
        self._torques_and_limits(block)
        self._contacts(block)
        sub = np.arange(self.period - 1, block.t_s.size, self.period)
        drift = self._elbow_and_branch(block, sub, a_plan[sub], seg[sub])
        self._foot(block, sub, seg[sub])
        self._timeline(block, dev.max(axis=1), drift, sub)

    def _per_segment(self, seg: np.ndarray, dev: np.ndarray, block: DriveBlock) -> None:
        row = dev.max(axis=1)
        for s in np.unique(seg):
            rows = np.flatnonzero(seg == s)
            k = rows[np.argmax(row[rows])]
            if row[k] > self.dev[s]:
                self.dev[s], self.dev_joint[s] = row[k], int(np.argmax(dev[k]))
            d = block.distance_m[rows]
            if d.size and d.shape[1]:
                j = np.unravel_index(np.argmin(d), d.shape)
                if d[j] < self.clear[s]:
                    self.clear[s], self.clear_pair[s] = d[j], j[1]
            q_enc = block.q_limb_rad[rows] - self.dq
            self.limb_lo[s] = np.minimum(self.limb_lo[s], q_enc.min(axis=0))
            self.limb_hi[s] = np.maximum(self.limb_hi[s], q_enc.max(axis=0))
            self.arm_lo[s] = np.minimum(self.arm_lo[s], block.q_measurer_rad[rows].min(axis=0))
            self.arm_hi[s] = np.maximum(self.arm_hi[s], block.q_measurer_rad[rows].max(axis=0))
        if block.distance_m.shape[1]:
            j = np.unravel_index(np.argmin(block.distance_m), block.distance_m.shape)
            if block.distance_m[j] < self.min_clear:
                self.min_clear, self.min_clear_t, self.min_clear_pair = (
                    float(block.distance_m[j]),
                    float(block.t_s[j[0]]),
                    int(j[1]),
                )
        err = np.abs(block.q_limb_rad - self.dq - block.q_limb_ref_rad).max(axis=0)
        self.limb_err = np.maximum(self.limb_err, err)
        gap = np.linalg.norm(block.limb_tool_m - block.measurer_tool_m, axis=1).max()
        turn = _angle(np.swapaxes(block.limb_tool_R, 1, 2) @ block.measurer_tool_R).max()
        self.weld_m, self.weld_rad = max(self.weld_m, float(gap)), max(self.weld_rad, float(turn))

    def _torques_and_limits(self, block: DriveBlock) -> None:
        tau = np.abs(np.concatenate([block.tau_limb_Nm, block.tau_measurer_Nm], axis=1))
        k = np.argmax(tau, axis=0)
        top = tau[k, np.arange(tau.shape[1])]
        better = top > self.peak
        self.peak[better], self.peak_t[better] = top[better], block.t_s[k[better]]
        for robot, chain, q in (
            ("limb", self.setup.chain, block.q_limb_rad - self.dq),
            ("measurer", self.measurer, block.q_measurer_rad),
        ):
            below = q < chain.lower_rad - _LIMIT_TOL_RAD
            above = q > chain.upper_rad + _LIMIT_TOL_RAD
            for j in np.flatnonzero((below | above).any(axis=0)):
                key = (robot, chain.joint_names[j])
                past = np.where(below[:, j], chain.lower_rad[j] - q[:, j], q[:, j] - chain.upper_rad[j])
                i = int(np.argmax(past))  # the worst instant of this block
                limit = chain.lower_rad[j] if below[i, j] else chain.upper_rad[j]
                first = self.limit_events.get(key)
                if first is None:
                    t = float(block.t_s[np.flatnonzero(below[:, j] | above[:, j])[0]])
                    self.limit_events[key] = LimitEvent(robot, key[1], t, float(q[i, j]), float(limit), self.where(t))
                elif abs(q[i, j] - limit) > abs(first.value_rad - first.limit_rad):
                    self.limit_events[key] = LimitEvent(robot, key[1], first.t_s, float(q[i, j]), float(limit), first.move)

    def _contacts(self, block: DriveBlock) -> None:
        """Runs of steps with a pair below 0 distance; a run still on at the block's end stays open."""
        inside = block.distance_m < 0.0
        for p in sorted(set(np.flatnonzero(inside.any(axis=0)).tolist()) | set(self.open)):
            was = self.open.pop(p, None)  # [start_s, depth_m, last_s] of a run from an earlier block
            edges = np.diff(np.concatenate([[was is not None], inside[:, p]]).astype(np.int8))
            starts = [int(i) for i in np.flatnonzero(edges == 1)]
            ends = [int(i) for i in np.flatnonzero(edges == -1)]  # the first clear step after each run
            if was is not None:
                starts.insert(0, -1)
            for k, s in enumerate(starts):
                lo, hi = max(s, 0), ends[k] if k < len(ends) else block.t_s.size
                run = was if s < 0 and was is not None else [float(block.t_s[lo]), 0.0, float(block.t_s[lo])]
                if hi > lo:
                    run = [run[0], max(run[1], -float(block.distance_m[lo:hi, p].min())), float(block.t_s[hi - 1])]
                if k < len(ends):
                    self._close(p, *run)
                else:
                    self.open[p] = run

    def _close(self, p: int, start_t: float, depth: float, end_t: float) -> None:
        bodies = self.pm.distance_pairs[p]
        k = self.last_contact.get(p)
        if k is not None and start_t - self.contacts[k].end_s < _MERGE_GAP_S:  # the same touch, bouncing
            c = self.contacts[k]
            self.contacts[k] = Contact(c.start_s, end_t, bodies, max(c.max_depth_m, depth), c.move)
            return
        self.last_contact[p] = len(self.contacts)
        self.contacts.append(Contact(start_t, end_t, bodies, depth, self.where(start_t)))

    def _elbow_and_branch(
        self, block: DriveBlock, sub: np.ndarray, a_plan: np.ndarray, seg: np.ndarray
    ) -> np.ndarray:
        if self.arm is None or sub.size == 0:
            return np.full(sub.size, np.nan)
        q = block.q_measurer_rad[sub]
        psi = self.arm.arm_angle(q)
        drift = _wrap(psi - self.arm.arm_angle(a_plan))
        for s in np.unique(seg):
            top = np.abs(drift[seg == s]).max()
            self.drift[s] = top if np.isnan(self.drift[s]) else max(self.drift[s], top)
        b = self.branch.session_branch
        if b is not None and self.branch.left_at_s is None:
            off = np.flatnonzero(_branch_distance(self.arm, q, (b,), psi)[:, 0] > _ON_BRANCH_RAD)
            if off.size:
                i = int(off[0])
                t = float(block.t_s[sub[i]])
                nearest = int(np.argmin(_branch_distance(self.arm, q[i : i + 1])[0]))
                self.branch = BranchCheck(b, t, nearest, self.where(t))
        return drift

    def _foot(self, block: DriveBlock, sub: np.ndarray, seg: np.ndarray) -> None:
        if sub.size == 0:
            return
        T_cmd = self.T_world_base @ fk(self.limb, block.q_limb_ref_rad[sub] + self.dq) @ self.T_foot_tool
        err_m = np.linalg.norm(T_cmd[:, :3, 3] - block.limb_tool_m[sub], axis=1)
        err_rad = _angle(np.swapaxes(T_cmd[:, :3, :3], 1, 2) @ block.limb_tool_R[sub])
        np.maximum.at(self.foot_m, seg, err_m)
        np.maximum.at(self.foot_rad, seg, err_rad)

    def _timeline(self, block: DriveBlock, dev: np.ndarray, drift: np.ndarray, sub: np.ndarray) -> None:
        starts = np.arange(0, block.t_s.size, self.period)
        clear = block.distance_m.min(axis=1) if block.distance_m.shape[1] else np.full(block.t_s.size, np.inf)
        n = self.setup.chain.n_joints
        frac = np.abs(np.concatenate([block.tau_limb_Nm, block.tau_measurer_Nm], axis=1)) / self.limits
        window_drift = np.full(starts.size, np.nan)
        window_drift[: drift.size] = drift
        self.series.append(
            np.stack(
                [
                    block.t_s[np.minimum(starts + self.period, block.t_s.size) - 1],
                    np.maximum.reduceat(dev, starts),
                    window_drift,
                    np.minimum.reduceat(clear, starts),
                    np.maximum.reduceat(frac[:, :n].max(axis=1), starts),
                    np.maximum.reduceat(frac[:, n:].max(axis=1), starts),
                ],
                axis=1,
            )
        )

    def timeline(self) -> Timeline:
        s = np.concatenate(self.series) if self.series else np.zeros((0, 6))
        return Timeline(*(s[:, k].copy() for k in range(6)))

    def close_open_contacts(self, end_s: float) -> None:
        """Contacts still open when the session ends close at ``end_s``."""
        for p, (start_t, depth, _) in sorted(self.open.items()):
            self._close(p, start_t, depth, end_s)
        self.open.clear()
        self.contacts.sort(key=lambda c: (c.start_s, c.bodies))
        self.last_contact.clear()

    def report(
        self,
        engine: dict[str, str | float | None],
        elbow: str,
        settings: JsonObject,
        notes: Sequence[str],
        truth_offsets_rad: np.ndarray | None = None,
    ) -> RehearsalResult:
        """The :class:`RehearsalResult` of everything added (call after the last block)."""
        session, pairs = self.session, self.pm.distance_pairs
        self.close_open_contacts(session.duration_s)
        meas = self.measurer.joint_names
        moves: list[MoveReport] = []
        dwells: list[DwellReport] = []
        planned = session.planned_clearance_m
        for s, seg in enumerate(session.segments):
            if seg.kind == "dwell":
                dwells.append(
                    DwellReport(
                        seg.label, seg.from_pose, seg.start_s, seg.end_s, seg.wrench,
                        float(np.max(self.limb_hi[s] - self.limb_lo[s], initial=0.0)),
                        float(np.max(self.arm_hi[s] - self.arm_lo[s], initial=0.0)),
                    )
                )  # fmt: skip
                continue
            k = len(moves)
            found = np.isfinite(self.clear[s])
            moves.append(
                MoveReport(
                    label=seg.label,
                    from_pose=seg.from_pose,
                    to_pose=seg.to_pose,
                    start_s=seg.start_s,
                    end_s=seg.end_s,
                    max_deviation_rad=float(self.dev[s]),
                    deviation_joint=meas[self.dev_joint[s]],
                    max_elbow_drift_rad=None if np.isnan(self.drift[s]) else float(self.drift[s]),
                    min_clearance_m=float(self.clear[s]) if found else None,
                    closest_pair=tuple(pairs[self.clear_pair[s]]) if found else None,
                    planned_min_clearance_m=None if planned is None or k >= planned.size else float(planned[k]),
                    max_foot_error_m=float(self.foot_m[s]),
                    max_foot_error_rad=float(self.foot_rad[s]),
                )
            )
        robots = [("limb", j) for j in self.setup.chain.joint_names] + [("measurer", j) for j in meas]
        torques = tuple(
            TorquePeak(r, j, float(self.peak[k]), float(self.limits[k]), float(self.peak_t[k]))
            for k, (r, j) in enumerate(robots)
        )
        return RehearsalResult(
            plan=str(session.folder),
            duration_s=session.duration_s,
            moves=tuple(moves),
            dwells=tuple(dwells),
            contacts=tuple(self.contacts),
            min_clearance_m=self.min_clear,
            min_clearance_t_s=self.min_clear_t,
            min_clearance_pair=pairs[self.min_clear_pair] if self.min_clear_pair >= 0 else None,
            torques=torques,
            limit_events=tuple(sorted(self.limit_events.values(), key=lambda e: e.t_s)),
            branch=self.branch,
            limb_joint_names=self.setup.chain.joint_names,
            limb_error_rad=self.limb_err.copy(),
            weld_error_m=self.weld_m,
            weld_error_rad=self.weld_rad,
            elbow=elbow,
            settings=settings,
            notes=tuple(notes),
            engine=engine,
            timeline=self.timeline(),
            truth_offsets_rad=None if truth_offsets_rad is None else np.asarray(truth_offsets_rad, float),
        )
