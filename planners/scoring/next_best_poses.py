"""The next best poses of an adaptive session, and the stopping rule.

What has been measured is calibrated first (by the caller); the design problem is
nonlinear, so the information blocks of the measured poses and of a fresh feasible
pool (:mod:`.feasible_pool`) are evaluated at the current estimate ``x``
(:func:`optcal.identification.design_information.design_information`, then ``.evaluated``). The
measured poses are forced into a greedy D design (:func:`.greedy_design.greedy`)
and the K best pool poses follow, at least ``[plan] min_separation_deg`` from each
other and from the measured ones (:mod:`optcal.planners.plan.pose_separation`).

Given where the session stands (``resume``, :mod:`optcal.planners.session.resume`),
they are chained as the rest of the session on the same bolt-up: the measured
rows' measurer branch, from the last measured pose back to where the session
began, every move checked at the current estimate, so the measurer's ``a1..a7``
are those at the estimate; a pose the greedy wants that only another branch
reaches is named (it needs a re-bolt: a new session). Without ``resume`` (or
when no chain exists) they are put in measuring order from the last measured
pose (:func:`.travel_order.travel_order`).

The stopping rule ``[session] target_std`` (:func:`.session_settings.parse_target_std`)
gives a target 1-sigma per group (``offset_deg``, ``base_mm``, ...) or per parameter
name. The data meet it when every targeted parameter's predicted std (the information
of the measured poses at ``x``) is at most its target; otherwise the same greedy is
continued, pose after pose, until the prediction meets every target or a cap is hit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, IdentifiabilityError, SetupError
from optcal.files.setup_file import Setup
from optcal.identification.design_information import DesignInformation, design_information
from optcal.identification.identifiability import Identifiability
from optcal.identification.identification_problem import IdentificationProblem
from optcal.option_words import option
from optcal.planners.design.greedy_design import greedy
from optcal.planners.plan.plan_settings import plan_settings
from optcal.planners.plan.pose_separation import separate_poses
from optcal.planners.pool.feasible_pool import FeasiblePool, PoolSummary, feasible_pool, without_poses
from optcal.planners.session.resume import Resume, next_labels, other_branch_poses
from optcal.planners.session.runnable_session import RunnableSession, SessionError
from optcal.planners.session.session_chaining import chain_design
from optcal.planners.session.session_settings import TARGET_GROUPS, parse_target_std
from optcal.planners.session.travel_order import travel_order

__all__ = ["DEFAULT_CAP", "NextBest", "next_best_poses", "parameter_targets", "poses_to_targets", "unmet_targets"]

DEFAULT_CAP = 200
"""Most further poses the stopping rule's prediction looks ahead."""


@dataclass(frozen=True)
class NextBest:
    """The next best poses after the measured ones.

    Attributes:
        q_rad: (K, n) the next limb configurations [rad], in measuring order from the last measured pose.
        q_measurer_rad: (K, n_measurer) a measurer configuration for each [rad].
        joint_names, measurer_joint_names: the two chains' joint names.
        n_measured: poses already measured (forced into the design).
        std_now: determined parameter name -> predicted 1-sigma of the measured poses at ``x`` [deg, mm].
        std_after: the same with the K next poses added.
        targets: parameter name -> target 1-sigma [deg, mm] (the determined parameters the rule targets).
        unmet: names whose ``std_now`` exceeds their target (empty: stop).
        more_needed: predicted further poses until every target is met (0 when met; None without
            targets, or when the cap is hit first).
        cap: the most further poses the prediction looked at.
        pool: the fresh feasible pool's summary.
        labels: (K,) the next poses' labels (after the measured ones', never the same).
        session: the next poses chained on the measured session's bolt-up
            (:class:`~optcal.planners.session.runnable_session.RunnableSession`), or None.
        rebolt_q_rad: (R, n) poses the greedy wanted that only another measurer branch reaches
            (a new session, a re-bolt) [rad].
        notes: lines the summary states (where the branch came from, why there is no session).
    """

    q_rad: np.ndarray
    q_measurer_rad: np.ndarray
    joint_names: tuple[str, ...]
    measurer_joint_names: tuple[str, ...]
    n_measured: int
    std_now: dict[str, float | None]
    std_after: dict[str, float | None]
    targets: dict[str, float]
    unmet: tuple[str, ...]
    more_needed: int | None
    cap: int
    pool: PoolSummary
    labels: tuple[str, ...] = ()
    session: RunnableSession | None = None
    rebolt_q_rad: np.ndarray | None = None
    notes: tuple[str, ...] = ()

    @property
    def stop(self) -> bool:
        """Whether the data already meet every target (False without targets)."""
        return bool(self.targets) and not self.unmet

    @property
    def cap_hit(self) -> bool:
        return bool(self.unmet) and self.more_needed is None

    def to_json(self) -> dict[str, Any]:
        return {
            "n_measured": self.n_measured,
            "n_next": int(self.q_rad.shape[0]),
            "predicted_std_now": self.std_now,
            "predicted_std_after": self.std_after,
            "target_std": self.targets,
            "unmet": list(self.unmet),
            "stop": self.stop,
            "more_needed": self.more_needed,
            "cap": self.cap,
            "cap_hit": self.cap_hit,
            "labels": list(self.labels),
            "session": None if self.session is None else self.session.to_json(),
            "rebolt_q_deg": None if self.rebolt_q_rad is None else np.rad2deg(self.rebolt_q_rad).tolist(),
            "notes": list(self.notes),
            "pool": self.pool.to_json(),
            "units": {"predicted_std": "deg for offsets and rotations, mm for translations"},
        }


def parameter_targets(table: Mapping[str, float], info: DesignInformation, where: str = "<string>") -> dict[str, float]:
    """Determined parameter name -> target 1-sigma [deg, mm] from a checked ``target_std`` table.

    A group key (``offset_deg``) targets the group's estimated parameters in that unit; a parameter
    name wins over its group. A name the model does not have, a parameter the model does not
    estimate (held at its nominal by the datum rule, or fixed by a prior std of 0) and a group of
    such parameters only raise :class:`SetupError`: measuring cannot reach such a target.
    """
    reg = info.problem.parameters
    known = {p.name for p in reg}
    for key in table:
        if key not in TARGET_GROUPS and key not in known:
            raise SetupError(
                f"{where}: [session] target_std names '{key}', not a parameter of this model; "
                f"parameters: {', '.join(sorted(known))}"
            )
    estimated = {reg[int(i)].name for i in info.estimated}
    for key in table:
        covers = [p.name for p in reg if key in (p.name, f"{p.group}_{p.unit}")]
        if covers and not set(covers) & estimated:
            raise SetupError(f"{where}: [session] target_std.{key} cannot be reached: {_held_words(info, covers)}; "
                             "no measurement changes that std: drop the key")
    out: dict[str, float] = {}
    for i in info.estimated:
        p = reg[i]
        target = table.get(p.name, table.get(f"{p.group}_{p.unit}"))
        if target is not None:
            out[p.name] = float(target)
    return out


def _held_words(info: DesignInformation, names: list[str]) -> str:
    """Why parameters are not estimated, in words (the datum rule and what absorbs them, or a fixed prior)."""
    ident = info.identifiability
    why = dict(zip(ident.names, ident.determined_by, strict=True))
    words = []
    for name in names:
        if why.get(name) == "convention":
            absorb = ident.datum_of.get(name, [])
            words.append(f"{name} is held at its nominal by the datum rule"
                         + (f", its error absorbed by {', '.join(absorb)}" if absorb else ""))
        elif why.get(name) == "fixed":
            words.append(f"{name} is fixed at its nominal (prior std 0 in the setup)")
        else:
            words.append(f"{name} is not estimated (the data do not determine it)")
    return "; ".join(words)


def unmet_targets(std: Mapping[str, float | None], targets: Mapping[str, float]) -> tuple[str, ...]:
    """Names whose predicted std (None = undetermined) exceeds the target."""
    return tuple(n for n, t in targets.items() if (v := std.get(n)) is None or v > t)


def poses_to_targets(
    info: DesignInformation, picked: npt.ArrayLike, n_forced: int, targets: Mapping[str, float]
) -> int | None:
    """Fewest poses of the nested design ``picked`` after its ``n_forced`` first that meet every target, or None."""
    picked = np.asarray(picked, dtype=int)
    F = info.information(picked[:n_forced])
    for j in range(n_forced, len(picked) + 1):
        if j > n_forced:
            B = info.blocks[picked[j - 1]]
            F = F + B.T @ B
        sign, _ = np.linalg.slogdet(F)
        if sign > 0 and not unmet_targets(info.std_table(np.linalg.inv(F)), targets):
            return j - n_forced
    return None


def next_best_poses(
    setup: Setup,
    problem: IdentificationProblem,
    x: np.ndarray,
    n_next: int,
    identifiability: Identifiability | None = None,
    pool_size: int = 20000,
    seed: int = 0,
    cap: int = DEFAULT_CAP,
    resume: Resume | None = None,
) -> NextBest:
    """The ``n_next`` best poses after those of ``problem`` (measured), with the blocks at ``x``.

    ``problem``: the calibration's identification problem (its poses are the measured ones);
    ``x``: (n,) the current estimate (SI); ``identifiability``: the calibration's (default:
    analysed at ``x``); ``resume``: where the session stands (the poses are then chained on its
    bolt-up, see the module docstring). The stopping rule is the setup's ``[session] target_std``.
    """
    for name, v, low in (("poses", n_next, 1), ("cap", cap, 1)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            raise ArgumentError(name, f"must be a whole number >= {low}, got {v!r}")
    if setup.measurer is None:
        raise SetupError(f"{setup.path}: next poses need a measurer (measurer = \"...\") to check they can be measured")
    table = parse_target_std((setup.raw.get("session") or {}).get("target_std"), setup.path)
    measured = design_information(problem, x, identifiability)
    pool = without_poses(feasible_pool(setup, pool_size, seed), problem.q_rad)  # new poses, not repeats
    if pool.size < n_next:
        raise IdentifiabilityError(
            f"only {pool.size} of {pool_size} candidates are feasible, fewer than the {n_next} poses asked "
            f"for: ask for fewer ({option('n_next')}) or a larger pool ({option('pool_size')})"
        )
    candidates = measured.evaluated(q_rad=pool.q_rad)
    n = measured.n_poses
    both = DesignInformation(
        measured.problem,
        measured.identifiability,
        measured.x,
        measured.estimated,
        np.concatenate([measured.blocks, candidates.blocks]),
        measured.prior_rows,
    )
    forced = np.arange(n)
    targets = parameter_targets(table, measured, setup.path)
    std_now = measured.predicted_std()
    unmet = unmet_targets(std_now, targets)
    cap = int(min(cap, pool.size))
    look = max(n_next, cap if unmet else 0)
    picked = greedy(both.blocks, n + look, F0=both.F0, forced=forced)
    more = None if not targets else 0 if not unmet else poses_to_targets(both, picked, n, targets)
    F_measured = both.information(forced)
    sep = plan_settings(setup).min_separation_rad
    new, _ = separate_poses(pool.q_rad, candidates.blocks, F_measured, np.asarray(picked[n : n + n_next]) - n, sep,
                            np.asarray(problem.q_rad, dtype=float))
    labels = next_labels(resume.labels if resume is not None else tuple(problem.pose_labels or ()), n_next)
    session, new, labels, rebolt, notes = _resumed(setup, resume, pool, candidates.blocks, F_measured, new, labels,
                                                   measured.estimated.size, sep)
    if session is None:
        start = np.asarray(problem.q_rad, dtype=float)[-1]
        new = new[travel_order(pool.q_rad[new], start)]
    q_measurer = pool.q_measurer_rad[new] if session is None else session.q_measurer_rad
    return NextBest(
        pool.q_rad[new],
        q_measurer,
        tuple(setup.chain.joint_names),
        tuple(setup.measurer.joint_names),
        n,
        std_now,
        both.predicted_std(np.concatenate([forced, new + n])),
        targets,
        unmet,
        more,
        cap,
        pool.summary,
        labels,
        session,
        rebolt,
        tuple(notes),
    )


def _resumed(
    setup: Setup,
    resume: Resume | None,
    pool: FeasiblePool,
    blocks: np.ndarray,
    F_measured: np.ndarray,
    new: np.ndarray,
    labels: tuple[str, ...],
    n_params: int,
    sep: float,
) -> tuple[RunnableSession | None, np.ndarray, tuple[str, ...], np.ndarray | None, list[str]]:
    """``(session, rows, labels, rebolt_q_rad, notes)``: the next poses chained on the resumed bolt-up
    (the session None, with a note, where there is none)."""
    if resume is None:
        return None, new, labels, None, []
    notes: list[str] = []
    try:
        rebolt = pool.q_rad[new][other_branch_poses(resume, pool.q_rad[new])]
        notes.append(f"the measurer's branch: {resume.branch_from}")
        session, rows = chain_design(
            resume.setup, pool.q_rad, blocks, F_measured, new, None, n_params,
            start_rad=resume.start_rad, end_rad=resume.end_rad, branch=resume.branch,
            start_psi=resume.start_psi, offset_rad=resume.offset_rad, min_separation_rad=sep,
            also_at=None if resume.setup is setup else setup,
        )
    except (SessionError, SetupError) as err:
        notes.append(f"no session on this bolt-up ({err}); the poses in travel order, a1..a7 at the nominal")
        return None, new, labels, None, notes
    rows = np.asarray(rows, int)
    labels = labels[: rows.size]
    return replace(session, pose_labels=labels), rows, labels, rebolt, notes
