"""Shared argument validation (clinterp._validate)."""

from __future__ import annotations

import numpy as np
import pytest

from clinterp._validate import as_real_array, check_finite, check_int, check_knots, result_dtype


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", [10, 5000])  # below and above the BLAS fast path
@pytest.mark.parametrize("layout", ["C", "strided"])
def test_check_finite_exact_on_every_path(dtype, n, layout):
    big = np.finfo(dtype).max / 2  # x.x overflows: the fallback must accept it
    step = 1 if layout == "C" else 2

    def fresh():
        return np.linspace(-1, 1, step * n).astype(dtype)[::step]

    check_finite(fresh(), "x")
    for good in (big, -big):
        y = fresh()
        y[n // 3] = good
        check_finite(y, "x")
    msg = rf"x must be finite: 2 of {n} values .* \({n // 3},\)"
    for bad in (np.nan, np.inf, -np.inf):
        y = fresh()
        y[n // 3] = bad
        y[n - 1] = bad
        with pytest.raises(ValueError, match=msg):
            check_finite(y, "x")


def test_result_dtype_follows_numpy():
    assert result_dtype(np.float32(1), np.zeros(2, np.float32)) == np.float32
    assert result_dtype(np.zeros(2, np.float32), np.zeros(2)) == np.float64
    assert result_dtype(np.zeros(2, np.int64)) == np.float64
    # small integers too (numpy alone would give float32 for int16 with float32)
    for small in (np.int8, np.int16, np.uint8, np.uint16, np.bool_):
        assert result_dtype(np.zeros(2, small)) == np.float64
        assert result_dtype(np.zeros(2, small), np.zeros(2, np.float32)) == np.float64
    assert result_dtype(np.zeros(2, np.float16)) == np.float32
    with pytest.raises(TypeError, match="expected real numbers, got an array of dtype complex128"):
        result_dtype(np.zeros(2, complex))


def test_as_real_array_messages():
    with pytest.raises(TypeError, match="x must hold real numbers, got dtype <U1"):
        as_real_array(["a"], "x")
    with pytest.raises(ValueError, match=r"x must have 2 dimension\(s\), got shape \(3,\)"):
        as_real_array([1, 2, 3], "x", ndim=2)
    with pytest.raises(ValueError, match=r"x must not be empty, got shape \(0,\)"):
        as_real_array([], "x", allow_empty=False)
    with pytest.raises(ValueError, match="x must be an array of real numbers"):
        as_real_array([[1, 2], [3]], "x")


def test_check_int_and_knots_messages():
    assert check_int(np.int16(3), "k", 0) == 3 and check_int(2.0, "k") == 2
    with pytest.raises(TypeError, match=r"k must be an integer, got True \(bool\)"):
        check_int(True, "k")
    with pytest.raises(ValueError, match=r"k must be in \[0, 5\], got 7"):
        check_int(7, "k", 0, 5)
    with pytest.raises(ValueError, match=r"non-decreasing: t\[2\]=0.5 > t\[3\]=0.2"):
        check_knots([0, 0, 0.5, 0.2, 1, 1], 1)
    with pytest.raises(ValueError, match="at least 2k\\+2 = 8 knots, got 6"):
        check_knots([0, 0, 0, 1, 1, 1], 3)
    with pytest.raises(ValueError, match="multiplicity above k\\+1=2"):
        check_knots([0, 0, 0.5, 0.5, 0.5, 1, 1], 1)
    with pytest.raises(ValueError, match="empty base interval"):
        check_knots([0, 1, 1, 1, 1, 2], 2)
