"""The record kernel: a tensor Bernstein correction applied in place to packed LAS records.

One test body runs against the numpy reference (clinterp.reference.tensor.
tensor_bernstein_records) and the OpenCL kernel (clinterp.tensor.tensor_bernstein_records_cl).
Oracle: the float path built the slow obvious way -- numpy decodes ``X * scale + offset``, the
already-tested float64 evaluator (scipy-checked) corrects, numpy rounds
``rint((y - offset) / scale)`` -- which both must match bit for bit, and the untouched bytes of
every record. The LAS pipeline's use of it (DistortionModel.correct_records) must give the same
file as the float path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import size
from test_las import make_las

import clinterp
from clinterp import io as cio
from clinterp.reference.tensor import (
    tensor_bernstein_correct,
    tensor_bernstein_evaluate,
    tensor_bernstein_records,
)
from clinterp.tensor import tensor_bernstein_records_cl

RNG = np.random.default_rng(31)
LO, HI = np.array([-300.0, -250.0, 0.0]), np.array([300.0, 250.0, 600.0])
IMPLS = {"numpy": tensor_bernstein_records, "opencl": tensor_bernstein_records_cl}


def _records(n: int, L: int, scale: float = 0.001) -> np.ndarray:
    buf = np.frombuffer(RNG.bytes(n * L), np.uint8).copy().reshape(n, L)
    lo_i = (LO - 40) / scale
    hi_i = (HI + 40) / scale  # some points outside the box
    ints = RNG.integers(lo_i, hi_i, (n, 3)).astype("<i4")
    buf[:, :12] = ints.view(np.uint8).reshape(n, 12)
    return buf


def _expected(c, buf, L, sc, off, osc, ooff, outside):
    ints = buf[:, :12].copy().view("<i4")
    x = ints * sc + off
    y = tensor_bernstein_evaluate(c, LO, HI, x, outside)
    return np.rint((y - ooff) / osc), x


@pytest.mark.kernel
@pytest.mark.parametrize("impl", list(IMPLS))
@pytest.mark.parametrize("degree", [1, 3, 5])
@pytest.mark.parametrize("L", [20, 30, 34, 67])
@pytest.mark.parametrize("outside", ["extrapolate", "clamp"])
def test_records_match_the_float_path(impl: str, degree: int, L: int, outside: str) -> None:
    n = size(4099, 203)  # not a multiple of the 8 lanes
    c = RNG.standard_normal((degree + 1,) * 3 + (3,)) * 5
    c += np.stack(np.meshgrid(*[np.linspace(a, b, degree + 1) for a, b in zip(LO, HI)],
                              indexing="ij"), axis=-1)  # near the identity
    sc, off = np.array([0.001, 0.001, 0.0005]), np.array([1.0, -2.0, 0.5])
    osc, ooff = sc, np.array([3.0, 0.0, -1.0])
    buf = _records(n, L, 0.001)
    before = buf.copy()
    want, x = _expected(c, buf, L, sc, off, osc, ooff, outside)
    flags, lo, hi = IMPLS[impl](c, LO, HI, buf, L, sc, off, osc, ooff, outside)
    assert flags.shape == (n,) and flags.dtype == np.uint8
    np.testing.assert_array_equal(lo, want.min(axis=0))
    np.testing.assert_array_equal(hi, want.max(axis=0))
    assert not (flags & 2).any()
    np.testing.assert_array_equal(buf[:, :12].copy().view("<i4"), want)
    assert (buf[:, 12:] == before[:, 12:]).all()
    inside = ((x >= LO) & (x <= HI)).all(axis=1)
    np.testing.assert_array_equal(flags & 1, (~inside).astype(np.uint8))


@pytest.mark.kernel
@pytest.mark.parametrize("impl", list(IMPLS))
@pytest.mark.parametrize("degree", [1, 4])
@pytest.mark.parametrize("rule", ["extrapolate", "clamp", "clamp-point"])
def test_displacement_records_match_the_float_path(impl: str, degree: int, rule: str) -> None:
    """Format-2 models: the kernel stores rint((x + D(x) - offset) / scale)."""
    n = size(3001, 203)
    c = RNG.standard_normal((degree + 1,) * 3 + (3,)) * 5
    sc, off = np.array([0.001, 0.001, 0.0005]), np.array([1.0, -2.0, 0.5])
    osc, ooff = sc, np.array([3.0, 0.0, -1.0])
    buf = _records(n, 34, 0.001)
    outside, point = rule.split("-")[0], rule.endswith("point")
    x = buf[:, :12].copy().view("<i4") * sc + off
    y = tensor_bernstein_correct(c, LO, HI, x, outside, point)
    want = np.rint((y - ooff) / osc)
    flags, lo, hi = IMPLS[impl](c, LO, HI, buf, 34, sc, off, osc, ooff, outside,
                                displacement=True, clamp_point=point)
    np.testing.assert_array_equal(buf[:, :12].copy().view("<i4"), want)
    np.testing.assert_array_equal(lo, want.min(axis=0))
    np.testing.assert_array_equal(hi, want.max(axis=0))
    inside = ((x >= LO) & (x <= HI)).all(axis=1)
    np.testing.assert_array_equal(flags & 1, (~inside).astype(np.uint8))
    if point:  # the clamped points really moved to the box, not held their displacement
        assert not np.array_equal(y, tensor_bernstein_correct(c, LO, HI, x, "clamp"))


@pytest.mark.kernel
@pytest.mark.parametrize("impl", list(IMPLS))
def test_overflow_keeps_the_record(impl: str) -> None:
    """Results beyond int32 (+-2147 km at scale 0.001) leave the record as it was."""
    n, L = 300, 28
    c = np.zeros((2, 2, 2, 3))
    c[..., 0] = 1e7  # x -> 1e7 (1 - u_x) + u_x metres: fits int32 only for u_x > ~0.79
    c[1, :, :, 0] = 1.0
    buf = _records(n, L)
    before = buf.copy()
    sc = np.full(3, 0.001)
    want, _ = _expected(c, buf, L, sc, np.zeros(3), sc, np.zeros(3), "clamp")
    flags, lo, hi = IMPLS[impl](c, LO, HI, buf, L, sc, np.zeros(3), sc, np.zeros(3), "clamp")
    bad = (flags & 2).astype(bool)
    np.testing.assert_array_equal(lo, want[~bad].min(axis=0))
    np.testing.assert_array_equal(hi, want[~bad].max(axis=0))
    np.testing.assert_array_equal(bad, np.abs(want[:, 0]) > 2**31 - 1)
    assert 0 < bad.sum() < n
    assert (buf[bad] == before[bad]).all()
    np.testing.assert_array_equal(buf[~bad, :12].copy().view("<i4"), want[~bad])


def test_records_validation() -> None:
    c = np.zeros((2, 2, 2, 3))
    buf = np.zeros((4, 20), np.uint8)
    sc = np.ones(3)
    with pytest.raises(ValueError, match=r"not a multiple of record_length 30"):
        tensor_bernstein_records(c, LO, HI, buf, 30, sc, sc, sc, sc)
    with pytest.raises(TypeError, match=r"writeable C-contiguous uint8 ndarray, got ndarray of "
                                        r"dtype int32"):
        tensor_bernstein_records(c, LO, HI, buf.view(np.int32), 20, sc, sc, sc, sc)
    with pytest.raises(ValueError, match=r"out_scales must be non-zero"):
        tensor_bernstein_records(c, LO, HI, buf, 20, sc, sc, np.zeros(3), sc)
    with pytest.raises(ValueError, match=r"record_length must be >= 12, got 8"):
        tensor_bernstein_records(c, LO, HI, buf, 8, sc, sc, sc, sc)
    with pytest.raises(ValueError, match=r"outside must be 'extrapolate' or 'clamp' here"):
        tensor_bernstein_records_cl(c, LO, HI, buf, 20, sc, sc, sc, sc, "nan")


class FloatPath:
    """The model without its record kernel: the pipeline falls back to the float path."""

    def __init__(self, model: clinterp.DistortionModel) -> None:
        self.m = model

    def correct(self, *a, **kw):
        return self.m.correct(*a, **kw)


@pytest.fixture(scope="module")
def model() -> clinterp.DistortionModel:
    truth = RNG.uniform([-150, -150, -150], [150, 150, 150], (900, 3))
    measured = truth * 1.002 + 0.3 * np.sin(truth / 40) + 0.2
    return clinterp.fit_distortion(measured, truth, degree=4)


@pytest.mark.kernel
@pytest.mark.parametrize(("ext_in", "ext_out"), [(".las", ".las"), (".laz", ".laz"),
                                                 (".las", ".laz"), (".laz", ".las")])
@pytest.mark.parametrize("outside", ["extrapolate", "clamp"])
def test_las_pipeline_record_kernel_equals_float_path(tmp_path: Path, model, ext_in: str,
                                                      ext_out: str, outside: str) -> None:
    src = make_las(tmp_path / f"in{ext_in}", "1.4", 7, n=size(60_001, 3001),
                   offsets=(0.0, 0.0, 0.0))
    fast, slow = tmp_path / f"fast{ext_out}", tmp_path / f"slow{ext_out}"
    a = cio.correct_file(model, src, fast, chunk=size(20_000, 1000), outside=outside)
    b = cio.correct_file(FloatPath(model), src, slow, chunk=size(20_000, 1000),
                         outside=outside)
    assert a.n_outside == b.n_outside > 0
    assert fast.read_bytes() == slow.read_bytes()


def test_las_record_kernel_errors(tmp_path: Path, model) -> None:
    src = make_las(tmp_path / "in.las", "1.2", 1, n=2000, offsets=(0.0, 0.0, 0.0))
    with pytest.raises(clinterp.OutsideDomainError, match=r"outside the model's box, the "
                                                          r"first at row \d+ \(outside='raise'\)"):
        cio.correct_file(model, src, tmp_path / "o.las", outside="raise", chunk=500)
    far = clinterp.DistortionModel("bernstein", 1, model.box,
                                   np.full((2, 2, 2, 3), 5e6))  # everything to 5000 km
    with pytest.raises(cio.CoordinateOverflowError, match=r"corrected x coordinates .* do not "
                                                          r"fit the file's int32"):
        cio.correct_file(far, src, tmp_path / "o.las", chunk=500)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.las"]


@pytest.mark.kernel
@pytest.mark.parametrize("chunk", [1, 100, 4096])
def test_record_kernel_chunks_do_not_change_results(chunk: int) -> None:
    """Per-item bound rows and in-place records across launch chunks (rounded to whole items)."""
    n, L = size(5000, 700), 26
    c = RNG.standard_normal((4, 4, 4, 3)) + 100.0
    sc = np.full(3, 0.01)
    a = _records(n, L, 0.01)
    b = a.copy()
    ra = tensor_bernstein_records_cl(c, LO, HI, a, L, sc, np.zeros(3), sc, np.zeros(3))
    rb = tensor_bernstein_records_cl(c, LO, HI, b, L, sc, np.zeros(3), sc, np.zeros(3),
                                     chunk=chunk)
    assert (a == b).all()
    for x, y in zip(ra, rb):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_las_record_kernel_new_offset(tmp_path: Path, model, ext: str) -> None:
    import laspy

    src = make_las(tmp_path / f"in{ext}", "1.4", 6, n=3000, offsets=(0.0, 0.0, 0.0))
    # a far translation of the fitted model: every point moves by 3000 km in x
    shifted = model.coefficients.copy()
    shifted[..., 0] += 3e6
    far = clinterp.DistortionModel("bernstein", model.degree, model.box, shifted)
    res = cio.correct_file(far, src, tmp_path / f"o{ext}", chunk=1000, new_offset=True)
    assert res.offsets_changed
    a, b = laspy.read(str(src)), laspy.read(str(tmp_path / f"o{ext}"))
    assert b.header.offsets[0] == 3e6 and b.header.offsets[1] == a.header.offsets[1]
    want = far.correct(np.stack([a.x, a.y, a.z], axis=1))
    got = np.stack([b.x, b.y, b.z], axis=1)
    assert np.abs(got - want).max() <= 0.0005 * (1 + 1e-6)
