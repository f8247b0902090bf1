"""Identical measured rows found by hashing (issue 28: no copy of a 10^6-row file's rows), the same
pairs in the same order as comparing every row's bytes."""

from __future__ import annotations

import numpy as np

from optcal.files.pose_set import PoseSet, duplicate_rows


def _every_row(poses: PoseSet) -> list[tuple[str, str]]:
    """The reference: each row's bytes against those of every earlier row."""
    parts = [poses.q_rad, poses.T_world_tool.reshape(poses.n_poses, -1)]
    if poses.p_markers_m is not None:
        parts.append(np.nan_to_num(poses.p_markers_m.reshape(poses.n_poses, -1), nan=np.inf))
    rows = np.hstack(parts)
    first, pairs = {}, []
    for i, row in enumerate(rows):
        key = row.tobytes()
        if key in first:
            pairs.append((poses.labels[first[key]], poses.labels[i]))
        else:
            first[key] = i
    return pairs


def test_the_hashed_search_finds_the_pairs_every_comparison_finds():
    rng = np.random.default_rng(3)
    n = 500
    q = rng.normal(size=(n, 6))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = rng.normal(size=(n, 3))
    markers = rng.normal(size=(n, 2, 3))
    markers[rng.random((n, 2)) < 0.2] = np.nan
    for copy, of in ((17, 3), (40, 3), (99, 98), (250, 17), (400, 401 - 1)):
        q[copy], T[copy], markers[copy] = q[of], T[of], markers[of]
    q[300], T[300], markers[300] = q[301], T[301], markers[301]
    q[300, 2] = -0.0 if q[301, 2] == 0.0 else q[300, 2]  # the same row but one bit: not a copy
    q[7, 0], q[8, 0], T[8], markers[8] = 0.0, -0.0, T[7], markers[7]
    q[8, 1:] = q[7, 1:]
    labels = tuple(f"p{i}" for i in range(n))
    for p_markers in (None, markers):
        poses = PoseSet(tuple(f"q{k}" for k in range(1, 7)), q, T, True, labels, p_markers_m=p_markers)
        found = duplicate_rows(poses)
        assert found == _every_row(poses)
        assert ("p3", "p17") in found and ("p3", "p40") in found and ("p17", "p250") not in found
        assert ("p7", "p8") not in found  # 0.0 and -0.0 differ in their bytes
