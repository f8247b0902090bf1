"""Several markers on the tool body: their start positions, and the frames' start from one marker.

Each marker k is a point fixed on the tool body at ``m_k`` in the tool frame
(``marker.<k>.x/y/z`` is its error from the nominal ``m_k0``, m inside, mm at
the edges); it is measured at ``p_ik = T_world_tool,i · m_k`` in pose i. A
marker missing in a pose drops that marker only. A measured orientation is the
tool frame's.

Start values, closed form: with the frames known (the setup's nominal, or
:func:`optcal.identification.initialisation.initial_frames` run on the marker seen in most
poses), ``m_k = mean_i R_i^T (p_ik - t_i)`` over the poses where k is seen,
with ``(R_i, t_i)`` the model's tool pose at zero offsets.

Identifiability: the markers' offsets and the tool frame's origin are one
thing (the datum holds the tool translation at nominal and lets the markers
absorb it); from positions only, free markers also absorb the tool's rotation,
while three known, non-collinear markers determine it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from optcal.errors import IdentifiabilityError

__all__ = ["marker_start", "most_seen_marker"]


def most_seen_marker(p_markers_m: np.ndarray) -> tuple[int, np.ndarray]:
    """``(k, seen)``: the marker measured in most poses and its (N,) mask."""
    seen = np.all(np.isfinite(p_markers_m), axis=2)
    k = int(np.argmax(seen.sum(axis=0)))
    return k, seen[:, k]


def marker_start(T_world_tool: np.ndarray, p_markers_m: np.ndarray, labels: Sequence[str]) -> np.ndarray:
    """Marker positions in the tool frame (K, 3) [m] from model tool poses (N, 4, 4) and
    measured marker positions (N, K, 3) (NaN where missing)."""
    R, t = T_world_tool[:, :3, :3], T_world_tool[:, :3, 3]
    local = np.einsum("nji,nkj->nki", R, p_markers_m - t[:, None, :])  # R^T (p - t)
    seen = np.all(np.isfinite(local), axis=2)
    if not seen.any(axis=0).all():
        missing = [str(lab) for lab, s in zip(labels, seen.any(axis=0), strict=True) if not s]
        raise IdentifiabilityError(
            f"marker(s) {', '.join(missing)} never measured; drop them from [measurements] markers"
        )
    return np.nanmean(np.where(seen[..., None], local, np.nan), axis=0)
