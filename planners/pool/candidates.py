"""Candidate leg configurations for the planner, biased toward the joint limits.

Observability lives near the limits, so the pool mixes (fractions of ``n``, :data:`MIX`):
- corners of the joint box (every joint at a limit), each once when they are few,
  else distinct ones drawn at random;
- faces: each joint at one of its limits with probability 1/2, else uniform (never
  all of them: that would repeat a corner);
- uniform random fill;
- a scrambled Sobol low-discrepancy fill.
All inside ``[lower + margin, upper - margin]``, reproducible by seed, and
vectorised for pools of 1e6.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError
from optcal.planners.pool.sobol_points import scrambled_sobol

__all__ = ["MIX", "candidate_pool"]

MIX = {"corners": 0.05, "faces": 0.85, "uniform": 0.05, "sobol": 0.05}
"""Fractions of the pool. The D-optimal relaxation of the example setup puts all its weight
on corners and faces (none on the interior fill), and a denser sampling of the faces lets a
k-pose design come closer to the relaxation (at 2e4 candidates, 30 poses, three seeds:
0.9992 / 0.9990 / 0.9991 of the certified bound, against 0.9989 / 0.9991 / 0.9992 with 40 %
faces, and a higher log det); the fill stays for criteria that want the interior (G at gait
poses)."""


def candidate_pool(
    lower_rad: npt.ArrayLike, upper_rad: npt.ArrayLike, n: int, margin_rad: float = 0.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """``(q_rad (n, n_joints), source (n,) str)``: a candidate pool inside the shrunk joint box.

    Raises ValueError when the margin leaves no room for a joint.
    """
    lo = np.asarray(lower_rad, dtype=float) + margin_rad
    hi = np.asarray(upper_rad, dtype=float) - margin_rad
    if np.any(lo > hi):
        bad = int(np.flatnonzero(lo > hi)[0])
        raise ArgumentError(
            "margin_rad", f"leaves no range for joint {bad + 1}: lower + margin > upper - margin"
        )
    if n < 1:
        raise ArgumentError("n", f"(the pool size) must be >= 1, got {n}")
    d = lo.size
    rng = np.random.default_rng(seed)
    counts = {k: round(f * n) for k, f in MIX.items()}
    counts["uniform"] += n - sum(counts.values())
    if 2**d <= counts["corners"]:  # every corner once; the rest of their share goes to the faces
        counts["faces"] += counts["corners"] - 2**d
        counts["corners"] = 2**d
    parts, sources = [], []
    n_corners = counts["corners"]
    if n_corners:
        if 2**d == n_corners:
            bits = np.array(list(itertools.product((0.0, 1.0), repeat=d)))
        elif d < 63:  # distinct corners: draw their binary codes without replacement
            codes = rng.choice(2**d, size=n_corners, replace=False)
            bits = ((codes[:, None] >> np.arange(d)) & 1).astype(float)
        else:  # 2^63+ corners: repeats have probability ~ n^2 / 2^d
            bits = rng.integers(0, 2, size=(n_corners, d)).astype(float)
        parts.append(bits)
    if counts["faces"]:
        u = rng.uniform(size=(counts["faces"], d))
        at_limit = rng.uniform(size=(counts["faces"], d)) < 0.5
        # a face with every joint at a limit would be a corner again: free one joint of it
        full = np.flatnonzero(at_limit.all(axis=1))
        at_limit[full, rng.integers(0, d, size=full.size)] = False
        parts.append(np.where(at_limit, np.round(rng.uniform(size=u.shape)), u))
    if counts["uniform"]:
        parts.append(rng.uniform(size=(counts["uniform"], d)))
    if counts["sobol"]:
        m = int(np.ceil(np.log2(counts["sobol"])))  # Sobol is balanced in powers of 2: take a prefix
        parts.append(scrambled_sobol(d, m, rng)[: counts["sobol"]])  # scipy.stats.qmc's points, unimported
    for key in MIX:
        sources += [key] * counts[key]
    unit = np.concatenate(parts)
    return lo + unit * (hi - lo), np.array(sources)
