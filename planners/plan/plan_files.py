"""Files of a planned session: ``plan.csv`` (a pose list in measuring order), ``plan.json``, ``sweep.csv``.

``plan.csv`` columns: ``pose``; the limb's joints [deg]; the measurer's joints
[deg] (``a1 … a7`` for the iiwa: KUKA zero and directions); the predicted tool
pose ``pred_x, pred_y, pred_z`` [mm] and ``pred_a, pred_b, pred_c`` [deg,
KUKA A/B/C] in the measurer's base frame. It is a pose list: ``optcal
simulate`` and ``optcal score`` read it as it is. With planned loads (``[plan]
wrench_N, wrench_Nm``) it gains ``fx, fy, fz`` [N] and ``mx, my, mz`` [N·m] (the
wrench the measurer applies to the tool, in the axes of ``[measurements]
wrench_frame``) and has one row per (pose, load): a pose's unloaded row ``k``
first, then its loads ``k.1, k.2, …``, measured without moving.
"""

from __future__ import annotations

import csv
import io
from typing import TYPE_CHECKING

import numpy as np

from optcal.errors import ArgumentError
from optcal.files.atomic_write import json_text
from optcal.files.measurement_file import format_float
from optcal.files.units import m_to_mm, matrix_to_kuka_abc_deg, rad_to_deg
from optcal.planners.plan.session_plan import SessionPlan

if TYPE_CHECKING:
    from optcal.planners.design.load_design import LoadPlan

__all__ = ["plan_csv", "plan_json", "sweep_csv"]


def plan_csv(plan: SessionPlan, loads: LoadPlan | None = None) -> str:
    """The pose list text (see the module docstring); ``loads`` a
    :class:`~optcal.planners.design.load_design.LoadPlan` over the plan's poses, or None."""
    setup = plan.setup
    header = ["pose", *setup.chain.joint_names, *setup.planning_measurer().joint_names]
    header += ["pred_x", "pred_y", "pred_z", "pred_a", "pred_b", "pred_c"]
    rows_of = [(str(i + 1), i, None) for i in range(plan.q_rad.shape[0])]
    if loads is not None:
        header += ["fx", "fy", "fz", "mx", "my", "mz"]
        tool = setup.measurements.wrench_frame == "tool"
        rows_of = []
        count: dict[int, int] = {}
        for r, i in enumerate(loads.pose_index):
            j = count.get(int(i), 0)
            count[int(i)] = j + 1
            rows_of.append(
                (
                    f"{i + 1}" if j == 0 else f"{i + 1}.{j}",
                    int(i),
                    (loads.wrench_tool if tool else loads.wrench_world)[r],
                )
            )
    xyz = m_to_mm(plan.T_world_tool[:, :3, 3])
    abc = matrix_to_kuka_abc_deg(plan.T_world_tool[:, :3, :3])
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for label, i, wrench in rows_of:
        row = [label]
        q = np.where(
            setup.chain.prismatic, m_to_mm(plan.q_rad[i]), rad_to_deg(plan.q_rad[i])
        )  # prismatic: mm
        row += [format_float(v) for v in q]
        row += [format_float(v) for v in rad_to_deg(plan.q_measurer_rad[i])]
        row += [format_float(v) for v in np.concatenate([xyz[i], abc[i]])]
        if wrench is not None:
            row += [format_float(v) for v in wrench]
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
