"""The candidate pool's Sobol' points (issue 28): numpy's own, equal to scipy.stats.qmc's bit for bit,
without importing scipy.stats."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from optcal.errors import ArgumentError
from optcal.planners.pool.sobol_points import scrambled_sobol


@pytest.mark.parametrize("d", [1, 2, 6, 7, 40])
def test_points_and_the_generator_left_are_scipys(d):
    for m in (0, 1, 5, 10):
        for seed in (0, 7):
            ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
            a = scrambled_sobol(d, m, ours)
            b = qmc.Sobol(d, scramble=True, rng=theirs).random_base2(m)
            assert a.dtype == b.dtype and a.shape == b.shape == (2**m, d)
            np.testing.assert_array_equal(a, b)
            # the parent generator is left as scipy leaves it (a child spawned, no draws)
            np.testing.assert_array_equal(ours.uniform(size=4), theirs.uniform(size=4))


def test_without_scipys_table_scipys_engine_draws_the_same(monkeypatch):
    """scipy moved its direction numbers' file: its own engine, the same points and generator left."""
    from optcal.planners.pool import sobol_points

    def moved(d):
        raise FileNotFoundError("_sobol_direction_numbers.npz")

    monkeypatch.setattr(sobol_points, "_direction_numbers", moved)
    ours, theirs = np.random.default_rng(3), np.random.default_rng(3)
    np.testing.assert_array_equal(scrambled_sobol(6, 5, ours), qmc.Sobol(6, scramble=True, rng=theirs).random_base2(5))
    np.testing.assert_array_equal(ours.uniform(size=4), theirs.uniform(size=4))


@pytest.mark.parametrize("damage", ["not a zip", "truncated", "short member"])
def test_a_damaged_table_falls_back_on_scipys_engine(damage, tmp_path, monkeypatch):
    """scipy's copy of the table cannot be read (not a zip file, cut short, a member too short): scipy's
    own engine, the same points, never a traceback."""
    import zipfile

    from optcal.planners.pool import sobol_points

    table = sobol_points._table_path()
    bad = tmp_path / "table.npz"
    if damage == "not a zip":
        bad.write_bytes(b"this is not a zip file" * 10)
    elif damage == "truncated":
        bad.write_bytes(table.read_bytes()[: table.stat().st_size // 2])
    else:  # every member there, but poly.npy's data cut to its header and a few bytes
        with zipfile.ZipFile(table) as src, zipfile.ZipFile(bad, "w") as dst:
            for name in src.namelist():
                data = src.read(name)
                dst.writestr(name, data[:140] if name == "poly.npy" else data)
    sobol_points._direction_numbers.cache_clear()
    monkeypatch.setattr(sobol_points, "_table_path", lambda: bad)
    try:
        want = qmc.Sobol(7, scramble=True, rng=np.random.default_rng(5)).random_base2(4)
        np.testing.assert_array_equal(scrambled_sobol(7, 4, np.random.default_rng(5)), want)
    finally:
        sobol_points._direction_numbers.cache_clear()


@pytest.mark.parametrize("d", [1, 6, 40])
def test_the_points_come_from_the_table_read_in_part_not_from_scipys_engine(d, monkeypatch):
    """Only the table's leading part is read (issue 28): the same points, and never scipy's engine."""
    import sys

    from optcal.planners.pool import sobol_points

    want = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(4)).random_base2(6)
    sobol_points._direction_numbers.cache_clear()
    monkeypatch.setitem(sys.modules, "scipy.stats", None)  # the fallback's import fails
    np.testing.assert_array_equal(scrambled_sobol(d, 6, np.random.default_rng(4)), want)


def test_points_are_a_low_discrepancy_net():
    # every elementary interval of one dimension holds exactly one of 2**m points: a (0, m, 1)-net
    x = scrambled_sobol(3, 8, np.random.default_rng(1))
    for j in range(3):
        np.testing.assert_array_equal(np.bincount(np.floor(x[:, j] * 256).astype(int), minlength=256), 1)


def test_bad_arguments_name_the_rule():
    rng = np.random.default_rng(0)
    with pytest.raises(ArgumentError, match=r"^d must"):
        scrambled_sobol(0, 3, rng)
    with pytest.raises(ArgumentError, match=r"^m must"):
        scrambled_sobol(2, 31, rng)
    with pytest.raises(ArgumentError, match=r"^rng must"):
        scrambled_sobol(2, 3, 0)  # type: ignore[arg-type]
