"""The planned session as a result: the plan, its baselines and certificate, the size sweep, the kept
poses, the runnable session; ``plan.json`` (schema ``optcal.plan/2``) written from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.setup_file import Setup
from optcal.identification.design_information import DesignInformation
from optcal.identification.observability import ObservabilityIndices
from optcal.planners.design.design_bound import Bound
from optcal.planners.pool.feasible_pool import PoolSummary

if TYPE_CHECKING:  # a field's type only: a plan without its session (and a score) need not import the session
    from optcal.planners.session.runnable_session import RunnableSession

__all__ = ["SCHEMA", "STD_UNITS", "DesignSummary", "KeptPoses", "SessionPlan", "SizeSweep", "TravelLength"]

SCHEMA = "optcal.plan/2"
STD_UNITS = "deg for offsets and rotations, mm for translations"


@dataclass(frozen=True)
class DesignSummary:
    """One design (the plan or a baseline) scored on the common problem.

    Attributes:
        name: ``"optimised"``, ``"random"``, ``"paper recipe"``.
        n_poses: its size.
        log_det: D criterion (unscaled SI).
        d_efficiency: against the bound for designs of the same size (None when not computed).
        predicted_std: parameter name -> predicted 1-sigma in display units (deg, mm).
        observability: O1-O4, condition number, A (:class:`optcal.identification.observability.ObservabilityIndices`).
        indices: (k,) rows of the feasible pool (or None for the paper recipe's own poses).
    """

    name: str
    n_poses: int
    log_det: float
    d_efficiency: float | None
    predicted_std: dict[str, float | None]
    observability: ObservabilityIndices
    indices: np.ndarray | None = None

    def to_json(self) -> JsonObject:
        return {
            "n_poses": self.n_poses,
            "D_log_det": self.log_det,
            "D_efficiency": self.d_efficiency,
            "predicted_std": self.predicted_std,
            "observability": self.observability.to_json(),
        }


@dataclass(frozen=True)
class SizeSweep:
    """Predicted precision against the plan size (nested greedy designs).

    Attributes:
        sizes: plan sizes.
        log_det: (len(sizes),) D criterion of each.
        predicted_std: parameter name -> list of predicted 1-sigma [deg, mm], one per size.
    """

    sizes: tuple[int, ...]
    log_det: tuple[float, ...]
    predicted_std: dict[str, list[float | None]]

    def to_json(self) -> JsonObject:
        return {"sizes": list(self.sizes), "log_det": list(self.log_det), "predicted_std": self.predicted_std}


@dataclass(frozen=True)
class TravelLength:
    """The largest-joint-motion path length of the plan [rad], as selected and in measuring order."""

    selection_order_rad: float
    measuring_order_rad: float

    def to_json(self) -> JsonObject:
        return {"selection_order": self.selection_order_rad, "measuring_order": self.measuring_order_rad}


@dataclass(frozen=True)
class KeptPoses:
    """Poses already measured, forced into the design (``optcal plan --keep``).

    Attributes:
        q_rad: (k, n) their configurations [rad], in file order.
        session_start: where the runnable session of the new poses starts: ``"last kept pose"``,
            ``"home"`` (the measurer cannot follow on from the last kept pose: a new bolt-up) or
            None (no session).
        labels: the kept rows' labels (the new poses' labels follow them, never the same).
        branch_from: where the session's measurer branch comes from (``"measured a1..a7"``,
            ``"chosen"``), or None.
    """

    q_rad: np.ndarray
    session_start: str | None = None
    labels: tuple[str, ...] = ()
    branch_from: str | None = None

    @property
    def n_poses(self) -> int:
        return int(self.q_rad.shape[0])

    def to_json(self) -> JsonObject:
        return {
            "n_poses": self.n_poses,
            "q_deg": np.rad2deg(self.q_rad).tolist(),
            "session_start": self.session_start,
            "measurer_branch_from": self.branch_from,
            "note": "the plan's poses are new ones; its stds and criteria include the kept poses",
        }


@dataclass(frozen=True)
class SessionPlan:
    """A planned session.

    Attributes:
        setup: the setup it was planned for.
        q_rad: (k, n) limb configurations in measuring order.
        q_measurer_rad: (k, n_measurer) a measurer configuration for each (most margin).
        T_world_tool: (k, 4, 4) predicted tool poses at the nominal model.
        plan: the optimised design's summary; baselines: the others.
        bound: the certificate on every design of k poses from the pool.
        criterion: the selection criterion.
        pool: sizes and why candidates failed.
        sweep: plan size -> predicted stds, or None.
        travel: joint travel of the plan before and after ordering.
        information: the feasible pool's information blocks (the design problem), for
            reports and further designs.
        seed: the candidate pool's (and the rounding's) seed.
        timings_s: per stage.
        session: the checked session (:class:`~optcal.planners.session.runnable_session.RunnableSession`), when asked.
        kept: the poses already measured and forced into the design (:class:`KeptPoses`), or None.
        separation_swaps: poses replaced to keep every two ``[plan] min_separation_deg`` apart.
        labels: (k,) the poses' labels (``1..k``; after the kept ones' with ``kept``).
    """

    setup: Setup
    q_rad: np.ndarray
    q_measurer_rad: np.ndarray
    T_world_tool: np.ndarray
    plan: DesignSummary
    baselines: tuple[DesignSummary, ...]
    bound: Bound
    criterion: str
    pool: PoolSummary
    sweep: SizeSweep | None
    travel: TravelLength
    information: DesignInformation | None = None
    seed: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)
    session: RunnableSession | None = None
    kept: KeptPoses | None = None
    separation_swaps: int = 0
    labels: tuple[str, ...] = ()

    @property
    def n_poses(self) -> int:
        return int(self.q_rad.shape[0])

    @property
    def pose_labels(self) -> tuple[str, ...]:
        """(k,) the poses' labels in measuring order."""
        return self.labels or tuple(str(i + 1) for i in range(self.n_poses))

    def to_json(self) -> dict[str, Any]:
        """The ``optcal.plan/2`` document (``plan.json``).

        No wall-clock figure is in it (timings are printed, not written), so the same
        inputs and seed give the same bytes on any machine and load.
        """
        extra: dict[str, JsonValue] = {} if self.session is None else {"session": self.session.to_json()}
        if self.kept is not None:
            extra["kept"] = self.kept.to_json()
        return {
            "schema": SCHEMA,
            "criterion": self.criterion,
            "n_poses": self.n_poses,
            "seed": self.seed,
            "plan": self.plan.to_json(),
            "bound": self.bound.to_json(),
            "D_efficiency": self.plan.d_efficiency,
            "predicted_std": self.plan.predicted_std,
            "baselines": {d.name: d.to_json() for d in self.baselines},
            "pool": self.pool.to_json(),
            "sweep": None if self.sweep is None else self.sweep.to_json(),
            "travel_rad": self.travel.to_json(),
            "units": {"predicted_std": STD_UNITS},
            **extra,
        }
