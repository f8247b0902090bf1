"""Which measured poses a calibration used, as short digests: calibrations that share poses are not independent.

Each measured pose (its joint readings and measured tool pose or marker
positions, as read, in SI) gets a 64-bit BLAKE2b digest of its bytes; the data
set one order-free digest of the sorted pose digests. ``calibration.json``
keeps both (the pose digests up to :data:`MAX_POSE_DIGESTS` poses), so that
``compare`` can tell two independent sessions from a file compared with
itself, or a calibration compared with one that contains its data, where the
test's combined std (``sqrt(std_A² + std_B²)``) does not hold.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["MAX_POSE_DIGESTS", "data_fingerprint", "pose_digests", "shared_poses"]

MAX_POSE_DIGESTS = 10_000  # 17 bytes of JSON each


def pose_digests(q_rad, T_world_tool=None, p_markers_m=None) -> list[str]:
    """One digest per pose (N,) of its joints (N, n) [SI] and measurement (N, 4, 4) or markers (N, M, 3)."""
    q = np.asarray(q_rad, dtype=float)
    parts = [q.reshape(q.shape[0], -1)]
    for measured in (T_world_tool, p_markers_m):
        if measured is not None:
            parts.append(np.nan_to_num(np.asarray(measured, dtype=float).reshape(q.shape[0], -1), nan=np.inf))
    rows = np.ascontiguousarray(np.hstack(parts))
    return [hashlib.blake2b(row.tobytes(), digest_size=8).hexdigest() for row in rows]


def data_fingerprint(problem) -> dict:
    """The ``data`` block of ``calibration.json``: ``n_poses``, the set's ``digest`` and the ``pose_digests``
    (None above :data:`MAX_POSE_DIGESTS` poses)."""
    digests = pose_digests(problem.q_rad, problem.T_world_tool_measured, problem.p_markers_measured)
    whole = hashlib.sha256("\n".join(sorted(digests)).encode()).hexdigest()
    return {
        "n_poses": len(digests),
        "digest": whole,
        "pose_digests": digests if len(digests) <= MAX_POSE_DIGESTS else None,
        "method": "BLAKE2b-64 of each pose's joint readings and measurement (SI float64); sha256 of the sorted set",
    }


def shared_poses(a: dict | None, b: dict | None) -> tuple[str, int | None]:
    """How two ``data`` blocks relate: ``("same", n)`` the same data, ``("shared", k)`` k poses in both,
    ``("independent", 0)`` none shared, ``("unknown", None)`` a block missing or without pose digests."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return "unknown", None
    if a.get("digest") is not None and a.get("digest") == b.get("digest"):
        return "same", a.get("n_poses")
    da, db = a.get("pose_digests"), b.get("pose_digests")
    if not isinstance(da, list) or not isinstance(db, list):
        return "unknown", None
    k = len(set(map(str, da)) & set(map(str, db)))
    return ("shared", k) if k else ("independent", 0)
