"""Resume a session on the same bolt-up: the branch, where the robots stand, where it ends, the model now.

Re-bolting the measurer's flange to the foot changes the tool frame: a resumed
session (``optcal next``, ``optcal plan --keep``) stays on the bolt-up it has.
So it keeps

- the measurer's **branch**, read from the measured ``a1..a7`` (the last row that
  has them: a filled template carries them, ``optcal simulate`` keeps a plan's),
  else chosen (and the summary says so);
- the **start**: the last measured pose, with the elbow angle of its ``a1..a7``;
- the **end**: where the session began (``[plan] home_deg``, else the first row),
  so that the measured poses and the new ones form one runnable list
  (``plan --check`` of them passes);
- the **model** the foot pose is computed on: the calibration's estimate (base,
  tool, joint offsets, geometry) when there is one, else the nominal.

A pose the design wants that is feasible only on another branch is named: it
needs a new session (a re-bolt, with a tool frame of its own).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.files.setup_tables import FrameSpec
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.session.elbow_states import pose_states
from optcal.planners.session.session_arm import branch_of, closed_form, session_arm
from optcal.planners.session.session_settings import session_settings_of

if TYPE_CHECKING:
    from optcal.results.calibration_result import CalibrationResult

__all__ = ["Resume", "measurer_columns", "next_labels", "other_branch_poses", "resume_from"]


@dataclass(frozen=True, eq=False)
class Resume:
    """Where a resumed session stands.

    Attributes:
        setup: the setup at the model the session is planned on (the estimate's frames, geometry).
        offset_rad: (n,) the estimate's joint offsets [rad] (None: nominal).
        branch: the measurer's branch (None: to be chosen).
        branch_from: ``"measured a1..a7"`` or ``"chosen"``.
        start_rad: (n,) the last measured pose [rad]; start_psi: the elbow there [rad] (None: free).
        end_rad: (n,) where the session ends [rad].
        labels: the labels of the file's rows, measured or not yet (new ones must not collide).
    """

    setup: Setup
    offset_rad: np.ndarray | None
    branch: int | None
    branch_from: str
    start_rad: np.ndarray
    start_psi: float | None
    end_rad: np.ndarray
    labels: tuple[str, ...]


def measurer_columns(setup: Setup, poses: PoseSet) -> np.ndarray | None:
    """(N, 7) the measurer's joints [rad] from the pose set's columns named after them (NaN where
    a cell is empty or not a number), or None when it has none."""
    names = [n.lower() for n in setup.planning_measurer().joint_names]
    if not all(n in poses.extra for n in names):
        return None
    out = np.full((poses.n_poses, len(names)), np.nan)
    for k, n in enumerate(names):
        for r, cell in enumerate(poses.extra[n]):
            try:
                out[r, k] = np.deg2rad(float(cell))
            except (TypeError, ValueError):
                pass
    return out


def _at_estimate(setup: Setup, calibration: CalibrationResult | None) -> tuple[Setup, np.ndarray | None]:
    if calibration is None:
        return setup, None
    problem, x = calibration.problem, calibration.x
    T_wb, T_ft = calibration.frames()
    chain = problem.chain_at(x).with_limits(setup.chain.lower_rad, setup.chain.upper_rad)
    # at the estimate the robot is known to its posterior stds, far inside the prior: no prior corners there
    raw = {**setup.raw, "plan": {**setup.raw.get("plan", {}), "robust_k": 0.0}}
    moved = dataclasses.replace(setup, chain=chain, base=FrameSpec(T_wb), tool=FrameSpec(T_ft), raw=raw)
    return moved, np.asarray(x[problem.parameters.group_indices("offset")], dtype=float)


def resume_from(
    setup: Setup, poses: PoseSet, calibration: CalibrationResult | None = None, taken: Sequence[str] = ()
) -> Resume:
    """The resume state of the measured rows ``poses`` (in measuring order), at ``calibration``'s
    estimate (a :class:`~optcal.results.calibration_result.CalibrationResult`) or the nominal;
    ``taken``: labels of the file's other rows (not measured yet), which new poses must not reuse."""
    at, offset = _at_estimate(setup, calibration)
    a = measurer_columns(setup, poses)
    branch, psi, source = None, None, "chosen"
    if a is not None:
        rows = np.flatnonzero(np.all(np.isfinite(a), axis=1))
        if rows.size:
            branch, psi = branch_of(closed_form(setup), a[rows[-1]])
            source = "measured a1..a7"
            psi = psi if rows[-1] == poses.n_poses - 1 else None  # the elbow is known where it stands
    home = plan_settings(setup).home_rad
    end = home if home is not None else poses.q_rad[0]
    return Resume(at, offset, branch, source, poses.q_rad[-1], psi, end, (*poses.labels, *taken))


def next_labels(measured: Sequence[object], n: int) -> tuple[str, ...]:
    """n labels after the measured ones, none of them taken: the next whole numbers after the largest."""
    taken = {str(x) for x in measured}
    numbers = [int(x) for x in taken if str(x).isdigit()]
    k = max(numbers, default=0)
    out: list[str] = []
    while len(out) < n:
        k += 1
        if str(k) not in taken:
            out.append(str(k))
    return tuple(out)


def other_branch_poses(resume: Resume, q_rad: npt.ArrayLike) -> np.ndarray:
    """(k,) poses infeasible on the resumed branch but feasible on another (a re-bolt would measure them)."""
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    if resume.branch is None or q.shape[0] == 0:
        return np.zeros(q.shape[0], bool)
    settings = session_settings_of(resume.setup)
    mine = pose_states(session_arm(resume.setup, settings, resume.branch, resume.offset_rad), q)[2] == "ok"
    other = np.zeros(q.shape[0], bool)
    for b in range(8):
        if b != resume.branch and not (other | mine).all():
            left = ~(other | mine)
            ok = pose_states(session_arm(resume.setup, settings, b, resume.offset_rad), q[left])[2] == "ok"
            other[np.flatnonzero(left)[ok]] = True
    return other & ~mine
