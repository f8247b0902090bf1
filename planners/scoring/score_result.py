"""The result of scoring a dataset (``score.json``, schema ``optcal.score/2``): typed, with ``to_json()``.

:func:`optcal.planners.scoring.dataset_score.score_dataset` computes it; the score report and
the printed summary read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from optcal.files.json_document import JsonObject, JsonValue
from optcal.files.setup_file import Setup
from optcal.files.units import joint_to_display
from optcal.identification.design_information import DesignInformation
from optcal.identification.identifiability import Identifiability
from optcal.identification.observability import ObservabilityIndices
from optcal.planners.plan.plan_result import STD_UNITS
from optcal.results.noise_check import NoiseCheck, NoiseVerdict, noise_verdict
from optcal.results.outliers import FlaggedPose

if TYPE_CHECKING:  # types only: the Monte Carlo imports every solver (scipy.optimize); a pose list's score
    # needs no calibration result (~15 ms of imports)
    from optcal.results.calibration_result import CalibrationResult
    from optcal.synthetic.monte_carlo import MonteCarlo

__all__ = [
    "COMPARE_PLAN_NOTE",
    "SCHEMA",
    "DatasetScore",
    "Efficiency",
    "MeasurementCheck",
    "PoseLeverage",
    "PosesToAdd",
    "WeakDirection",
]

SCHEMA = "optcal.score/2"


@dataclass(frozen=True)
class WeakDirection:
    """A weak direction of the column-scaled Jacobian.

    Attributes:
        singular_value_scaled: its singular value (columns scaled to unit norm).
        components: parameter name -> component of the unit direction (|c| > 0.05, largest 4).
    """

    singular_value_scaled: float
    components: dict[str, float]

    def to_json(self) -> JsonObject:
        return {"singular_value_scaled": self.singular_value_scaled, "components": dict(self.components)}


@dataclass(frozen=True)
class PoseLeverage:
    """What removing one pose costs.

    Attributes:
        pose: its label; index: its row in the data.
        log_det_drop: the D criterion's drop without it, or None when it is indispensable
            (without it the data lose a parameter).
        worst_std_increase_percent: the largest relative std increase without it, or None.
        parameter: whose std increases most (or why the pose is indispensable).
    """

    pose: str
    index: int
    log_det_drop: float | None
    worst_std_increase_percent: float | None
    parameter: str

    @property
    def indispensable(self) -> bool:
        return self.log_det_drop is None

    def to_json(self) -> JsonObject:
        return {
            "pose": self.pose,
            "index": self.index,
            "log_det_drop": self.log_det_drop,
            "worst_std_increase_percent": self.worst_std_increase_percent,
            "parameter": self.parameter,
        }


COMPARE_PLAN_NOTE = (
    "vs_optimised_plan and optimised_plan_vs_bound not computed: optcal score --compare-plan (compare_plan=True "
    "in Python) also plans an optimised plan of the same size; vs_bound already says how much any plan of that "
    "size from the pool could gain (vs_optimised_plan >= vs_bound)"
)


@dataclass(frozen=True)
class Efficiency:
    """D-efficiency of the dataset at the nominal model.

    Attributes:
        vs_optimised_plan: against an optimised plan of the same size from the feasible pool
            (None unless asked for: ``compare_plan``; it is at least ``vs_bound``).
        vs_bound: against the certified bound for designs of that size from the pool.
        optimised_plan_vs_bound: the optimised plan's own (None with ``vs_optimised_plan``).
        bound_kind: how the bound was obtained.
        pool_size, pool_feasible: the candidate pool.
    """

    vs_optimised_plan: float | None
    vs_bound: float
    optimised_plan_vs_bound: float | None
    bound_kind: str
    pool_size: int
    pool_feasible: int

    @property
    def beats_the_bound(self) -> bool:
        return self.vs_bound > 1.0

    @property
    def compared_with_a_plan(self) -> bool:
        return self.vs_optimised_plan is not None

    def to_json(self) -> JsonObject:
        note = (
            "all at the nominal model; the bound covers designs drawn from the feasible pool: "
            "a dataset with poses outside the shared workspace can exceed it"
        )
        return {
            "vs_optimised_plan": self.vs_optimised_plan,
            "vs_bound": self.vs_bound,
            "optimised_plan_vs_bound": self.optimised_plan_vs_bound,
            "bound_kind": self.bound_kind,
            "pool": {"size": self.pool_size, "feasible": self.pool_feasible},
            "note": note if self.compared_with_a_plan else f"{note}; {COMPARE_PLAN_NOTE}",
        }


@dataclass(frozen=True)
class PosesToAdd:
    """The best feasible poses to add to the dataset.

    Attributes:
        q_rad: (K, n) limb configurations [rad].
        q_measurer_rad: (K, n_measurer) a measurer configuration for each [rad].
        predicted_std_after: parameter name -> predicted 1-sigma [deg, mm] with them (None: undetermined).
        joint_names, measurer_joint_names: the columns.
        prismatic: (n,) the limb's prismatic joints (their values in m, displayed in mm); empty: none.
    """

    q_rad: np.ndarray
    q_measurer_rad: np.ndarray
    predicted_std_after: dict[str, float | None]
    joint_names: tuple[str, ...]
    measurer_joint_names: tuple[str, ...]
    prismatic: tuple[bool, ...] = ()

    @property
    def k(self) -> int:
        return int(self.q_rad.shape[0])

    def to_json(self) -> JsonObject:
        return {
            "k": self.k,
            "poses_deg": [  # deg; mm for a prismatic joint (as add.csv)
                {j: float(v) for j, v in zip(self.joint_names, joint_to_display(q, np.asarray(self.prismatic or [False] * len(q), bool)), strict=True)}
                for q in self.q_rad
            ],
            "measurer_deg": [[float(v) for v in np.rad2deg(q)] for q in self.q_measurer_rad],
            "predicted_std_after": self.predicted_std_after,
        }


@dataclass(frozen=True)
class MeasurementCheck:
    """What the measurements say (a measurement file only).

    Attributes:
        noise_position_mm, noise_orientation_deg: noise estimated from the residuals.
        noise: the noise model against the residuals (the one rule).
        outliers: the flagged poses (``CalibrationResult.outlier_poses``).
        converged: whether the calibration it rests on converged.
    """

    noise_position_mm: float
    noise_orientation_deg: float | None
    noise: NoiseCheck
    outliers: tuple[FlaggedPose, ...]
    converged: bool

    @property
    def noise_verdict(self) -> NoiseVerdict:
        """:attr:`noise` in words, for the score's own fit (lm, stds from the noise model, the plain
        loss): the one text the calibration report and the summaries print too."""
        return noise_verdict(self.noise, outliers_flagged=bool(self.outliers))

    def to_json(self) -> JsonObject:
        return {
            "noise_estimate": {
                "position_mm": self.noise_position_mm,
                "orientation_deg": self.noise_orientation_deg,
            },
            "chi2_per_dof": self.noise.chi2_per_dof,
            "chi2_p_value": self.noise.p_value,
            "noise_model": self.noise.to_json(),
            "noise_model_consistent": self.noise.consistent,
            "outliers": [o.to_json() for o in self.outliers],
            "converged": self.converged,
        }


@dataclass(frozen=True)
class DatasetScore:
    """A scored dataset (``score.json``, schema ``optcal.score/2``).

    Attributes:
        setup: the setup; source: the file scored; n_poses: its poses.
        measured: a measurement file (else a pose list).
        use_orientation: full-pose rows (else position only).
        information: the dataset's information blocks where it was evaluated.
        identifiability: rank, datum, what determines each parameter.
        criteria: observability indices of the dataset.
        predicted_std: every parameter's predicted 1-sigma [deg, mm] (None: undetermined).
        weakest: the weakest directions, weakest first.
        leverage: per pose, largest log det drop first (indispensable poses first).
        in_shared_workspace: how many poses lie in the shared workspace (None without a measurer).
        outside_workspace: labels of the poses outside it, with why (empty without a measurer).
        efficiency: against the bound, and an optimised plan if asked (None without a measurer
            or with too few feasible candidates).
        add: the poses to add (None unless asked and possible).
        add_note: why poses were not added, or how they were chosen, in words (or None).
        efficiency_note: why there is no D-efficiency (neither the bound nor a plan), in words (or None).
        calibration_note: why a measurement file was scored as a pose list (too few poses to
            calibrate), or None.
        measurements: what the measurements say (None for a pose list).
        calibration: the calibration of a measurement file (None for a pose list).
        monte_carlo: the simulated sessions (None unless asked).
        seed, pool_size: the pool's.
        timings_s: per stage.
    """

    setup: Setup
    source: str
    n_poses: int
    measured: bool
    use_orientation: bool
    information: DesignInformation
    identifiability: Identifiability
    criteria: ObservabilityIndices
    predicted_std: dict[str, float | None]
    weakest: tuple[WeakDirection, ...]
    leverage: tuple[PoseLeverage, ...]
    in_shared_workspace: int | None = None
    outside_workspace: tuple[str, ...] = ()
    efficiency: Efficiency | None = None
    add: PosesToAdd | None = None
    add_note: str | None = None
    calibration_note: str | None = None
    efficiency_note: str | None = None
    measurements: MeasurementCheck | None = None
    calibration: CalibrationResult | None = None
    monte_carlo: MonteCarlo | None = None
    seed: int = 0
    pool_size: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def evaluated_at(self) -> str:
        return "the calibrated estimate" if self.measured else "the nominal model"

    def to_json(self) -> JsonObject:
        """The ``optcal.score/2`` document."""
        reg = self.information.problem.parameters
        ident = self.identifiability
        doc: dict[str, JsonValue] = {
            "schema": SCHEMA,
            "data": {
                "source": self.source,
                "n_poses": self.n_poses,
                "measured": self.measured,
                "orientation": self.use_orientation,
                "evaluated_at": self.evaluated_at,
                "in_shared_workspace": self.in_shared_workspace,
                "outside_shared_workspace": list(self.outside_workspace),
            },
            "criteria": self.criteria.to_json(),
            "identifiability": {
                **ident.to_json(),
                "parameters": {
                    p.name: {"identifiable": bool(ident.identifiable[i]), "determined_by": ident.determined_by[i]}
                    for i, p in enumerate(reg)
                },
            },
            "predicted_std": self.predicted_std,
            "units": {"predicted_std": STD_UNITS},
            "weakest_directions": [w.to_json() for w in self.weakest],
            "leverage": [e.to_json() for e in self.leverage],
            "d_efficiency": None if self.efficiency is None else self.efficiency.to_json(),
            "add": None if self.add is None else self.add.to_json(),
            "add_note": self.add_note,
            "efficiency_note": self.efficiency_note,
            "calibration_note": self.calibration_note,
            "measurements": None if self.measurements is None else self.measurements.to_json(),
            "monte_carlo": None if self.monte_carlo is None else self.monte_carlo.to_json(),
            "seed": self.seed,
        }
        return doc
