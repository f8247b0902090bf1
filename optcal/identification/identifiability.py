"""Identifiability: numerical rank, unidentifiable directions named in words, the datum.

On the column-scaled data Jacobian (each column to unit norm, scale-free):
- the numerical rank and null space (SVD);
- a parameter is *identifiable* when the data alone determine it (no null
  direction touches it);
- the *datum rule* (DOMAIN.md): the solver estimates a maximal independent
  set of parameters, chosen greedily with frames (base, tool) before joint
  offsets before geometry; every other free parameter is held at its
  nominal (offset 0, no geometry error) "by convention" and the frames (or
  the offsets, for a geometry error that is a joint rotation) absorb it.
  Priors enter as pseudo-observations, so a prior on the base lets the data
  plus prior determine ``offset.q1`` (``determined_by = "prior"``).
- a compliance (``t = q + dq + c·tau``) is told apart from its joint's offset
  by the load only: where the applied torque about a joint is zero in every
  pose, or the same in every pose (then ``c·tau`` is one more offset), its
  compliance is unidentifiable and named so, with what to change.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.files.json_document import JsonObject
from optcal.identification.identification_problem import IdentificationProblem
from optcal.identification.stacked_qr import is_large, r_factor, stacked_r
from optcal.kinematics.forward_kinematics import fk, joint_axes
from optcal.kinematics.rigid_motion import inverse_transform

__all__ = [
    "Identifiability",
    "analyse_identifiability",
    "numerical_rank",
]

RANK_RTOL = 1e-8
# markers before the tool: with several markers the tool frame's origin (and, from positions
# alone, its orientation) is the convention the markers' offsets absorb
_GROUP_ORDER = ("base", "marker", "tool", "offset", "compliance", "geom")


@dataclass(frozen=True)
class Identifiability:
    """What the data (and priors) determine.

    Attributes:
        names: parameter names, registry order.
        rank: numerical rank of the scaled data Jacobian.
        singular_values: (n,) of the column-scaled data Jacobian, descending.
        identifiable: (n,) bool, determined by the data alone.
        estimated: (n,) bool, estimated by the solver (the rest is held at nominal).
        determined_by: per parameter ``"data"``, ``"prior"``, ``"fixed"`` (prior std 0)
            or ``"convention"`` (held at nominal by the datum rule).
        unidentifiable: sentences naming each unidentifiable direction.
        datum_of: parameter held by convention -> the estimated parameters that absorb it.
    """

    names: tuple[str, ...]
    rank: int
    singular_values: np.ndarray
    identifiable: np.ndarray
    estimated: np.ndarray
    determined_by: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    datum_of: dict[str, list[str]]

    @property
    def n_parameters(self) -> int:
        return len(self.names)

    @property
    def n_estimated(self) -> int:
        return int(np.count_nonzero(self.estimated))

    def to_json(self) -> JsonObject:
        return {
            "n_parameters": self.n_parameters,
            "rank": self.rank,
            "n_estimated": self.n_estimated,
            "rank_rtol": RANK_RTOL,
            "scaling": "columns of the noise-weighted data Jacobian scaled to unit norm",
            "singular_values": [float(s) for s in self.singular_values],
            "unidentifiable": list(self.unidentifiable),
            "held_by_convention": {k: list(v) for k, v in self.datum_of.items()},
        }


_AXIS_POSES = 2000  # poses looked at for the words "rotation about the q1 axis"


def _scale_columns(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norms = np.linalg.norm(J, axis=0)
    tiny = 1e-12 * max(float(norms.max(initial=0.0)), 1e-300)
    safe = np.where(norms > tiny, norms, 1.0)
    Js = J / safe
    Js[:, norms <= tiny] = 0.0
    return Js, safe


def numerical_rank(J: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``(rank, singular values, V)`` of the column-scaled ``J`` (scale-free)."""
    Js, _ = _scale_columns(J)
    if Js.size == 0:
        return 0, np.zeros(0), np.zeros((J.shape[1], J.shape[1]))
    # V must be square (the null space); U only needs to be when there are fewer rows than columns
    _, s, Vt = np.linalg.svd(Js, full_matrices=Js.shape[0] < Js.shape[1])
    s_full = np.zeros(J.shape[1])
    s_full[: len(s)] = s
    rank = int(np.count_nonzero(s_full > RANK_RTOL * max(s_full[0], 1e-300))) if s_full[0] > 0 else 0
    return rank, s_full, Vt.T


def _greedy_independent(A: np.ndarray, order: Iterable[int]) -> list[int]:
    chosen: list[int] = []
    for k in order:
        trial = chosen + [k]
        if numerical_rank(A[:, trial])[0] == len(trial):
            chosen = trial
    return chosen


def _axis_words(problem: IdentificationProblem, joint: str, group: str) -> str | None:
    """Words for 'rotation about the joint's axis' (for a prismatic joint, 'translation
    along it') when that axis is fixed in the frame."""
    t = problem.joint_angles(problem.zero())
    if t.shape[0] > _AXIS_POSES:  # whether an axis is fixed in a frame: a spread subset shows it
        t = t[np.linspace(0, t.shape[0] - 1, _AXIS_POSES).round().astype(int)]
    origin, axis = joint_axes(problem.chain, t)
    k = problem.chain.joint_names.index(joint)
    point, axis = origin[:, k], axis[:, k]
    if group == "tool":  # express the axis line in the tool frame
        T_tb = inverse_transform(fk(problem.chain, t) @ problem.T_foot_tool0)
        point = np.einsum("nij,nj->ni", T_tb[:, :3, :3], point) + T_tb[:, :3, 3]
        axis = np.einsum("nij,nj->ni", T_tb[:, :3, :3], axis)
    moment = np.cross(point, axis)
    if problem.chain.is_prismatic(joint):  # a slide is absorbed as a translation: only its direction matters
        if np.ptp(axis, axis=0).max() >= 1e-9:
            return None
        a = axis[0]
        principal = int(np.argmax(np.abs(a)))
        if abs(abs(a[principal]) - 1.0) < 1e-9:
            sign = "" if a[principal] > 0 else "-"
            return f"{group} translation along its own {sign}{'xyz'[principal]} (the {joint} axis)"
        return f"{group} translation along the {joint} axis"
    if not (np.ptp(axis, axis=0).max() < 1e-9 and np.ptp(moment, axis=0).max() < 1e-9):
        return None
    a, m = axis[0], moment[0]
    words = f"the {joint} axis"
    principal = int(np.argmax(np.abs(a)))
    if np.linalg.norm(m) < 1e-9 and abs(abs(a[principal]) - 1.0) < 1e-9:
        sign = "" if a[principal] > 0 else "-"
        words = f"its own {sign}{'xyz'[principal]} ({words})"
    return f"{group} rotation about {words}"


def _jacobian_r(problem: IdentificationProblem, x: np.ndarray, seen: dict[str, Any] | None) -> np.ndarray:
    """The R factor of the data Jacobian at ``x`` (rank questions about column subsets of a tall
    matrix are answered on it), filling ``seen`` as :func:`analyse_identifiability` says."""
    if is_large(problem):  # accumulated over pose chunks: the same R, never the whole Jacobian
        chunks: list[tuple[np.ndarray, np.ndarray]] | None = None if seen is None else []
        R = stacked_r(problem, x, with_priors=False, with_residual=False, errors=chunks)
        if seen is not None and chunks is not None:
            seen["errors"] = (np.concatenate([e for e, _ in chunks]), np.concatenate([o for _, o in chunks]))
        return R
    if seen is None:
        return r_factor(problem.data_jacobian(x))
    seen["errors"], J_blocks = problem.errors_and_jacobians(x)  # one pass of the kinematics for both
    seen["data_jacobian"] = J_blocks.reshape(problem.n_data_rows, problem.n_parameters)
    return r_factor(seen["data_jacobian"])


def analyse_identifiability(
    problem: IdentificationProblem, x: npt.ArrayLike | None = None, seen: dict[str, Any] | None = None
) -> Identifiability:
    """Rank, identifiable parameters and the datum of ``problem`` at ``x`` (default nominal).

    ``seen``: a dict that gets what the analysis evaluated at ``x`` on the way, for a solver that
    starts there (no second pass over the data): ``"errors"``, the pose errors (as
    :meth:`~optcal.identification.identification_problem.IdentificationProblem.pose_errors` gives
    them), and, below the stacked path's size, ``"data_jacobian"`` (as ``data_jacobian`` gives it).
    """
    x = problem.zero() if x is None else np.asarray(x, dtype=float)
    params = problem.parameters
    names = params.names
    n = len(names)
    J = _jacobian_r(problem, x, seen)
    rank, s, V = numerical_rank(J)
    null = V[:, rank:]
    identifiable = np.linalg.norm(null, axis=1) < 1e-6 if null.size else np.ones(n, bool)

    fixed = np.array([p.is_fixed for p in params])
    A = r_factor(np.vstack([J, problem.prior_jacobian()]))
    order = [i for g in _GROUP_ORDER for i in params.group_indices(g) if not fixed[i]]
    chosen = _greedy_independent(A, order)
    estimated = np.zeros(n, bool)
    estimated[chosen] = True

    determined_by = []
    for i in range(n):
        if fixed[i]:
            determined_by.append("fixed")
        elif not estimated[i]:
            determined_by.append("convention")
        elif identifiable[i]:
            determined_by.append("data")
        else:
            # estimated but not by the data alone: a prior resolves its direction, or a
            # convention-held parameter's direction is absorbed into it.
            determined_by.append("prior" if _needs_prior(J, chosen, fixed, i) else "data")

    sentences: list[str] = []
    datum_of: dict[str, list[str]] = {}
    As, _ = _scale_columns(A)
    for i in range(n):
        if estimated[i] or fixed[i]:
            continue
        col = As[:, i]
        p = params[i]
        if p.group == "compliance":
            words = _compliance_words(problem, p.joint)
            if words is not None:
                sentences.append(f"{names[i]}{words}")
                datum_of[names[i]] = [] if words.startswith(":") else [f"offset.{p.joint}"]
                continue
        if np.linalg.norm(col) == 0.0:
            sentences.append(f"{names[i]}: no effect on the measured quantities (held at its nominal)")
            datum_of[names[i]] = []
            continue
        c, *_ = np.linalg.lstsq(As[:, chosen], col, rcond=None)
        partners = [names[chosen[j]] for j in range(len(chosen)) if abs(c[j]) > 1e-6]
        datum_of[names[i]] = partners
        groups = {params[params.index(p)].group for p in partners}
        words = None
        if p.group == "offset" and len(groups) == 1 and groups <= {"base", "tool"}:
            group = groups.pop()
            words = _axis_words(problem, p.joint, group)
            if words is not None and len({params[params.index(q)].session for q in partners}) > 1:
                words += f", in every session at once ({', '.join(partners)})"
        if words is None:
            words = partners[0] if len(partners) == 1 else "a combination of " + ", ".join(partners)
        sentences.append(f"{names[i]} ≡ {words}")
    return Identifiability(
        names, rank, s, identifiable, estimated, tuple(determined_by), tuple(sentences), datum_of
    )


def _compliance_words(problem: IdentificationProblem, joint: str) -> str | None:
    """Why a joint's compliance is unidentifiable, when its torque does not vary (else None)."""
    k = problem.chain.joint_names.index(joint)
    tau = problem.tau_Nm[:, k]
    scale = float(np.abs(problem.tau_Nm).max(initial=0.0))
    unit = "force along" if problem.chain.is_prismatic(joint) else "torque about"
    if scale == 0.0 or np.abs(tau).max() <= 1e-9 * scale:
        return (
            f": no applied {unit} {joint} in any pose (load the tool: wrench columns fx … mz, "
            f"with a {unit} {joint} in several poses)"
        )
    if np.ptp(tau) <= 1e-9 * scale:
        return (
            f" ≡ offset.{joint} (the applied {unit} {joint} is the same in every pose, so c·tau is one "
            f"more offset; vary the load)"
        )
    return None


def _needs_prior(J: np.ndarray, chosen: list[int], fixed: np.ndarray, i: int) -> bool:
    """True when parameter ``i`` is determined only thanks to priors or fixed values.

    Drop the prior rows and free the fixed parameters, keep the convention
    holdings: if a null direction then touches ``i``, a prior determined it.
    """
    cols = chosen + [int(k) for k in np.flatnonzero(fixed) if k not in chosen]
    rank, _, V = numerical_rank(J[:, cols])
    null = V[:, rank:]
    return bool(null.size) and bool(np.linalg.norm(null[cols.index(i)]) >= 1e-6)
