"""One solve's evaluations of its problem, kept by parameter vector, so none is computed twice.

A solve evaluates the residuals and the Jacobian at the points its finish
(:func:`~optcal.solvers.covariance.finish_result`) needs again: the start (the residuals
before) and the solution (the covariance and stds, the residuals after, the noise they show,
the outlier test). :class:`Evaluations` keeps the first and the last few, keyed by the bytes
of the full parameter vector, and hands back the same numbers. It belongs to one solve of one
problem and is never stored on the problem: its copies
(:meth:`~optcal.identification.identification_problem.IdentificationProblem.replace`,
``pose_block``) are other problems with other numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["Evaluations"]

Errors = tuple[np.ndarray, np.ndarray]


class Evaluations:
    """The pose errors, residuals and Jacobians of ``problem`` at the points asked for.

    Values handed out are the kept arrays: read them, never write them (the solver's callbacks
    give scipy copies).

    Attributes:
        problem: the problem evaluated.
        keep: how many of the latest points' errors and residuals are kept (besides the first);
            of the Jacobians (the largest arrays) only the latest.
    """

    def __init__(self, problem: IdentificationProblem, keep: int = 3) -> None:
        self.problem = problem
        self.keep = keep
        self._errors: dict[bytes, tuple[Errors, np.ndarray | None]] = {}
        self._jacobians: dict[bytes, np.ndarray] = {}
        self._data_jacobian: tuple[bytes, np.ndarray] | None = None
        self._chunk_jacobians: tuple[bytes, list[np.ndarray]] | None = None

    @classmethod
    def of(cls, problem: IdentificationProblem, evaluations: Evaluations | None) -> Evaluations:
        """``evaluations`` (a solver's, of ``problem``: :class:`~optcal.errors.ArgumentError` for
        another problem's), or a fresh one of ``problem``."""
        if evaluations is None:
            return cls(problem)
        if evaluations.problem is not problem:
            raise ArgumentError("evaluations", "must be of the problem being finished (the solver's own Evaluations)")
        return evaluations

    @classmethod
    def seen_at(cls, problem: IdentificationProblem, x: npt.ArrayLike, seen: dict[str, Any]) -> Evaluations:
        """A fresh one of ``problem`` holding what was evaluated at ``x`` on the way (the ``seen`` of
        :func:`~optcal.identification.identifiability.analyse_identifiability` there: the pose errors,
        the data Jacobian), for a solve that starts at ``x``."""
        evaluations = cls(problem)
        if "errors" in seen:
            evaluations.put_errors(x, seen["errors"])
        if "data_jacobian" in seen:
            evaluations.put_data_jacobian(x, seen["data_jacobian"])
        return evaluations

    @staticmethod
    def _key(x: npt.ArrayLike, columns: npt.ArrayLike | None = None) -> bytes:
        key = np.asarray(x, dtype=float).tobytes()
        return key if columns is None else key + b"|" + np.asarray(columns, dtype=np.int64).tobytes()

    @staticmethod
    def _remember(store: dict[bytes, Any], key: bytes, value: Any, keep: int, pin_first: bool) -> None:
        """Keep ``value`` under ``key``, and of the others the latest ``keep`` (and the first: the start)."""
        store[key] = value
        for old in list(store)[int(pin_first) : max(len(store) - keep, int(pin_first))]:
            del store[old]

    def put_errors(self, x: npt.ArrayLike, errors: Errors) -> None:
        """Record the pose errors at ``x`` (as :meth:`~IdentificationProblem.pose_errors` gives them)."""
        self._remember(self._errors, self._key(x), (errors, None), self.keep, True)

    def errors(self, x: npt.ArrayLike) -> Errors:
        """``problem.pose_errors(x)``: position (N, 3 or 3K) [m] and orientation (N, 3) [rad]."""
        key = self._key(x)
        if key not in self._errors:
            self._remember(self._errors, key, (self.problem.pose_errors(np.asarray(x, dtype=float)), None), self.keep, True)
        return self._errors[key][0]

    def residual(self, x: npt.ArrayLike) -> np.ndarray:
        """``problem.residual(x)``: the weighted data rows of :meth:`errors`, then the prior rows."""
        key = self._key(x)
        errors = self.errors(x)
        r = self._errors[key][1]
        if r is None:
            r = np.concatenate([self.problem.weighted_errors(errors), self.problem.prior_residual(x)])
            self._errors[key] = (errors, r)
        return r

    def put_chunk_jacobians(self, x: npt.ArrayLike, columns: npt.ArrayLike, chunks: list[np.ndarray]) -> None:
        """Record each pose chunk's data Jacobian on ``columns`` at ``x`` (the stacked solve's
        last pass, chunked as :func:`~optcal.identification.stacked_qr.pose_chunks`)."""
        self._chunk_jacobians = (self._key(x, columns), chunks)

    def chunk_jacobians(self, x: npt.ArrayLike, columns: npt.ArrayLike) -> list[np.ndarray] | None:
        """The chunks' data Jacobians on ``columns`` at ``x`` recorded by :meth:`put_chunk_jacobians`, or None."""
        kept = self._chunk_jacobians
        return kept[1] if kept is not None and kept[0] == self._key(x, columns) else None

    def put_data_jacobian(self, x: npt.ArrayLike, J_data: np.ndarray) -> None:
        """Record the data Jacobian at ``x`` (as :meth:`~IdentificationProblem.data_jacobian` gives
        it), for the first :meth:`jacobian` there (then dropped)."""
        self._data_jacobian = (self._key(x), J_data)

    def jacobian(self, x: npt.ArrayLike, columns: npt.ArrayLike) -> np.ndarray:
        """``problem.jacobian(x)[:, columns]`` (data rows, then prior rows)."""
        key = self._key(x, columns)
        if key not in self._jacobians:
            given, self._data_jacobian = self._data_jacobian, None
            if given is not None and given[0] == self._key(x):  # problem.jacobian's numbers, not computed again
                full = np.vstack([given[1], self.problem.prior_jacobian()])
            else:
                full = self.problem.jacobian(np.asarray(x, dtype=float))
            J = full[:, np.asarray(columns, dtype=int)]
            self._remember(self._jacobians, key, J, 1, False)  # the finish asks for the latest (scipy's last call)
        return self._jacobians[key]
