"""Validation on held-out poses, for every geometry level.

The poses are split at random (seeded): a fraction is held out, the model is
calibrated on the rest at each level (``offsets``, ``lengths``, ``full``), and
the calibrated model predicts the held-out poses. A larger model that fits
better but predicts worse over-fits. The table records the split (the labels
of the training and held-out poses) and each level's convergence; a level
whose fit did not converge is not ranked (``best_level`` is the converged
level with the lowest held-out position rms).

With several sessions the split is drawn within each session (the same fraction
of each): a held-out pose is predicted with its own session's base, which only
that session's fitted poses determine, so every session keeps poses in the fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optcal.errors import ArgumentError, IdentifiabilityError
from optcal.files.json_document import JsonObject
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup, with_geometry
from optcal.identification.parameters import GEOMETRY_LEVELS
from optcal.identification.sessions import pose_sessions
from optcal.results.residual_stats import ResidualStats, residual_stats
from optcal.solvers.calibration import solve_calibration

__all__ = ["HoldoutLevel", "HoldoutValidation", "holdout_split", "holdout_validation"]


@dataclass(frozen=True)
class HoldoutLevel:
    """One geometry level fitted on the training poses and tested on the held-out ones.

    Attributes:
        level: ``"offsets"``, ``"lengths"`` or ``"full"``.
        n_parameters, n_estimated: the level's parameters and how many the fit estimated.
        converged: whether its fit converged.
        fit: residuals of the training poses after the fit.
        held_out: residuals of the held-out poses predicted by the fitted model.
        chi2_per_dof: of the fit.
        n_evaluations, solver_message: how its solver ended.
        warnings: the fit's warnings (a joint too little excited for the level, ...).
    """

    level: str
    n_parameters: int
    n_estimated: int
    converged: bool
    fit: ResidualStats
    held_out: ResidualStats
    chi2_per_dof: float
    n_evaluations: int = 0
    solver_message: str = ""
    warnings: tuple[str, ...] = ()

    def to_json(self) -> JsonObject:
        return {
            "n_parameters": self.n_parameters,
            "n_estimated": self.n_estimated,
            "converged": self.converged,
            "n_evaluations": self.n_evaluations,
            "solver_message": self.solver_message,
            "warnings": list(self.warnings),
            "fit": self.fit.to_json(),
            "held_out": self.held_out.to_json(),
            "chi2_per_dof": self.chi2_per_dof,
        }


@dataclass(frozen=True)
class HoldoutValidation:
    """Held-out validation of every geometry level (the ``holdout`` table of calibration.json).

    Attributes:
        fraction: share of poses held out; seed: the split's seed.
        train, test: (n_train,), (n_test,) pose indices of the split (rows of the data).
        test_labels: labels of the held-out poses; train_labels: of the fitted ones.
        levels: one row per geometry level, in the order fitted.
    """

    fraction: float
    seed: int
    train: np.ndarray
    test: np.ndarray
    test_labels: tuple[str, ...]
    levels: tuple[HoldoutLevel, ...]
    train_labels: tuple[str, ...] = ()

    @property
    def best_level(self) -> str | None:
        """The converged level with the smallest held-out position rms (None: none converged)."""
        ranked = [row for row in self.levels if row.converged]
        if not ranked:
            return None
        return min(ranked, key=lambda row: float(np.sqrt(np.mean(row.held_out.position_mm**2)))).level

    @property
    def not_ranked(self) -> tuple[str, ...]:
        """Levels left out of the ranking because their fit did not converge."""
        return tuple(row.level for row in self.levels if not row.converged)

    @property
    def n_train(self) -> int:
        return int(self.train.size)

    @property
    def n_test(self) -> int:
        return int(self.test.size)

    def to_json(self) -> JsonObject:
        return {
            "fraction": self.fraction,
            "seed": self.seed,
            "n_train": self.n_train,
            "n_test": self.n_test,
            "train_poses": list(self.train_labels),
            "test_poses": list(self.test_labels),
            "levels": {row.level: row.to_json() for row in self.levels},
            "best_level": self.best_level,
            "not_ranked": list(self.not_ranked),
        }


def holdout_validation(
    setup: Setup,
    poses: PoseSet,
    fraction: float,
    seed: int = 0,
    levels: Sequence[str] = GEOMETRY_LEVELS,
    loss: str = "linear",
    max_evaluations: int | None = None,
    noise_from_data: bool | None = None,
) -> HoldoutValidation:
    """Fit and held-out residuals per geometry level (see :class:`HoldoutValidation`)."""
    if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0.0 < fraction < 1.0:
        raise ArgumentError("fraction", f"must be a fraction of the poses in (0, 1), e.g. 0.2, got {fraction!r}")
    n = poses.n_poses
    test, train = holdout_split(poses, fraction, seed)
    labels = poses.labels or tuple(str(i + 1) for i in range(n))
    rows = []
    for level in levels:
        try:
            result = solve_calibration(
                with_geometry(setup, level),
                poses.subset(train),
                loss=loss,
                max_evaluations=max_evaluations,
                noise_from_data=noise_from_data,
            )
        except IdentifiabilityError as err:
            raise ArgumentError(
                "fraction",
                f"= {fraction:g} leaves {train.size} of {n} poses to fit the {level} model, too few ({err}); "
                "hold out a smaller fraction, e.g. 0.2",
            ) from None
        held = result.problem.replace(
            q_rad=poses.q_rad[test],
            T_world_tool_measured=poses.measured_T_world_tool[test],
            pose_labels=tuple(labels[i] for i in test),
            p_markers_measured=None if poses.p_markers_m is None else poses.p_markers_m[test],
            session_index=_held_sessions(result.problem.session_names, poses, test, fraction),
        )
        rows.append(
            HoldoutLevel(
                level,
                result.identifiability.n_parameters,
                result.identifiability.n_estimated,
                result.converged,
                result.after,
                residual_stats(held, result.x),
                result.chi2_per_dof,
                result.solver.n_evaluations,
                result.solver.message,
                result.warnings,
            )
        )
    return HoldoutValidation(
        float(fraction),
        seed,
        train,
        test,
        tuple(str(labels[i]) for i in test),
        tuple(rows),
        tuple(str(labels[i]) for i in train),
    )


def holdout_split(poses: PoseSet, fraction: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(test, train)`` sorted pose indices: ``round(fraction · n)`` poses held out at random (at least one,
    never all), with several sessions ``round(fraction · n_s)`` of each session ``s``, never all of one."""
    rng = np.random.default_rng(seed)
    names, index = pose_sessions(poses)
    n = poses.n_poses
    if not names or index is None:
        perm = rng.permutation(n)
        n_test = min(max(1, round(fraction * n)), n - 1)
        return np.sort(perm[:n_test]), np.sort(perm[n_test:])
    test: list[int] = []
    for s in range(len(names)):
        members = rng.permutation(np.flatnonzero(index == s))
        test.extend(members[: min(round(fraction * members.size), members.size - 1)])
    if not test:  # every session too small to lend a pose: one from the largest
        test = [int(rng.choice(np.flatnonzero(index == np.argmax(np.bincount(index)))))]
    held = np.sort(np.asarray(test, dtype=int))
    return held, np.setdiff1d(np.arange(n), held)


def _held_sessions(
    names: Sequence[str], poses: PoseSet, test: np.ndarray, fraction: float
) -> np.ndarray | None:
    """The held-out poses' session indices in the fitted problem (None: one session)."""
    if not names:
        return None
    held = [str(poses.extra["session"][i]).strip() for i in test]
    missing = sorted(set(held) - set(names))
    if missing:
        raise ArgumentError(
            "fraction",
            f"= {fraction:g} holds out every pose of session {', '.join(missing)}: its base cannot be fitted; "
            "hold out a smaller fraction",
        )
    return np.array([names.index(v) for v in held], dtype=int)
