"""The ``plan --iso9283`` job: the ISO 9283 pose test planned in the shared workspace, as a runnable session.

::

    import optcal
    test = optcal.plan_iso9283("examples/setup.toml", cycles=30)
    test.write("out/iso")   # plan.csv (P1..P5 with their cycle), plan.json, the session's files

The poses, the cube and the session: :mod:`optcal.planners.plan.iso9283_plan`.
Measured, the filled ``measurements_template.csv`` (``pose`` P1…P5 and a
``cycle`` column) is what ``optcal validate`` reads for the ISO 9283 figures.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from optcal.app.job_inputs import as_setup
from optcal.app.job_result import WrittenResult
from optcal.files.atomic_write import json_text
from optcal.files.json_document import JsonObject
from optcal.files.measurement_file import format_float
from optcal.files.setup_file import Setup
from optcal.files.units import m_to_mm, matrix_to_kuka_abc_deg, rad_to_deg

if TYPE_CHECKING:
    from optcal.planners.plan.iso9283_plan import Iso9283Plan

__all__ = ["SCHEMA", "Iso9283Test", "plan_iso9283"]

SCHEMA = "optcal.iso9283_plan/1"


@dataclass(frozen=True)
class Iso9283Test(WrittenResult):
    """The ``plan --iso9283`` job's result: the setup and the planned test
    (:class:`~optcal.planners.plan.iso9283_plan.Iso9283Plan`)."""

    setup: Setup
    plan: Iso9283Plan

    def _display(self, q: np.ndarray) -> np.ndarray:
        return np.where(self.setup.chain.prismatic, m_to_mm(q), rad_to_deg(q))

    def _rows(self, measured: bool) -> str:
        """A pose list (``plan.csv``) or the template to fill (``measurements_template.csv``)."""
        p, s = self.plan, self.plan.session
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        tail = ["x", "y", "z", "a", "b", "c"] if measured else []
        w.writerow(["pose", "cycle", *s.limb_joint_names, *s.measurer_joint_names, *tail])
        q, a = self._display(s.q_rad), rad_to_deg(s.q_measurer_rad)
        for i, (label, cycle) in enumerate(zip(p.labels, p.cycle, strict=True)):
            w.writerow([label, str(int(cycle)), *map(format_float, q[i]), *map(format_float, a[i]), *[""] * len(tail)])
        return out.getvalue()

    def to_json(self) -> JsonObject:
        """``plan.json`` (schema ``optcal.iso9283_plan/1``; mm and deg, positions in the measurer's base)."""
        p, chain = self.plan, self.setup.chain
        q = self._display(p.q_rad)
        abc = matrix_to_kuka_abc_deg(p.T_world_tool[:1, :3, :3])[0]
        axis, rise = p.plane
        return {
            "schema": SCHEMA,
            "cube": {
                "edge_mm": float(m_to_mm(p.edge_m)),
                "centre_mm": [float(v) for v in m_to_mm(p.centre_world_m)],
                "corners_mm": [[float(v) for v in m_to_mm(c)] for c in p.corners_world_m],
                "axes": "the limb's base axes; positions in the measurer's base frame",
                "centres_tried": p.centres_tried,
            },
            "plane": {"edge_axis": axis, "rise": "+z" if rise > 0 else "-z"},
            "orientation": {
                "abc_deg": [float(v) for v in abc],
                "rotation_matrix": [[float(v) for v in row] for row in p.T_world_tool[0, :3, :3]],
            },
            "poses": {
                f"P{k + 1}": {
                    "xyz_mm": [float(v) for v in m_to_mm(p.T_world_tool[k, :3, 3])],
                    "joints": dict(zip(chain.joint_names, q[k].tolist(), strict=True)),
                }
                for k in range(5)
            },
            "units": {j: ("mm" if s else "deg") for j, s in zip(chain.joint_names, chain.prismatic, strict=True)},
            "cycles": p.cycles,
            "cycle_order": ["P1 (start)", *p.labels[:5]],
            "n_measurements": len(p.labels),
            "session": p.session.to_json(),
        }

    def files(self) -> dict:
        """File name -> text: ``plan.csv``, ``plan.json``, ``session.csv``, ``leg_trajectory.yaml`` and
        ``measurements_template.csv`` (pose labels P1…P5 and their cycle)."""
        from optcal.planners.session.session_export import session_files

        out = {"plan.csv": self._rows(False), "plan.json": json_text(self.to_json())}
        out.update(session_files(self.plan.session))
        out["measurements_template.csv"] = self._rows(True)
        return out

    @property
    def inputs(self) -> tuple[str, ...]:
        return (self.setup.path,)

    def summary(self) -> str:
        from optcal.planners.session.session_export import session_summary

        p = self.plan
        axis, rise = p.plane
        centre = ", ".join(f"{float(v):.1f}" for v in m_to_mm(p.centre_world_m))
        abc = ", ".join(f"{float(v):.2f}" for v in matrix_to_kuka_abc_deg(p.T_world_tool[:1, :3, :3])[0])
        return "\n".join(
            [
                f"ISO 9283 pose test: a {float(m_to_mm(p.edge_m)):.1f} mm cube at {centre} mm "
                f"(measurer's base), P1-P5 on its diagonal plane along {axis} rising {'+z' if rise > 0 else '-z'}, "
                f"one tool orientation (A B C {abc} deg)",
                f"  {p.cycles} cycles from P1: {' -> '.join(p.labels[:5])}, {len(p.labels)} measurements",
                session_summary(self.plan.session),
            ]
        )


def plan_iso9283(setup, *, cycles: int = 30, seed: int = 0, centres: int | None = None) -> Iso9283Test:
    """Plan the ISO 9283 pose test (``optcal plan --iso9283 --cycles N``); ``centres``: central poses
    searched for the largest cube (default :data:`~optcal.planners.plan.iso9283_plan.CENTRES`)."""
    from optcal.planners.plan.iso9283_plan import CENTRES, iso9283_plan

    setup = as_setup(setup)
    return Iso9283Test(setup, iso9283_plan(setup, cycles, seed, CENTRES if centres is None else centres))
