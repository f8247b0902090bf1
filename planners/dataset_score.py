"""Score an existing dataset: how good it is, what it cannot identify, what to add.

On the setup's identification problem at the data's poses (at the calibrated
estimate when the file has measurements, else at the nominal model):
- the observability indices and the identifiability (rank, directions in words);
- every parameter's predicted std from the noise model and priors (null where
  nothing determines it);
- D-efficiency against an optimised plan of the same size for the same setup
  and against the planner's certified bound (when the setup has a measurer);
- the weakest parameter directions; each pose's leverage (how much the
  precision drops without it); the best feasible poses to add;
- with measurements: the residual-based noise estimate, outliers and whether
  the noise model is consistent with the residuals (chi-square test);
- optionally a Monte Carlo of the same poses (empirical against predicted std).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincc

from optcal.calibration import calibrate
from optcal.identifiability import analyse_identifiability
from optcal.measurement_file import PoseSet
from optcal.monte_carlo import monte_carlo
from optcal.observability import indices_of_jacobian
from optcal.setup_file import Setup

from .candidates import candidate_pool
from .design_bound import d_efficiency
from .selection import greedy
from .session_plan import design_problem, optimised_design
from .workspace import shared_workspace

__all__ = ["SCHEMA", "DatasetScore", "score_dataset"]

SCHEMA = "optcal.score/1"


@dataclass(frozen=True)
class DatasetScore:
    """A scored dataset.

    Attributes:
        doc: the ``optcal.score/1`` document (``score.json``).
        add_q_rad: (K, n) the poses to add (``--add K``), or None.
        add_q_measurer_rad: (K, n_measurer) a measurer configuration for each, or None.
        calibration: the calibration of a measurement file, or None for a pose list.
    """

    doc: dict
    add_q_rad: np.ndarray | None = None
    add_q_measurer_rad: np.ndarray | None = None
    calibration: object = None


def _std_table(reg, est, C) -> dict:
    out = {p.name: None for p in reg}
    for j, i in enumerate(est):
        out[reg[i].name] = float(np.sqrt(C[j, j]) * reg[i].to_display)
    return out


def score_dataset(
    setup: Setup,
    poses: PoseSet,
    add: int = 0,
    pool_size: int = 20000,
    monte_carlo_runs: int = 0,
    seed: int = 0,
    progress=None,
) -> DatasetScore:
    """Score a pose list or measurement file (see the module docstring)."""
    times = {}
    t = time.perf_counter()
    add_q = add_qm = None
    measured = poses.T_world_tool is not None
    result = None
    if measured:
        result = calibrate(setup, poses)
        problem, x = result.problem, result.x
    else:
        problem = design_problem(setup, poses.q_rad)
        problem = problem.replace(pose_labels=poses.labels or None)
        x = problem.zero()
    ident = analyse_identifiability(problem, x)
    est = np.flatnonzero(ident.estimated)
    reg = problem.parameters
    design = problem.replace(T_world_tool_measured=None)
    blocks = design.pose_jacobians(x)[:, :, est]
    P = design.prior_jacobian()[:, est]
    F0 = P.T @ P
    J = np.vstack([blocks.reshape(-1, est.size), P])
    F = J.T @ J
    C = np.linalg.inv(F)
    obs = indices_of_jacobian(J, [reg[i].name for i in est], problem.n_poses)
    times["problem and indices"] = time.perf_counter() - t

    doc = {
        "schema": SCHEMA,
        "data": {
            "source": poses.source,
            "n_poses": poses.n_poses,
            "measured": measured,
            "orientation": bool(problem.use_orientation),
            "evaluated_at": "the calibrated estimate" if measured else "the nominal model",
        },
        "criteria": obs.to_json(),
        "identifiability": {
            **ident.to_json(),
            "parameters": {
                p.name: {"identifiable": bool(ident.identifiable[i]), "determined_by": ident.determined_by[i]}
                for i, p in enumerate(reg)
            },
        },
        "predicted_std": _std_table(reg, est, C),
        "units": {"predicted_std": "deg for offsets and rotations, mm for translations"},
    }

    # weakest directions: smallest singular vectors of the column-scaled J
    norms = np.linalg.norm(J, axis=0)
    _, s, Vt = np.linalg.svd(J / norms, full_matrices=False)
    weakest = []
    for k in range(1, min(3, s.size) + 1):
        v = Vt[-k]
        top = np.argsort(-np.abs(v))[:4]
        weakest.append(
            {
                "singular_value_scaled": float(s[-k]),
                "components": {reg[est[j]].name: float(v[j]) for j in top if abs(v[j]) > 0.05},
            }
        )
    doc["weakest_directions"] = weakest

    # leverage: what removing each pose costs (log det drop, worst std increase)
    H = blocks @ C @ np.swapaxes(blocks, 1, 2)
    r = blocks.shape[1]
    sign, ld = np.linalg.slogdet(np.eye(r) - H)
    drop = np.where(sign > 0, -ld, np.inf)
    std0 = np.sqrt(np.diag(C))
    leverage = []
    for i in range(problem.n_poses):
        entry = {
            "pose": problem.pose_labels[i],
            "log_det_drop": float(drop[i]) if np.isfinite(drop[i]) else None,
        }
        if np.isfinite(drop[i]) and drop[i] < 30.0:
            Fi = F - blocks[i].T @ blocks[i]
            std_i = np.sqrt(np.diag(np.linalg.inv(Fi)))
            j = int(np.argmax(std_i / std0))
            entry.update(
                worst_std_increase_percent=float(100 * (std_i[j] / std0[j] - 1)), parameter=reg[est[j]].name
            )
        else:  # indispensable: without it the data lose a parameter (log det -> -inf)
            entry.update(
                log_det_drop=None,
                worst_std_increase_percent=None,
                parameter="indispensable: without this pose the data lose a parameter",
            )
        leverage.append(entry)
    doc["leverage"] = sorted(
        leverage, key=lambda e: -np.inf if e["log_det_drop"] is None else -e["log_det_drop"]
    )

    if measured:
        dof = problem.n_data_rows - est.size
        rss = result.chi2_per_dof * max(dof, 1)
        p_value = float(gammaincc(dof / 2.0, rss / 2.0))  # chi-square upper tail
        doc["measurements"] = {
            "noise_estimate": {
                "position_mm": result.noise_position_mm,
                "orientation_deg": result.noise_orientation_deg,
            },
            "chi2_per_dof": result.chi2_per_dof,
            "chi2_p_value": p_value,
            "noise_model_consistent": bool(1e-3 < p_value < 1 - 1e-3),
            "outliers": result.outlier_poses(),
            "converged": result.converged,
        }

    if setup.measurer is not None:
        t = time.perf_counter()
        chain = setup.chain
        q_pool, _ = candidate_pool(
            chain.lower_rad, chain.upper_rad, pool_size, setup.plan.joint_margin_rad, seed
        )
        feas = shared_workspace(setup, q_pool, progress=progress)
        ok = np.flatnonzero(feas.ok)
        times["pool and feasibility"] = time.perf_counter() - t
        if ok.size >= poses.n_poses:
            t = time.perf_counter()
            pool_problem = design_problem(setup, q_pool[ok])
            pool_blocks = pool_problem.pose_jacobians(pool_problem.zero())[:, :, est]
            k = poses.n_poses
            best, bound = optimised_design(pool_blocks, k, F0, seed=seed)  # as `optcal plan` makes it
            Fb = F0 + np.einsum("kri,krj->ij", pool_blocks[best], pool_blocks[best])
            ld_best = float(np.linalg.slogdet(Fb)[1])
            # the pool lives at the nominal model: compare the dataset there too
            nominal = design.pose_jacobians(design.zero())[:, :, est] if measured else blocks  # x is nominal
            Fn = F0 + np.einsum("kri,krj->ij", nominal, nominal)
            ld = float(np.linalg.slogdet(Fn)[1])
            own = shared_workspace(setup, poses.q_rad)
            doc["data"]["in_shared_workspace"] = int(own.ok.sum())
            doc["d_efficiency"] = {
                "vs_optimised_plan": float(np.exp((ld - ld_best) / est.size)),
                "vs_bound": float(d_efficiency(ld, bound, est.size)),
                "optimised_plan_vs_bound": float(d_efficiency(ld_best, bound, est.size)),
                "bound_kind": bound.kind,
                "pool": {"size": pool_size, "feasible": int(ok.size)},
                "note": "all at the nominal model; the bound covers designs drawn from the feasible pool: "
                "a dataset with poses outside the shared workspace can exceed it",
            }
            times["optimised plan and bound"] = time.perf_counter() - t
        if add > 0 and ok.size >= add:
            t = time.perf_counter()
            all_blocks = np.concatenate([blocks, pool_blocks])
            forced = np.arange(problem.n_poses)
            picked = greedy(all_blocks, problem.n_poses + add, F0=F0, forced=forced)
            new = np.array([i - problem.n_poses for i in picked if i >= problem.n_poses])
            Fa = F0 + np.einsum("kri,krj->ij", all_blocks[picked], all_blocks[picked])
            Ca = np.linalg.inv(Fa)
            doc["add"] = {
                "k": add,
                "poses_deg": [
                    {j: float(np.rad2deg(v)) for j, v in zip(chain.joint_names, q_pool[ok][i], strict=True)}
                    for i in new
                ],
                "measurer_deg": [[float(v) for v in np.rad2deg(feas.q_measurer_rad[ok][i])] for i in new],
                "predicted_std_after": _std_table(reg, est, Ca),
            }
            add_q, add_qm = q_pool[ok][new], feas.q_measurer_rad[ok][new]
            times["poses to add"] = time.perf_counter() - t

    if monte_carlo_runs > 0:
        t = time.perf_counter()
        mc = monte_carlo(design, monte_carlo_runs, x_true=x, seed=seed, progress=progress)
        doc["monte_carlo"] = mc.to_json()
        times["monte carlo"] = time.perf_counter() - t
    doc["timings_s"] = times
    return DatasetScore(doc, add_q, add_qm, result)
