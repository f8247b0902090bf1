"""Which measured poses a calibration used, as short digests: calibrations that share poses are not independent.

Each measured pose (its joint readings and measured tool pose or marker
positions, as read, in SI) gets a 64-bit digest of its float64 words (FNV-1a
over the words, then the splitmix64 finaliser: vectorised, a million poses in
a few tens of ms, in blocks of bounded memory); the data set one order-free
digest, the sha256 of the sorted pose digests. ``calibration.json``
keeps both (the pose digests up to :data:`MAX_POSE_DIGESTS` poses), so that
``compare`` can tell two independent sessions from a file compared with
itself, or a calibration compared with one that contains its data, where the
test's combined std (``sqrt(std_A² + std_B²)``) does not hold.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from optcal.identification.identification_problem import IdentificationProblem

__all__ = ["MAX_POSE_DIGESTS", "data_fingerprint", "pose_digests", "shared_poses"]

MAX_POSE_DIGESTS = 10_000  # 17 bytes of JSON each


_FNV_OFFSET, _FNV_PRIME = np.uint64(0xCBF29CE484222325), np.uint64(0x100000001B3)
_BLOCK = 100_000  # poses hashed at a time


def _mix(h: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser: every bit of the result depends on every bit of ``h`` (uint64, wrapping)."""
    h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return h ^ (h >> np.uint64(31))


def _digests(
    q_rad: npt.ArrayLike, T_world_tool: npt.ArrayLike | None = None, p_markers_m: npt.ArrayLike | None = None
) -> np.ndarray:
    """(N,) uint64: each pose's digest (see the module docstring)."""
    q = np.asarray(q_rad, dtype=float)
    n = q.shape[0]
    out = np.empty(n, dtype=np.uint64)
    parts = [q.reshape(n, -1)] + [np.asarray(m, dtype=float).reshape(n, -1) for m in (T_world_tool, p_markers_m) if m is not None]
    with np.errstate(over="ignore"):
        for a in range(0, n, _BLOCK):
            h = np.full(min(_BLOCK, n - a), _FNV_OFFSET, dtype=np.uint64)
            for part in parts:
                words = np.ascontiguousarray(part[a : a + _BLOCK]).view(np.uint64)  # a missing marker's NaN: its bits
                for k in range(words.shape[1]):
                    h = (h ^ words[:, k]) * _FNV_PRIME
            out[a : a + _BLOCK] = _mix(h)
    return out


def pose_digests(
    q_rad: npt.ArrayLike, T_world_tool: npt.ArrayLike | None = None, p_markers_m: npt.ArrayLike | None = None
) -> list[str]:
    """One digest per pose (N,), 16 hex digits, of its joints (N, n) [SI] and measurement (N, 4, 4) or
    markers (N, M, 3)."""
    return [f"{int(v):016x}" for v in _digests(q_rad, T_world_tool, p_markers_m)]


def data_fingerprint(problem: IdentificationProblem) -> dict[str, Any]:
    """The ``data`` block of ``calibration.json``: ``n_poses``, the set's ``digest`` and the ``pose_digests``
    (None above :data:`MAX_POSE_DIGESTS` poses)."""
    digests = _digests(problem.q_rad, problem.T_world_tool_measured, problem.p_markers_measured)
    whole = hashlib.sha256(np.sort(digests).astype(">u8").tobytes()).hexdigest()
    listed = [f"{int(v):016x}" for v in digests] if digests.size <= MAX_POSE_DIGESTS else None
    return {
        "n_poses": int(digests.size),
        "digest": whole,
        "pose_digests": listed,
        "method": "64-bit FNV-1a of each pose's joint readings and measurement (SI float64) with the splitmix64 "
        "finaliser; sha256 of the sorted set",
    }


def shared_poses(a: object, b: object) -> tuple[str, int | None]:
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
