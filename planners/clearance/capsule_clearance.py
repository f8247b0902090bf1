"""Clearance between capsule hulls: the limb, the measuring arm and static obstacles.

Every body is a union of capsules (a segment plus a radius [m]), modelled in
:mod:`optcal.planners.clearance.capsule_model`; :func:`world_capsules` places a model at joint
angles; :func:`min_clearance` gives, per pose, the smallest surface distance
between two sets of capsules (segment distance minus both radii, negative =
penetration) and the pair achieving it. Static obstacles come from a setup's
``[[plan.obstacles]]`` (:func:`parse_obstacles`), already in the world frame.

Shapes: N poses, n joints, K and L capsules; segments are ``(..., 2, 3)``
end points ``[a, b]`` [m].
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from optcal.errors import ArgumentError, ModelError
from optcal.kinematics.chain import Chain
from optcal.kinematics.forward_kinematics import Columns, link_columns
from optcal.kinematics.forward_kinematics import link_frames as fk_link_frames
from optcal.planners.clearance.capsule_model import CapsuleModel

__all__ = ["Clearance", "link_frames", "min_clearance", "segment_distance", "world_capsules"]

# A segment shorter than 1e-12 m is a point (its squared length would divide).
_POINT_LENGTH2_M2 = 1e-24
# Pose chunks hold about this many capsule pairs: a few temporaries of 3 x 8 bytes each for the
# bounds, the exact distances only for the pairs that may be the closest (a sixth or so): a few MB
# whatever N is.
_PAIRS_PER_CHUNK = 1 << 17
# A pair whose bounding-sphere lower bound exceeds a computed pair distance by more than this
# is not measured exactly (far above the rounding of either at metre scale, far below any clearance).
_PRUNE_TOL_M = 1e-6


@dataclass(frozen=True, eq=False)
class Clearance:
    """The smallest surface distance per pose between two capsule sets.

    Attributes:
        distance_m: (N,) segment distance minus both radii [m] of the closest
            pair; negative = penetration depth; ``inf`` when no pair is checked.
        pair: (N, 2) int indices ``(k, l)`` (capsule k of A, capsule l of B)
            achieving it; ``(-1, -1)`` when no pair is checked.
    """

    distance_m: np.ndarray
    pair: np.ndarray

    def __len__(self) -> int:
        return self.distance_m.shape[0]

    def is_clear(self, margin_m: float = 0.0) -> np.ndarray:
        """(N,) bool: every checked pair keeps more than ``margin_m`` [m] between surfaces."""
        return self.distance_m > margin_m


# ---------------------------------------------------------------- kinematics


def _check_angles(chain: Chain, t_rad: npt.ArrayLike) -> np.ndarray:
    t = np.asarray(t_rad, dtype=float)
    if t.ndim != 2 or t.shape[1] != chain.n_joints:
        raise ArgumentError("t_rad", f"must have shape (N, {chain.n_joints}) for {chain.name}, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ArgumentError("t_rad", "must be finite joint angles [rad]")
    return t


def link_frames(chain: Chain, t_rad: np.ndarray) -> np.ndarray:
    """``T_base_link`` (N, n + 1, 4, 4) of every link (:func:`optcal.kinematics.forward_kinematics.link_frames`)."""
    return fk_link_frames(chain, _check_angles(chain, t_rad))


def world_capsules(
    model: CapsuleModel, chain: Chain, T_world_base: npt.ArrayLike, t_rad: np.ndarray
) -> np.ndarray:
    """Capsule end points (N, K, 2, 3) in the world frame [m].

    Args:
        model: the chain's capsules (K), in link frames.
        chain: the chain the capsules hang on.
        T_world_base: (4, 4) or (N, 4, 4) the chain's base in the world frame.
        t_rad: (N, n) joint angles [rad].
    """
    t = _check_angles(chain, t_rad)
    N = t.shape[0]
    T = np.asarray(T_world_base, dtype=float)
    if T.shape not in ((4, 4), (N, 4, 4)):
        raise ArgumentError("T_world_base", f"must have shape (4, 4) or ({N}, 4, 4), got {T.shape}")
    unknown = [link for link in dict.fromkeys(model.links) if link not in chain.link_names]
    if unknown:
        raise ModelError(
            f"capsule link(s) {', '.join(unknown)} are not links of chain {chain.name}; "
            f"links: {', '.join(chain.link_names)}"
        )
    link_of = np.array([chain.link_names.index(link) for link in model.links], dtype=int)
    ends = model.segments_m  # (K, 2, 3)
    out = np.empty((N, len(model), 2, 3))
    links = link_columns(chain, t)  # the child link of joint k at k - 1; the base (identity) is link 0
    R_wb, p_wb = T[..., :3, :3], T[..., :3, 3]
    at_base = T.shape == (4, 4) and np.array_equal(T, np.eye(4))
    for k in sorted(set(link_of.tolist())):  # np.unique would import numpy.ma (numpy 2.4)
        on_link = np.flatnonzero(link_of == k)
        pts = ends[on_link].reshape(-1, 3)  # (2m, 3)
        used = [int(c) for c in np.flatnonzero(np.any(pts != 0.0, axis=0))]  # the axes the ends lie along
        if k and at_base:
            R_l, p = links[k - 1]
            columns = [R_l[c] for c in used]
        elif k == 0:
            p = np.broadcast_to(p_wb, (N, 3))
            columns = [np.broadcast_to(R_wb[..., c], (N, 3)) for c in used]
        else:  # T_world_base times the link frame, as (R, p): the columns the ends need
            R_l, p_l = links[k - 1]
            columns = [_column(R_wb, R_l, c) for c in used]
            p = p_wb + (R_wb[..., 0] * p_l[:, 0, None] + R_wb[..., 1] * p_l[:, 1, None] + R_wb[..., 2] * p_l[:, 2, None])
        out[:, on_link] = _placed(p, columns, pts[:, used]).reshape(N, on_link.size, 2, 3)
    return out


def _column(R_wb: np.ndarray, R_l: Columns, c: int) -> np.ndarray:
    """Column c (N, 3) of ``matmul3(R_wb, R_l)`` (R_wb (3, 3) or (N, 3, 3), R_l by its columns): the same
    products summed in the same order, the other two columns not computed."""
    out = R_wb[..., :, 0] * R_l[c][:, 0, None]
    out += R_wb[..., :, 1] * R_l[c][:, 1, None]
    out += R_wb[..., :, 2] * R_l[c][:, 2, None]
    return out


def _placed(p: np.ndarray, columns: list[np.ndarray], pts: np.ndarray) -> np.ndarray:
    """``p + R pts`` (N, M, 3) of points (M, 3) in a frame (R (N, 3, 3), p (N, 3)), written out as the sum
    of R's columns ``columns`` (N, 3) weighted by the points' coordinates along them (M, len(columns)),
    in axis order: the columns of axes no point leaves out, whose terms are exact zeros (and the
    sums the same numbers, up to the sign of a zero coordinate)."""
    if not columns:
        return np.repeat(p[:, None, :], pts.shape[0], axis=1)
    world = p[:, None, :] + columns[0][:, None, :] * pts[:, 0, None]
    for c in range(1, len(columns)):
        world += columns[c][:, None, :] * pts[:, c, None]
    return world


# ---------------------------------------------------------------- distances


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Dot product over the leading (component) axis of (3, ...) arrays."""
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def _cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cross product of (3, ...) arrays (component-first)."""
    return np.stack([x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]])


def _segment_distance(
    p0: np.ndarray, d1: np.ndarray, a: np.ndarray, q0: np.ndarray, d2: np.ndarray, e: np.ndarray
) -> np.ndarray:
    """Distance between segments ``p0 + s d1`` and ``q0 + t d2`` (s, t in [0, 1]).

    Component-first arrays (3, ...) with ``a = |d1|^2``, ``e = |d2|^2`` (...),
    all broadcastable. The closest-point scheme of Ericson, Real-Time Collision
    Detection, sec. 5.1.9: s from the lines' closest points (clamped), t from
    s, then s again where t was clamped. For parallel segments any start s is
    exact after those two projections, so a zero or rounding-level
    denominator only needs to avoid the division; for nearly parallel ones
    the cross-product form keeps s accurate.
    """
    r = p0 - q0
    b = _dot(d1, d2)
    c = _dot(d1, r)
    f = _dot(d2, r)
    point_p = a <= _POINT_LENGTH2_M2
    point_q = e <= _POINT_LENGTH2_M2
    degenerate = bool(point_p.any() or point_q.any())
    if degenerate:
        a = np.where(point_p, 1.0, a)
        e = np.where(point_q, 1.0, e)
    # s of the lines' closest points, (b f - c e) / (a e - b^2), in the cross-product form
    # (d1 x d2).(d2 x r) / |d1 x d2|^2: same value, no cancellation for nearly parallel lines
    n = _cross(d1, d2)
    denom = _dot(n, n)
    num = _dot(n, _cross(d2, r))
    s = np.divide(num, denom, out=np.zeros(num.shape), where=denom > 0.0)
    np.clip(s, 0.0, 1.0, out=s)
    t = (b * s + f) / e
    low = t < 0.0
    clamped = low | (t > 1.0)
    if clamped.any():  # t clamped to an end of Q: s is that end's projection onto P
        s_end = np.where(low, -c, b - c) / a
        s = np.where(clamped, np.clip(s_end, 0.0, 1.0), s)
        t = np.clip(t, 0.0, 1.0)
    if degenerate:  # a point against a segment: project it; two points: their distance
        s = np.where(point_q, np.clip(-c / a, 0.0, 1.0), s)
        t = np.where(point_q, 0.0, t)
        t = np.where(point_p, np.clip(f / e, 0.0, 1.0), t)
        s = np.where(point_p, 0.0, s)
    squared = (r[0] + s * d1[0] - t * d2[0]) ** 2
    squared += (r[1] + s * d1[1] - t * d2[1]) ** 2
    squared += (r[2] + s * d1[2] - t * d2[2]) ** 2
    return np.sqrt(squared)


def _components(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start points and directions (3, ...) and squared lengths (...) of segments (..., 2, 3), the
    components contiguous (the distance's forty-odd products then run on contiguous rows)."""
    p0 = np.ascontiguousarray(np.moveaxis(S[..., 0, :], -1, 0))
    d = np.ascontiguousarray(np.moveaxis(S[..., 1, :], -1, 0)) - p0
    return p0, d, _dot(d, d)


def _check_segments(S: npt.ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(S, dtype=float)
    if arr.ndim < 2 or arr.shape[-2:] != (2, 3):
        raise ArgumentError(what, f"must have shape (..., 2, 3) (segment end points [a, b]), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(what, "must hold finite end points [m]")
    return arr


def segment_distance(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Exact minimum distance [m] between segments ``P`` and ``Q`` (..., 2, 3) [m].

    Leading dimensions broadcast. Parallel, intersecting and zero-length
    (point) segments are handled; the result has the broadcast leading shape.
    """
    P = _check_segments(P, "P")
    Q = _check_segments(Q, "Q")
    try:
        shape = np.broadcast_shapes(P.shape[:-2], Q.shape[:-2]) + (2, 3)
    except ValueError:
        raise ArgumentError("P", f"{P.shape} and Q {Q.shape} have leading shapes that do not broadcast") from None
    return _segment_distance(*_components(np.broadcast_to(P, shape)), *_components(np.broadcast_to(Q, shape)))


def _check_radii(r: npt.ArrayLike, n: int, what: str) -> np.ndarray:
    arr = np.asarray(r, dtype=float)
    if arr.shape != (n,):
        raise ArgumentError(what, f"must have shape ({n},) (one radius per capsule), got {arr.shape}")
    if np.any(~np.isfinite(arr) | (arr < 0)):
        raise ArgumentError(what, "must be finite and >= 0 [m]")
    return arr


def _pairs(K: int, L: int, exclude: Iterable[Iterable[int]]) -> tuple[np.ndarray, np.ndarray]:
    keep = np.ones((K, L), dtype=bool)
    for item in exclude:
        try:
            i, j = (int(v) for v in item)
        except (TypeError, ValueError):
            raise ArgumentError("exclude", f"must hold (k, l) index pairs, got {item!r}") from None
        if not (0 <= i < K and 0 <= j < L):
            raise ArgumentError("exclude", f"pair {(i, j)} is out of range: k in [0, {K}), l in [0, {L})")
        keep[i, j] = False
    rows, cols = np.nonzero(keep)
    return rows, cols


def min_clearance(
    A: np.ndarray,
    radius_A: npt.ArrayLike,
    B: np.ndarray,
    radius_B: npt.ArrayLike,
    exclude: Iterable[Iterable[int]] = (),
    chunk_size: int | None = None,
) -> Clearance:
    """Smallest surface distance per pose between capsule sets A and B.

    Args:
        A: (N, K, 2, 3) capsule segments per pose [m] (e.g. :func:`world_capsules`).
        radius_A: (K,) radii [m].
        B: (N, L, 2, 3) moving capsules, or (L, 2, 3) static ones (obstacles) [m].
        radius_B: (L,) radii [m].
        exclude: (k, l) pairs not to check (bodies bolted together, adjacent links).
        chunk_size: poses per chunk; default: about 2^17 capsule pairs per chunk,
            so memory stays bounded for any N. The result does not depend on it.

    Returns:
        :class:`Clearance` with ``distance_m`` (N,) [m] and ``pair`` (N, 2).
    """
    A = _check_segments(A, "A")
    if A.ndim != 4:
        raise ArgumentError("A", f"must have shape (N, K, 2, 3), got {A.shape}")
    N, K = A.shape[:2]
    B = _check_segments(B, "B")
    if B.ndim == 4 and B.shape[0] != N:
        raise ArgumentError("B", f"has {B.shape[0]} poses but A has {N}; give (N, L, 2, 3) or static (L, 2, 3)")
    if B.ndim not in (3, 4):
        raise ArgumentError("B", f"must have shape (N, L, 2, 3) or (L, 2, 3), got {B.shape}")
    L = B.shape[-3]
    rA = _check_radii(radius_A, K, "radius_A")
    rB = _check_radii(radius_B, L, "radius_B")
    kk, ll = _pairs(K, L, exclude)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) or chunk_size < 1
    ):
        raise ArgumentError("chunk_size", f"must be a positive integer, got {chunk_size!r}")
    distance = np.full(N, np.inf)
    pair = np.full((N, 2), -1, dtype=int)
    if kk.size == 0 or N == 0:
        return Clearance(distance, pair)
    step = int(chunk_size) if chunk_size is not None else max(1, _PAIRS_PER_CHUNK // kk.size)
    radii = rA[kk] + rB[ll]
    spheres = _spheres(A), _spheres(B)
    for start in range(0, N, step):
        sl = slice(start, min(start + step, N))
        surface = _pair_distances(A, B, sl, spheres, (kk, ll, radii))  # (n, P)
        j = np.argmin(surface, axis=1)
        distance[sl] = surface[np.arange(surface.shape[0]), j]
        pair[sl, 0] = kk[j]
        pair[sl, 1] = ll[j]
    return Clearance(distance, pair)


Spheres = tuple[np.ndarray, np.ndarray]
"""Bounding spheres of K segments (N, K, 2, 3), or of static ones (K, 2, 3): centres (K, 3, N) and radii
(K, N) capsule-first (N = 1 for static ones), contiguous: a pair's numbers are then rows to copy."""


def _spheres(S: np.ndarray) -> Spheres:
    """The bounding spheres of segments (N, K, 2, 3) or (K, 2, 3) (see :data:`Spheres`)."""
    S = S[None] if S.ndim == 3 else S
    a, b = S[:, :, 0, :].transpose(1, 2, 0), S[:, :, 1, :].transpose(1, 2, 0)  # (K, 3, N) views
    centre = np.add(a, b, out=np.empty(a.shape))
    centre *= 0.5  # 0.5 (a + b)
    d = np.subtract(b, a, out=np.empty(a.shape)).swapaxes(0, 1)  # component-first (3, K, N)
    return centre, 0.5 * np.sqrt(_dot(d, d))


def _pair_distances(
    A: np.ndarray, B: np.ndarray, sl: slice, spheres: tuple[Spheres, Spheres],
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """(n, P) surface distances of the pairs ``(kk, ll, radii)`` at poses ``sl`` of A (N, K, 2, 3) and B
    (N, L, 2, 3) or static (L, 2, 3), exact where a pair can be the closest, ``inf`` where it cannot.

    Per pose, the pair of least bounding-sphere upper bound is measured first; a pair whose lower
    bound (the spheres' gap) exceeds that distance by more than :data:`_PRUNE_TOL_M` is farther than
    the closest pair, so it is not measured. The others' distances are the numbers a full measurement
    gives, element by element: the least and its first pair are the same. Computed pair-first (P, n)
    and returned transposed."""
    kk, ll, radii = pairs
    (cA, hA), (cB, hB) = spheres
    cA, hA = cA[:, :, sl][kk], hA[:, sl][kk]  # (P, 3, n), (P, n)
    cB, hB = (cB[:, :, sl][ll], hB[:, sl][ll]) if B.ndim == 4 else (cB[ll], hB[ll])  # static: n = 1
    g = (cA - cB).swapaxes(0, 1)
    gap = np.sqrt(_dot(g, g))
    reach = hA + hB
    r_pair = radii[:, None]
    cols = np.arange(gap.shape[1])
    first = np.argmin(gap + reach - r_pair, axis=0)
    surface = np.full(gap.shape, np.inf)
    surface[first, cols] = _measured(A, B, pairs, sl.start + cols, first)
    near = gap - reach - r_pair <= surface[first, cols][None, :] + _PRUNE_TOL_M
    near[first, cols] = False
    p, r = np.nonzero(near)
    surface[p, r] = _measured(A, B, pairs, sl.start + r, p)
    return surface.T


def _measured(
    A: np.ndarray, B: np.ndarray, pairs: tuple[np.ndarray, np.ndarray, np.ndarray], r: np.ndarray, p: np.ndarray
) -> np.ndarray:
    """Surface distances (M,) of pairs p (M,) at poses r (M,) (see :func:`_pair_distances`)."""
    kk, ll, radii = pairs
    SB = B[r, ll[p]] if B.ndim == 4 else B[ll[p]]
    return _segment_distance(*_components(A[r, kk[p]]), *_components(SB)) - radii[p]
