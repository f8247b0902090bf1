"""Files of a planned session: ``plan.csv`` (a pose list in measuring order), ``plan.json``, ``sweep.csv``.

``plan.csv`` columns: ``pose``; the limb's joints [deg]; the measurer's joints
[deg] (``a1 … a7`` for the iiwa: KUKA zero and directions); the predicted tool
pose ``pred_x, pred_y, pred_z`` [mm] and ``pred_a, pred_b, pred_c`` [deg,
KUKA A/B/C] in the measurer's base frame. It is a pose list: ``optcal
simulate`` and ``optcal score`` read it as it is. With planned loads (``[plan]
wrench_N, wrench_Nm``) it gains ``fx, fy, fz`` [N] and ``mx, my, mz`` [N·m] (the
wrench the measurer applies to the tool, in the axes of ``[measurements]
wrench_frame``) and has one row per (pose, load): a pose's unloaded row ``k``
first, then its loads ``k.1, k.2, …``, measured without moving. With a session
its first row is where the flange is bolted (home, measured first, unless
``[plan] home_deg`` puts home elsewhere), and when the session passes via-poses
it gains a ``measure`` column: 1 for the measured rows, 0 for the via-poses
that are not poses of the plan (``via1``, ``via2``, … where they are passed),
which the readers skip and ``plan --check`` passes through (it passes the
plan's own poses on the way by itself).
"""

from __future__ import annotations

import csv
import io
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.files.atomic_write import json_text
from optcal.files.measurement_file import format_float
from optcal.files.units import m_to_mm, matrix_to_kuka_abc_deg, rad_to_deg
from optcal.kinematics.forward_kinematics import fk
from optcal.planners.plan.plan_result import SessionPlan

if TYPE_CHECKING:
    from optcal.planners.design.load_design import LoadPlan

__all__ = ["plan_csv", "plan_json", "sweep_csv"]

FloatArray = npt.NDArray[np.float64]
PlanRow = tuple[str, FloatArray, FloatArray, int, FloatArray | None]
"""``(label, q_rad, q_measurer_rad, measure, wrench or None)`` of one row of ``plan.csv``."""


def _rows(plan: SessionPlan, loads: LoadPlan | None) -> list[PlanRow]:
    """``(label, q_rad, q_measurer_rad, measure, wrench or None)`` of every row, in measuring order."""
    labels = plan.pose_labels
    tool = plan.setup.measurements.wrench_frame == "tool"
    by_pose: dict[int, list[tuple[str, FloatArray | None]]] = {i: [(labels[i], None)] for i in range(plan.n_poses)}
    if loads is not None:
        by_pose = {i: [] for i in range(plan.n_poses)}
        for r, i in enumerate(loads.pose_index):
            j = len(by_pose[int(i)])
            wrench = (loads.wrench_tool if tool else loads.wrench_world)[r]
            by_pose[int(i)].append((labels[i] if j == 0 else f"{labels[i]}.{j}", wrench))
    s = plan.session
    vias: dict[int, list[PlanRow]] = {}
    listed = [] if s is None else s.listed_vias()
    if s is not None and listed:
        assert s.via_q_rad is not None and s.via_after is not None and s.via_q_measurer_rad is not None
        for v in listed:
            row: PlanRow = (f"via{v + 1}", s.via_q_rad[v], s.via_q_measurer_rad[v], 0, None)
            vias.setdefault(int(s.via_after[v]), []).append(row)
    out: list[PlanRow] = []
    for m in range(plan.n_poses + 1):
        out += vias.get(m, [])
        if m < plan.n_poses:
            out += [(label, plan.q_rad[m], plan.q_measurer_rad[m], 1, w) for label, w in by_pose[m]]
    return out


def plan_csv(plan: SessionPlan, loads: LoadPlan | None = None) -> str:
    """The pose list text (see the module docstring); ``loads`` a
    :class:`~optcal.planners.design.load_design.LoadPlan` over the plan's poses, or None."""
    setup = plan.setup
    rows = _rows(plan, loads)
    with_measure = any(r[3] == 0 for r in rows)
    header = ["pose", *setup.chain.joint_names, *setup.planning_measurer().joint_names]
    header += ["pred_x", "pred_y", "pred_z", "pred_a", "pred_b", "pred_c"]
    header += ["measure"] if with_measure else []
    header += ["fx", "fy", "fz", "mx", "my", "mz"] if loads is not None else []
    q_all = np.array([r[1] for r in rows])
    T = setup.base.T_nominal @ fk(setup.chain, q_all) @ setup.tool.T_nominal
    xyz, abc = m_to_mm(T[:, :3, 3]), matrix_to_kuka_abc_deg(T[:, :3, :3])
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for k, (label, q, a, measure, wrench) in enumerate(rows):
        row = [label]
        row += [format_float(v) for v in np.where(setup.chain.prismatic, m_to_mm(q), rad_to_deg(q))]  # prismatic: mm
        row += [format_float(v) for v in rad_to_deg(a)]
        row += [format_float(v) for v in np.concatenate([xyz[k], abc[k]])]
        if with_measure:
            row.append(str(measure))
        if loads is not None:
            row += [format_float(v) for v in wrench] if wrench is not None else [""] * 6
        w.writerow(row)
    return out.getvalue()


def plan_json(plan: SessionPlan) -> str:
    """``plan.json`` text (schema ``optcal.plan/1``)."""
    return json_text(plan.to_json())


def sweep_csv(plan: SessionPlan) -> str:
    """``n_poses`` then one column per parameter: predicted std [deg or mm] against plan size."""
    sweep = plan.sweep
    if sweep is None:
        raise ArgumentError("plan", "has no size sweep: plan it with a sweep of sizes")
    names = list(sweep.predicted_std)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["n_poses", *names])
    for j, k in enumerate(sweep.sizes):
        vals = [sweep.predicted_std[n][j] for n in names]
        w.writerow([k, *["" if v is None else format_float(v) for v in vals]])
    return out.getvalue()
