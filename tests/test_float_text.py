"""Issue 28: every float of a file written at once (format_floats) is the string format_float writes of it."""

import numpy as np
import pytest

from optcal.errors import ArgumentError
from optcal.files.float_text import format_float, format_floats, yaml_float, yaml_floats


def _plain(a):
    """The per-element writing format_floats replaces, nested as tolist() nests."""
    a = np.asarray(a, dtype=float)
    return [format_float(v) for v in a] if a.ndim == 1 else [_plain(row) for row in a]


TRICKY = [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
          0.1, 1 / 3, -1e-17, 1e16, 123456789.0, 0.30000000000000004]


@pytest.mark.parametrize("shape", [(16,), (4, 4), (640,), (160, 4), (0,), (3, 0)])
def test_format_floats_is_format_float_of_each_element(shape):
    rng = np.random.default_rng(3)
    n = int(np.prod(shape))
    values = np.resize(np.array(TRICKY), n)  # zeros of both signs side by side, repeats, nan, inf
    values[::3] = rng.normal(size=values[::3].size) * 10.0 ** rng.integers(-12, 12, size=values[::3].size)
    values = values.reshape(shape)
    assert format_floats(values) == _plain(values)
    with np.errstate(over="ignore"):  # the largest doubles are inf in float32
        single = values.astype(np.float32)
    assert format_floats(single) == _plain(single)
    assert format_floats(values.T) == _plain(values.T)  # not contiguous


def test_both_zeros_keep_their_signs_among_many():
    v = np.tile([0.0, -0.0, 1.0], 100)  # above the one-by-one size: distinct by bits, not by value
    out = format_floats(v)
    assert out[:3] == ["0.0", "-0.0", "1.0"] and out == _plain(v)


def test_integers_and_a_scalar():
    assert format_floats([1, 2]) == ["1.0", "2.0"]
    with pytest.raises(ArgumentError, match="format_float"):
        format_floats(3.0)


def test_yaml_floats_read_back_as_the_same_floats_in_yaml_1_1():
    """PyYAML (YAML 1.1, which ROS 2's Python tools parse messages and parameters with) reads an exponent
    without a point (``1e-05``) as a string: the YAML writing puts a point in it, the float unchanged."""
    import yaml

    rng = np.random.default_rng(5)
    finite = [v for v in TRICKY if np.isfinite(v)] + [1e-05, -2e-07, 1e20, 3e-300, 1.25e-05, 1e16, 0.0001]
    values = np.array(finite + list(rng.normal(size=40) * 10.0 ** rng.integers(-12, 20, size=40)))
    for text, v in zip(yaml_floats(values), values.tolist(), strict=True):
        read = yaml.safe_load(text)
        assert isinstance(read, float) and np.float64(read).tobytes() == np.float64(v).tobytes(), (text, v)
        assert text == yaml_float(v) and float(format_float(v)) == float(text)
    assert yaml_floats(np.tile(values, 3)) == [yaml_float(v) for v in np.tile(values, 3)]  # the distinct-value path
    assert yaml_float(1e-05) == "1.0e-05" and yaml_float(0.5) == "0.5" and yaml.safe_load("1e-05") == "1e-05"
