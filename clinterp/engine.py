"""The OpenCL engine: devices, program builds and the one shared launcher.

Nothing here touches OpenCL at import time. The default device is chosen on first use: the
``CLINTERP_DEVICE`` environment variable when set (an index into :func:`devices` or a substring of
"platform / device name"), else the first GPU, else the first CPU device (PoCL).

Environment settings (``CLINTERP_DEVICE``, ``CLINTERP_CHUNK``: :func:`default_chunk`,
``CLINTERP_POOL_BYTES``: :class:`OutputPool`, ``CLINTERP_VARIANT``, ``CLINTERP_LANES``,
``CLINTERP_TUNING``: :meth:`Runtime.layout`, ``CLINTERP_DEBUG``: build logs) are read when first
needed, not at import; a value outside the accepted forms raises an error that names the
variable and the value (NoOpenCLError for a device that does not exist, ValueError else).
:func:`check_environment` checks them all at once, before any work.

Kernel layouts. Every kernel family (:data:`FAMILIES`) runs in a layout chosen per device: the
points per work-item ("lanes", held in the lanes of explicit vector types) and the work-group
size. The default is the device's native vector width (``native_vector_width_float/double``:
AVX2 8/4, AVX-512 16/8, NEON 4/2, GPUs 1); a tuning file written by ``clinterp tune`` for the
device replaces it; ``CLINTERP_LANES`` forces one width for experiments. Every launch has an
explicit work-group size, bounded on CPU devices so that the private memory of one group fits
the worker thread's stack (:data:`PRIVATE_BUDGET`).

Compiler output never reaches the user: the build log and whatever the compiler writes to file
descriptor 2 during a build are kept in :attr:`Runtime.build_logs` (printed with
``CLINTERP_DEBUG=1``, shown by ``clinterp devices -v``, part of :class:`KernelBuildError`).

Every evaluator moves its data through :func:`launch`, which normalises arrays once, splits the
points into chunks that fit the device, avoids copies on CPU devices (``USE_HOST_PTR``) and
returns numpy arrays.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from . import _signals, _tuning
from ._env import (
    LANE_WIDTHS,
    VARIANTS,
    _env,
    _env_lanes,
    _parse_count,
    _parse_size,
    _variant_env,
    _variant_for,
    check_environment,
)
from ._validate import check_int
from .errors import DeviceCapabilityError, KernelBuildError, NoOpenCLError

__all__ = [
    "FAMILIES",
    "LANE_WIDTHS",
    "OUTSIDE_CODES",
    "PRIVATE_BUDGET",
    "VARIANTS",
    "DeviceInfo",
    "Family",
    "Layout",
    "Runtime",
    "check_environment",
    "default_chunk",
    "devices",
    "get_runtime",
    "group_size",
    "kernel_source",
    "launch",
    "output_pool",
]

#: integer codes of the ``outside=`` rules passed to kernels (see kernels/common.h)
OUTSIDE_CODES = {"extrapolate": 0, "clamp": 1, "nan": 2}

_INSTALL_HINT = (
    "clinterp needs an OpenCL platform. For a CPU implementation from PyPI, run "
    "`pip install 'clinterp[pocl]'` (it installs pocl-binary-distribution); for a GPU, install "
    "your vendor's OpenCL driver (ICD)."
)

#: default number of points per chunk (bounded further by the device's maximum allocation)
DEFAULT_CHUNK = 1 << 22


def _cl() -> Any:
    try:
        import pyopencl as cl
    except ImportError as exc:  # pragma: no cover - pyopencl is a hard dependency
        raise NoOpenCLError(f"pyopencl is not importable ({exc}). {_INSTALL_HINT}") from exc
    return cl


@dataclass(frozen=True)
class DeviceInfo:
    """Description of one OpenCL device.

    Attributes
    ----------
    index : int
        Position in :func:`devices` (usable as ``device=index`` or ``CLINTERP_DEVICE=index``).
    platform : str
        Platform name.
    name : str
        Device name.
    type : str
        ``"GPU"``, ``"CPU"``, ``"ACCELERATOR"`` or ``"OTHER"``.
    fp64 : bool
        Whether the device supports double precision.
    global_mem_bytes : int
        Global memory size.
    max_alloc_bytes : int
        Largest single buffer the device allows.
    compute_units : int
        Number of compute units.
    version : str
        OpenCL version string of the device.
    driver : str
        Driver version.
    native_float, native_double : int
        The device's native vector widths (``CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT/DOUBLE``):
        the default points per work-item of the vector kernels (0: no fp64).
    """

    index: int
    platform: str
    name: str
    type: str
    fp64: bool
    global_mem_bytes: int
    max_alloc_bytes: int
    compute_units: int
    version: str
    driver: str
    native_float: int = 1
    native_double: int = 1

    def __str__(self) -> str:
        gib = self.global_mem_bytes / 2**30
        return (
            f"[{self.index}] {self.platform} / {self.name} ({self.type}, "
            f"{self.compute_units} CU, {gib:.1f} GiB, fp64={'yes' if self.fp64 else 'no'}, "
            f"native vector width float {self.native_float} double {self.native_double})"
        )


def _type_name(cl: Any, t: int) -> str:
    if t & cl.device_type.GPU:
        return "GPU"
    if t & cl.device_type.CPU:
        return "CPU"
    if t & cl.device_type.ACCELERATOR:
        return "ACCELERATOR"
    return "OTHER"


def _all_devices() -> list[Any]:
    cl = _cl()
    try:
        platforms = cl.get_platforms()
    except cl.Error as exc:
        raise NoOpenCLError(f"no OpenCL platform found ({exc}). {_INSTALL_HINT}") from None
    out = []
    for p in platforms:
        try:
            out.extend(p.get_devices())
        except cl.Error:  # a platform with no devices
            continue
    if not out:
        raise NoOpenCLError(f"OpenCL platforms exist but expose no device. {_INSTALL_HINT}")
    return out


def _has_fp64(dev: Any) -> bool:
    try:
        return bool(dev.double_fp_config) or "cl_khr_fp64" in dev.extensions
    except Exception:  # pragma: no cover - very old drivers
        return "cl_khr_fp64" in dev.extensions


def _info(index: int, dev: Any) -> DeviceInfo:
    cl = _cl()
    return DeviceInfo(
        index=index,
        platform=dev.platform.name.strip(),
        name=dev.name.strip(),
        type=_type_name(cl, dev.type),
        fp64=_has_fp64(dev),
        global_mem_bytes=int(dev.global_mem_size),
        max_alloc_bytes=int(dev.max_mem_alloc_size),
        compute_units=int(dev.max_compute_units),
        version=dev.version.strip(),
        driver=dev.driver_version.strip(),
        native_float=_native_width(dev, "float"),
        native_double=_native_width(dev, "double") if _has_fp64(dev) else 0,
    )


def _native_width(dev: Any, kind: str) -> int:
    """The device's native vector width of ``kind`` rounded down to a width the kernels
    compile for (1 when it reports none)."""
    try:
        w = int(getattr(dev, f"native_vector_width_{kind}"))
    except Exception:  # pragma: no cover - drivers without the query
        w = 1
    return max((v for v in LANE_WIDTHS if v <= max(w, 1)), default=1)


def devices() -> list[DeviceInfo]:
    """List the OpenCL devices of every platform.

    Returns
    -------
    list of DeviceInfo
        One entry per device, in platform order.

    Raises
    ------
    NoOpenCLError
        When no OpenCL platform is installed (with instructions to get one).
    """
    return [_info(i, d) for i, d in enumerate(_all_devices())]


def _select(spec: int | str) -> Any:
    devs = _all_devices()
    if isinstance(spec, int) or (isinstance(spec, str) and spec.strip().isdigit()):
        i = int(spec)
        if not 0 <= i < len(devs):
            raise NoOpenCLError(
                f"device index {i} out of range: {len(devs)} device(s) available: "
                + "; ".join(str(_info(j, d)) for j, d in enumerate(devs))
            )
        return devs[i]
    needle = spec.strip().lower()
    for d in devs:
        if needle in f"{d.platform.name} / {d.name}".lower():
            return d
    raise NoOpenCLError(
        f"no OpenCL device matches {spec!r}; available: "
        + "; ".join(str(_info(j, d)) for j, d in enumerate(devs))
    )


def _default_device() -> Any:
    raw = os.environ.get("CLINTERP_DEVICE", "")
    env = raw.strip()
    if env:
        try:
            return _select(env)
        except NoOpenCLError as exc:
            raise NoOpenCLError(f"CLINTERP_DEVICE={raw!r} names no device: {exc}") from None
    cl = _cl()
    devs = _all_devices()
    for want in (cl.device_type.GPU, cl.device_type.CPU):
        for d in devs:
            if d.type & want:
                return d
    return devs[0]


#: bytes of private memory one work-group may hold on a CPU device: PoCL runs a work-group as a
#: loop over its work-items on one worker thread and keeps the private arrays of all of them
#: on that thread's stack when they do not fit in registers (AVX2 spills what AVX-512 kept in
#: registers). Measured on PoCL 3.0, Zen 3: degree-15 Bezier, 3-D, 16 float32 lanes (~3.5 kB
#: per work-item) ran with 1024 work-items per group (3.5 MB) and crashed with 3125 (11 MB).
PRIVATE_BUDGET = 1 << 20


@dataclass(frozen=True)
class Family:
    """A kernel family whose layout the runtime chooses.

    Attributes
    ----------
    lanes : bool
        Whether its kernels take several points per work-item in vector lanes.
    local_size : int
        Work-group size (work-items) of the CPU layout when nothing else is known. PoCL
        compiles one work-group function per local size, so it is fixed per program.
    doc : str
        What the family computes (``clinterp devices`` and ``clinterp tune`` show it).
    """

    lanes: bool
    local_size: int
    doc: str
    #: fewest points per work-item of the default layout (the native width when larger): the
    #: B-spline kernel gathers knots and coefficients point by point, and more independent
    #: points per work-item hide the gathers' latency (AVX2, float64, 1e7 points: 4 lanes
    #: 57, 8 lanes 64 M points/s)
    min_lanes: int = 1


#: every kernel family, by the name used in tuning files and ``clinterp devices``
FAMILIES: dict[str, Family] = {
    "bezier": Family(True, 16, "Bezier curves, de Casteljau (bezier_eval)"),
    # stores lane by lane, and the division and Leibniz rule per work-item amortise over more
    # points (AVX2, 2e6 points, degree 3 / 9: float32 8 lanes 344 / 82, 16 lanes 468 / 82;
    # float64 4 lanes 131 / 27, 16 lanes 182 / 59 M points/s)
    "bezier_rational": Family(True, 16, "rational Bezier curves (bezier_rational)", 16),
    "bpoly": Family(False, 64, "piecewise Bezier, BPoly layout (bpoly_eval)"),
    "bspline": Family(True, 64, "B-splines and NURBS curves, de Boor (bspline_eval)", 8),
    "design_rows": Family(True, 64, "B-spline design matrix rows (design_rows)"),
    "tensor_bernstein": Family(True, 16, "tensor Bernstein, distortion fields (tensor_bernstein)"),
    "tensor_records": Family(True, 16, "LAS/LAZ records corrected in place (float64)"),
    "tensor_bspline": Family(False, 16, "tensor-product B-splines (tensor_bspline)"),
    "grid": Family(False, 64, "N-linear grid interpolation (grid_eval)"),
    "grid_nearest": Family(False, 64, "nearest-node grid lookup (grid_nearest)"),
    "barycentric": Family(False, 64, "barycentric coordinates and interpolation"),
}


@dataclass(frozen=True)
class Layout:
    """How a kernel family runs on a device.

    Attributes
    ----------
    lanes : int
        Points per work-item (one of :data:`LANE_WIDTHS`).
    local_size : int
        Work-items per work-group (before the private-memory bound of :func:`launch`).
    origin : str
        Where it came from: ``"native"`` (the device's native vector width), ``"tuned"`` (the
        tuning file), ``"CLINTERP_LANES"``, ``"scalar"`` (one point per work-item: the GPU
        layout, or ``CLINTERP_VARIANT=scalar``) or ``"fixed"`` (a family without lanes).
    """

    lanes: int
    local_size: int
    origin: str




class Runtime:
    """A device with its context, in-order profiling queue and program cache.

    One :class:`Runtime` exists per device (see :func:`get_runtime`); programs are built once per
    (source, dtype, compile-time constants) and reused.

    Attributes
    ----------
    build_logs : dict of str to str
        Compiler output of every build of this runtime that produced any (the build log and
        what the compiler wrote to file descriptor 2), keyed by ``"<file> <options>"``.
    """

    def __init__(self, device: Any, context: Any = None, queue: Any = None) -> None:
        cl = _cl()
        self.device = device
        self.context = context if context is not None else cl.Context([device])
        _signals.reassert()  # PoCL's LLVM took the signal handlers over (SIGQUIT, SIGXFSZ, ...)
        if queue is None:
            queue = cl.CommandQueue(
                self.context, device, properties=cl.command_queue_properties.PROFILING_ENABLE
            )
        self.queue = queue
        self.is_cpu = bool(device.type & cl.device_type.CPU)
        #: wrap host arrays in USE_HOST_PTR buffers instead of copying (CPU devices)
        self.zero_copy = self.is_cpu
        #: kernel layout: "lanes" (several points per work-item in vector lanes: CPUs, whose
        #: compilers map them to SIMD registers) or "scalar" (one point per work-item, larger
        #: work-groups: GPUs). ``CLINTERP_VARIANT`` = lanes | scalar overrides the device type.
        self.variant = _variant_for(self.is_cpu)
        #: the variant was chosen by CLINTERP_VARIANT or :meth:`with_variant`, not the device
        #: type: tuning files do not apply, and "scalar" is one point per work-item
        self.forced_variant = _variant_env() not in ("", "auto")
        self.fp64 = _has_fp64(device)
        self.max_alloc = int(device.max_mem_alloc_size)
        self.max_work_group = int(device.max_work_group_size)
        self.native_lanes = {np.dtype(np.float32): _native_width(device, "float"),
                             np.dtype(np.float64): _native_width(device, "double")}
        self.build_logs: dict[str, str] = {}
        self._tuned: dict | bool | None = False  # False: not read yet
        self._variants: dict[str, Runtime] = {}
        self._pins: dict[tuple[str, str], Layout] = {}
        self._programs: dict[tuple, Any] = {}
        self._lock = threading.Lock()
        # kernel objects hold their arguments, so each thread gets its own
        self._kernels = threading.local()

    # ---------------------------------------------------------------------------- layouts
    def tuning_key(self) -> _tuning.TuningKey:
        """The key of this device's tuning file (device, driver, clinterp version)."""
        from . import __version__

        return _tuning.TuningKey(
            platform=self.device.platform.name.strip(), device=self.device.name.strip(),
            driver=self.device.driver_version.strip(), device_version=self.device.version.strip(),
            clinterp=__version__,
        )

    def tuned(self) -> dict | None:
        """The entries of this device's tuning file (read once), or None: no file,
        ``CLINTERP_TUNING=0``, a forced variant, or a file that was ignored with a warning."""
        if self._tuned is False:
            tuned = None
            if _tuning.enabled() and not self.forced_variant:
                families = {k: f.lanes for k, f in FAMILIES.items()}
                tuned = _tuning.load(self.tuning_key(), families, self.max_work_group)
            self._tuned = tuned
        return self._tuned  # type: ignore[return-value]

    def layout(self, family: str, dtype: Any, streaming: bool = False) -> Layout:
        """The layout of kernel family ``family`` (a key of :data:`FAMILIES`) in ``dtype``.

        Lanes: 1 on the "scalar" variant when it is forced (``CLINTERP_VARIANT=scalar``,
        :meth:`with_variant`) and for families without lanes; else ``CLINTERP_LANES`` when
        set; else the tuning file's choice; else 1 on the "scalar" variant (GPUs) and the
        device's native vector width of ``dtype`` on "lanes" (CPUs). Work-group size: the
        tuning file's (when its lanes are used), else the family's CPU default on "lanes" and
        64 on "scalar", never above the device's limit.

        The native default is at least the family's ``min_lanes``, and with ``streaming=True``
        (a launch that does little arithmetic per byte moved, e.g. a low-degree Bezier curve) at
        least one 64-byte cache line of ``dtype`` per vector: the stores then fill whole lines
        (AVX2, 3-D Bezier, 1e7 points: degree <= 7 gains 4-8 % at 16 float32 / 8 float64
        lanes, degree 9 loses 5-10 % and degree 15 loses 40 %).
        """
        fam = FAMILIES.get(family)
        if fam is None:
            raise ValueError(f"unknown kernel family {family!r}; known: {sorted(FAMILIES)}")
        dt = np.dtype(dtype)
        pinned = self._pins.get((family, dt.name))
        if pinned is not None:
            return pinned
        scalar = self.variant == "scalar"
        default_local = min(64 if scalar else fam.local_size, self.max_work_group)
        dname = dt.name
        tuned = (self.tuned() or {}).get(family, {}).get(dname)
        if not fam.lanes or (scalar and self.forced_variant):
            if tuned is not None and fam.lanes is False:
                return Layout(1, min(tuned["local_size"], self.max_work_group), "tuned")
            return Layout(1, default_local, "scalar" if scalar else "fixed")
        env = _env_lanes()
        if env is not None:
            return Layout(env, default_local, "CLINTERP_LANES")
        if tuned is not None:
            return Layout(tuned["lanes"], min(tuned["local_size"], self.max_work_group), "tuned")
        if scalar:
            return Layout(1, default_local, "scalar")
        lanes = max(self.native_lanes.get(dt, 1), fam.min_lanes)
        if streaming:
            lanes = max(lanes, 64 // dt.itemsize)
        return Layout(min(lanes, LANE_WIDTHS[-1]), default_local, "native")

    def lanes(self, dtype: Any) -> int:
        """Points per work-item of a vector kernel in ``dtype`` without family rules or tuning:
        1 on the "scalar" variant (unless ``CLINTERP_LANES`` is set on the device's own
        variant), else ``CLINTERP_LANES`` or the device's native width. Launchers use
        :meth:`layout`."""
        env = _env_lanes()
        if self.variant == "scalar" and (self.forced_variant or env is None):
            return 1
        return env if env is not None else self.native_lanes.get(np.dtype(dtype), 1)

    def local_size(self, lanes_default: int) -> int:
        """Work-group size of a launch with no family: ``lanes_default`` on "lanes", 64
        work-items (two warps / one wavefront) on "scalar", bounded by the device's limit.
        Launchers use :meth:`layout`."""
        if self.variant == "scalar":
            return max(1, min(64, self.max_work_group))
        return max(1, min(lanes_default, self.max_work_group))

    def with_layout(self, family: str, dtype: Any, lanes: int, local_size: int) -> Runtime:
        """A runtime on the same device, context, queue and program cache whose
        :meth:`layout` of ``family`` in ``dtype`` is the one given (``clinterp tune`` times
        the candidates this way)."""
        fam = FAMILIES.get(family)
        if fam is None:
            raise ValueError(f"unknown kernel family {family!r}; known: {sorted(FAMILIES)}")
        if lanes not in LANE_WIDTHS or (lanes != 1 and not fam.lanes):
            raise ValueError(f"lanes must be one of {LANE_WIDTHS} (1 for {family}), got {lanes}")
        local = check_int(local_size, "local_size", 1)
        if local > self.max_work_group:
            raise ValueError(f"local_size {local} exceeds the device's limit "
                             f"{self.max_work_group}")
        other = Runtime(self.device, self.context, self.queue)
        other.variant, other.forced_variant = self.variant, self.forced_variant
        other._tuned = self._tuned
        other._programs, other._lock, other.build_logs = self._programs, self._lock, self.build_logs
        other._pins = {**self._pins, (family, np.dtype(dtype).name): Layout(lanes, local, "pinned")}
        return other

    def with_variant(self, variant: str) -> Runtime:
        """A runtime on the same device, context and queue with the other kernel layout (tests,
        :mod:`clinterp.selfcheck`: the GPU layout runs on a CPU too)."""
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if variant == self.variant and self.forced_variant:
            return self
        with self._lock:
            other = self._variants.get(variant)
            if other is None:
                other = Runtime(self.device, self.context, self.queue)
                other.variant = variant
                other.forced_variant = True
                self._variants[variant] = other
        return other

    def kernel(self, program: Any, name: str) -> Any:
        """The kernel ``name`` of ``program``, created once per thread (pyopencl generates an
        argument-setting invoker for every new kernel object, ~60 us)."""
        cache = getattr(self._kernels, "d", None)
        if cache is None:
            cache = self._kernels.d = {}
        key = (program.int_ptr, name)
        hit = cache.get(key)
        if hit is None or hit[0] is not program:  # the entry keeps its program alive
            hit = cache[key] = (program, _cl().Kernel(program, name))
        return hit[1]

    @property
    def name(self) -> str:
        return f"{self.device.platform.name.strip()} / {self.device.name.strip()}"

    def __repr__(self) -> str:
        return f"Runtime({self.name!r})"

    def check_dtype(self, dtype: np.dtype) -> None:
        """Raise :class:`DeviceCapabilityError` if the device cannot compute in ``dtype``."""
        if np.dtype(dtype) == np.float64 and not self.fp64:
            raise DeviceCapabilityError(
                f"float64 requested but device {self.name!r} has no fp64 support "
                "(cl_khr_fp64); pass float32 data or choose another device",
                device=self.name,
                capability="cl_khr_fp64",
            )
        if np.dtype(dtype) not in (np.float32, np.float64):
            raise TypeError(f"kernels compute in float32 or float64, not {np.dtype(dtype)}")

    def program(
        self, source: str, dtype: np.dtype, defines: Mapping[str, int] | None = None
    ) -> Any:
        """Build (once) and return the program of ``kernels/<source>.cl``.

        Parameters
        ----------
        source : str
            Base name of the kernel file, e.g. ``"bspline"``.
        dtype : dtype
            float32 or float64; selects ``real_t``.
        defines : mapping of str to int
            Compile-time integer constants (validated here before they reach the compiler).
        """
        dtype = np.dtype(dtype)
        self.check_dtype(dtype)
        defs = {}
        for key, val in sorted((defines or {}).items()):
            if not key.isidentifier():
                raise ValueError(f"invalid compile-time constant name {key!r}")
            defs[key] = check_int(val, key)
        cache_key = (source, dtype.str, tuple(defs.items()))
        with self._lock:
            prog = self._programs.get(cache_key)
            if prog is not None:
                return prog
            options = [f"-DREAL_IS_DOUBLE={int(dtype == np.float64)}"]
            options += [f"-D{k}={v}" for k, v in defs.items()]
            text = kernel_source(source)
            cl = _cl()
            label = f"{source}.cl {' '.join(options)}"
            with _quiet_build() as captured:
                try:
                    prog = cl.Program(self.context, text).build(options=options)
                    error = None
                except cl.RuntimeError as exc:
                    prog, error = None, exc
            log = captured[0] if captured else ""
            if prog is not None:
                try:
                    blog = prog.get_build_info(self.device, cl.program_build_info.LOG)
                except cl.Error:  # pragma: no cover - drivers without a log
                    blog = ""
                log = "\n".join(p for p in (str(blog).strip(), log.strip()) if p)
            if log:
                self.build_logs[label] = log
                if _env("CLINTERP_DEBUG"):
                    print(f"clinterp: build log of {label}:\n{log}", file=sys.stderr)
            if error is not None:
                detail = str(error)
                if log and log not in detail:
                    detail = f"{detail}\n{log}"
                raise KernelBuildError(f"{source}.cl", options, detail, error) from error
            self._programs[cache_key] = prog
            return prog


#: one build at a time redirects file descriptor 2 (the compiler writes there)
_FD2_LOCK = threading.Lock()


@contextlib.contextmanager
def _quiet_build() -> Iterator[list[str]]:
    """Keep the compiler's output away from the user during a build.

    pyopencl's ``CompilerWarning`` is suppressed, and file descriptor 2 (where PoCL's clang
    prints "N warnings generated.") is sent to a temporary file; the list yielded receives that
    text when the block ends. Other threads' writes to stderr during the build land there too;
    builds are short and rare (each program is built once per runtime).
    """
    cl = _cl()
    captured: list[str] = []
    with _FD2_LOCK, warnings.catch_warnings():
        warnings.simplefilter("ignore", getattr(cl, "CompilerWarning", UserWarning))
        try:
            sys.stderr.flush()
        except (AttributeError, OSError, ValueError):
            pass
        try:
            saved = os.dup(2)
        except OSError:  # no file descriptor 2: nothing to protect
            yield captured
            return
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                captured.append(tmp.read(1 << 20).decode("utf-8", "replace"))


def _kernel_dirs() -> list[Path]:
    here = Path(__file__).resolve().parent
    # installed wheel: clinterp/kernels; editable checkout: <repo>/kernels
    return [here / "kernels", here.parent / "kernels"]


def kernel_dir() -> Path:
    """The directory holding the kernel sources (wheel install or editable checkout)."""
    for d in _kernel_dirs():
        if (d / "common.h").is_file():
            return d
    raise FileNotFoundError(
        "clinterp's kernel sources were not found in " + ", ".join(map(str, _kernel_dirs()))
    )


@cache
def kernel_source(source: str) -> str:
    """Text of ``kernels/<source>.cl`` with ``common.h`` prepended."""
    d = kernel_dir()
    path = d / f"{source}.cl"
    if not path.is_file():
        raise FileNotFoundError(f"no kernel file {path}")
    common = (d / "common.h").read_text()
    return f"{common}\n#line 1 \"{source}.cl\"\n{path.read_text()}"


_RUNTIMES: dict[int, Runtime] = {}
_RT_LOCK = threading.Lock()


def get_runtime(device: Any = None) -> Runtime:
    """Resolve ``device=`` into a :class:`Runtime`.

    Parameters
    ----------
    device : None, int, str, pyopencl.Device, pyopencl.CommandQueue or Runtime
        ``None`` selects the default device; an int indexes :func:`devices`; a string matches a
        substring of "platform / device name"; a queue is used as given (its context too).
    """
    cl = _cl()
    if isinstance(device, Runtime):
        return device
    if isinstance(device, cl.CommandQueue):
        key = id(device)
        with _RT_LOCK:
            rt = _RUNTIMES.get(key)
            if rt is None or rt.queue is not device:
                rt = Runtime(device.device, device.context, device)
                _RUNTIMES[key] = rt
            return rt
    if device is None:
        dev = _default_device()
    elif isinstance(device, cl.Device):
        dev = device
    elif isinstance(device, (int, np.integer, str)) and not isinstance(device, bool):
        dev = _select(int(device) if not isinstance(device, str) else device)
    else:
        raise TypeError(
            "device must be None, an index, a name substring, a pyopencl Device or CommandQueue, "
            f"got {type(device).__name__}"
        )
    key = dev.int_ptr
    with _RT_LOCK:
        rt = _RUNTIMES.get(key)
        if rt is None:
            rt = Runtime(dev)
            _RUNTIMES[key] = rt
        return rt




def default_chunk(rt: Runtime, bytes_per_point: int) -> int:
    """Points per chunk, bounded by the device's largest allocation.

    ``CLINTERP_CHUNK`` when set (a positive whole number: ``4096``, ``1_000_000`` or ``1e6``;
    anything else raises ValueError naming the variable and the value; values above
    ``2**31 - 1`` act as ``2**31 - 1``); else, on zero-copy (CPU) devices, as many points as
    the largest allocation holds (a chunk there bounds no transfer buffer, and each extra
    launch ends with the cores waiting for its last work-groups: degree-5 Bezier, 1e7 points,
    float32: kernel time ~27 -> ~24 ms); else :data:`DEFAULT_CHUNK`.
    """
    env = _env("CLINTERP_CHUNK")
    if env is not None:
        chunk = min(_parse_count("CLINTERP_CHUNK", env), 2**31 - 1)
    elif rt.zero_copy:
        chunk = 2**31 - 1
    else:
        chunk = DEFAULT_CHUNK
    if bytes_per_point > 0:
        chunk = min(chunk, max(1, rt.max_alloc // bytes_per_point))
    return chunk


class OutputPool:
    """Reuses the memory of large result arrays once nobody references them any more.

    A fresh multi-megabyte numpy array costs the operating system a page fault and a zeroed page
    per 4 KiB (or 2 MiB huge page) on first touch, inside the kernel: for ten million 3-D float32
    results that is about 18 ms, as long as a fast kernel takes for the whole evaluation. Like the
    caching allocators of CuPy and PyTorch, the pool keeps the blocks of earlier results and hands
    one out again when the same size is asked for and no array still refers to it (CPython's
    reference count of the block: every view of it keeps it alive, so a block still visible to
    the caller is never reused).

    The pool holds at most ``limit`` bytes of blocks, those still in use by the caller's arrays
    and the free ones together (:attr:`held_bytes`): a request that would exceed it, after the
    oldest free blocks are dropped, is allocated directly and never pooled, and so is any array
    below ``min_bytes``. :meth:`release` drops the free blocks.

    Parameters
    ----------
    limit : int, optional
        Bytes the pool may hold; 0 disables it. Default: ``CLINTERP_POOL_BYTES``, read on first
        use, else 1 GiB. The variable takes a whole number of bytes (``10000000``, ``1e9``) or
        one with a unit (``64kB``, ``512MiB``, ``1.5GiB``; k, M, G, T are powers of 1000, KiB,
        MiB, GiB, TiB of 1024; case-insensitive); anything else raises ValueError naming the
        variable and the value.
    min_bytes : int
        Smaller arrays are plain ``np.empty``.
    """

    def __init__(self, limit: int | None = None, min_bytes: int = 1 << 22) -> None:
        self._limit = None if limit is None else check_int(limit, "limit", 0)
        self.min_bytes = min_bytes
        self._lock = threading.Lock()
        # the reference count of a block that only the pool holds, measured through the same
        # code path as every later test (so it does not depend on the interpreter's details)
        self._blocks: list[np.ndarray] = [np.empty(1, np.uint8)]
        self._baseline = self._refs(0)
        self._blocks = []

    @property
    def limit(self) -> int:
        """Bytes the pool may hold (``CLINTERP_POOL_BYTES`` unless given; 0: off)."""
        if self._limit is None:
            env = _env("CLINTERP_POOL_BYTES")
            self._limit = 1 << 30 if env is None else _parse_size("CLINTERP_POOL_BYTES", env)
        return self._limit

    @limit.setter
    def limit(self, value: int) -> None:
        with self._lock:
            self._limit = check_int(value, "limit", 0)
            self._trim(self._limit)

    def _refs(self, i: int) -> int:
        return sys.getrefcount(self._blocks[i])

    def _is_free(self, i: int) -> bool:
        return self._refs(i) <= self._baseline

    def empty(self, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        """An uninitialised C-contiguous array, from a free block when one fits exactly."""
        dtype = np.dtype(dtype)
        nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        limit = self.limit
        if nbytes < self.min_bytes or nbytes > limit:
            return np.empty(shape, dtype)
        with self._lock:
            for i in range(len(self._blocks)):
                if self._blocks[i].nbytes == nbytes and self._is_free(i):
                    self._blocks.append(self._blocks.pop(i))  # most recently used last
                    return self._blocks[-1].view(dtype).reshape(shape)
            self._trim(limit - nbytes)
            if self._held() + nbytes > limit:  # the blocks in use leave no room: not pooled
                return np.empty(shape, dtype)
            self._blocks.append(np.empty(nbytes, np.uint8))
            return self._blocks[-1].view(dtype).reshape(shape)

    def _held(self) -> int:
        return sum(b.nbytes for b in self._blocks)

    def _trim(self, keep: int) -> None:
        """Drop the oldest free blocks until all blocks hold at most ``keep`` bytes (or no free
        block is left)."""
        total = self._held()
        drop = set()
        for i in range(len(self._blocks)):  # oldest first
            if total <= max(keep, 0):
                break
            if self._is_free(i):
                total -= self._blocks[i].nbytes
                drop.add(i)
        if drop:
            self._blocks = [b for i, b in enumerate(self._blocks) if i not in drop]

    def release(self) -> None:
        """Forget every block (the memory of those no array refers to is returned)."""
        with self._lock:
            self._blocks = []

    @property
    def pooled_bytes(self) -> int:
        """Bytes held in blocks that no array refers to."""
        with self._lock:
            return sum(
                self._blocks[i].nbytes for i in range(len(self._blocks)) if self._is_free(i)
            )

    @property
    def held_bytes(self) -> int:
        """Bytes of every block the pool holds, in use or free (at most :attr:`limit`)."""
        with self._lock:
            return self._held()


#: the pool of :func:`launch`'s outputs
output_pool = OutputPool()


def _rows(a: np.ndarray, per_item: bool, start: int, stop: int, ppi: int) -> np.ndarray:
    """The rows of ``a`` that points ``[start, stop)`` own (one per item for item outputs)."""
    if per_item:
        return a[start // ppi : -(-stop // ppi)]
    return a[start:stop]


def launch(
    rt: Runtime,
    program: Any,
    kernel_name: str,
    *,
    n: int,
    inputs: Sequence[np.ndarray] = (),
    outputs: Sequence[tuple[Any, ...]] = (),
    consts: Sequence[np.ndarray] = (),
    inouts: Sequence[np.ndarray] = (),
    scalars: Sequence[Any] = (),
    chunk: int | None = None,
    points_per_item: int = 1,
    local_size: int | None = None,
    private_bytes: int = 0,
    stats: dict | None = None,
) -> list[np.ndarray]:
    """Run ``kernel_name`` over ``n`` points and return its per-point outputs.

    The kernel is called once per chunk as
    ``kernel(int n_chunk, inputs..., inouts..., outputs..., consts..., scalars...)``.

    Parameters
    ----------
    rt : Runtime
        Device, context and queue.
    program : pyopencl.Program
        From :meth:`Runtime.program`.
    kernel_name : str
        Kernel function name.
    n : int
        Number of points.
    inputs : sequence of ndarray
        Per-point arrays of shape ``(n, ...)``; made C-contiguous once, then sliced per chunk.
    outputs : sequence of (shape, dtype) or (shape, dtype, "item")
        Trailing shape and dtype of each per-point output; allocated as ``(n, *shape)``. With
        ``"item"``, one row per work-item instead: ``(ceil(n / points_per_item), *shape)``
        (chunks then start at multiples of ``points_per_item``).
    consts : sequence of ndarray
        Read-only tables shared by all points (uploaded once per call).
    inouts : sequence of ndarray
        Per-point C-contiguous arrays of shape ``(n, ...)`` that the kernel reads and updates in
        place (the caller's memory itself on zero-copy devices, copied back elsewhere).
    scalars : sequence of numpy scalars
        Appended after the buffers (use explicit numpy types: ``np.int32``, ``np.float32``...).
    chunk : int, optional
        Points per chunk; default :func:`default_chunk`. Results do not depend on it.
    points_per_item : int
        Points handled by one work-item (the kernel's ``PPI``).
    local_size : int, optional
        Work-group size; default: :meth:`Runtime.local_size` of 16. Never left to the
        implementation (PoCL then chose groups as large as the whole launch, whose private
        arrays overflowed the worker thread's stack), and on CPU devices bounded so that
        ``local_size * private_bytes <= PRIVATE_BUDGET``.
    private_bytes : int
        An upper bound of the private memory of one work-item (its arrays, as if none were
        kept in registers); 0: small.
    stats : dict, optional
        Filled with ``kernel_s`` (device time of the kernels, from profiling events),
        ``chunks``, ``chunk`` and ``local_size`` (the work-group size used).

    Returns
    -------
    list of ndarray
        The outputs, shapes ``(n, *shape)``.
    """
    cl = _cl()
    n = check_int(n, "n", 0)
    ppi = check_int(points_per_item, "points_per_item", 1)
    ins = []
    for i, a in enumerate(inputs):
        a = np.ascontiguousarray(a)
        if a.shape[:1] != (n,):
            raise ValueError(f"launch input {i} has shape {a.shape}, expected ({n}, ...)")
        ins.append(a)
    ios = []
    for i, a in enumerate(inouts):
        if not (isinstance(a, np.ndarray) and a.flags.c_contiguous and a.flags.writeable):
            raise ValueError(f"launch inout {i} must be a writeable C-contiguous ndarray")
        if a.shape[:1] != (n,):
            raise ValueError(f"launch inout {i} has shape {a.shape}, expected ({n}, ...)")
        ios.append(a)
    per_item = [len(o) > 2 and o[2] == "item" for o in outputs]
    rows = -(-n // ppi)
    outs = [output_pool.empty(((rows if it else n), *tuple(o[0])), o[1])
            for o, it in zip(outputs, per_item)]
    if stats is not None:
        stats.update(kernel_s=0.0, chunks=0, chunk=0)
    if n == 0:
        return outs
    bytes_pp = (sum(a[:1].nbytes for a in ins) + sum(a[:1].nbytes for a in ios)
                + sum(o[:1].nbytes for o, it in zip(outs, per_item) if not it))
    if chunk is None:
        chunk = default_chunk(rt, bytes_pp)
    chunk = min(check_int(chunk, "chunk", 1), 2**31 - 1)
    if any(per_item):  # item rows must not straddle chunks
        chunk = max(ppi, chunk - chunk % ppi)
    local = group_size(rt, local_size, private_bytes)
    ctx, queue = rt.context, rt.queue
    mf = cl.mem_flags
    const_bufs = []
    for c in consts:
        c = np.ascontiguousarray(c)
        if c.nbytes == 0:
            c = np.zeros(1, dtype=c.dtype)
        const_bufs.append(cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=c))
    kernel = rt.kernel(program, kernel_name)
    events = []
    dev_in: list[Any] = []
    dev_io: list[Any] = []
    dev_out: list[Any] = []
    zero_copy = rt.zero_copy
    if not zero_copy:
        size = min(chunk, n)
        dev_in = [cl.Buffer(ctx, mf.READ_ONLY, max(1, a[:size].nbytes)) for a in ins]
        dev_io = [cl.Buffer(ctx, mf.READ_WRITE, max(1, a[:size].nbytes)) for a in ios]
        dev_out = [cl.Buffer(ctx, mf.WRITE_ONLY, max(1, _rows(o, it, 0, size, ppi).nbytes))
                   for o, it in zip(outs, per_item)]
    n_chunks = 0
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        m = stop - start
        if zero_copy:
            # zero-copy: buffers over the host arrays' own memory
            bin_ = [
                cl.Buffer(ctx, mf.READ_ONLY | mf.USE_HOST_PTR, hostbuf=a[start:stop]) for a in ins
            ]
            bio = [
                cl.Buffer(ctx, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=a[start:stop])
                for a in ios
            ]
            bout = [
                cl.Buffer(ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR,
                          hostbuf=_rows(o, it, start, stop, ppi))
                for o, it in zip(outs, per_item)
            ]
        else:
            for a, b in zip([*ins, *ios], [*dev_in, *dev_io]):
                cl.enqueue_copy(queue, b, a[start:stop], is_blocking=False)
            bin_, bio, bout = dev_in, dev_io, dev_out
        items = -(-m // ppi)
        gsize = -(-items // local) * local
        kernel.set_args(np.int32(m), *bin_, *bio, *bout, *const_bufs, *scalars)
        ev = cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), (local,))
        events.append(ev)
        if zero_copy:
            for o, it, b in zip([*ios, *outs], [False] * len(ios) + per_item, [*bio, *bout]):
                # map/unmap makes the kernel's writes visible on the host (a no-op copy on PoCL)
                part = _rows(o, it, start, stop, ppi)
                mapped, _ = cl.enqueue_map_buffer(
                    queue, b, cl.map_flags.READ, 0, part.shape, o.dtype
                )
                mapped.base.release(queue)
        else:
            for o, it, b in zip([*ios, *outs], [False] * len(ios) + per_item,
                                [*dev_io, *dev_out]):
                cl.enqueue_copy(queue, _rows(o, it, start, stop, ppi), b, is_blocking=False)
        n_chunks += 1
    queue.finish()
    if stats is not None:
        try:
            ks = sum((e.profile.end - e.profile.start) * 1e-9 for e in events)
        except cl.Error:  # queue without profiling
            ks = float("nan")
        stats.update(kernel_s=ks, chunks=n_chunks, chunk=chunk, local_size=local)
    return outs


def group_size(rt: Runtime, local_size: int | None, private_bytes: int = 0) -> int:
    """The work-group size :func:`launch` uses: ``local_size`` (default
    :meth:`Runtime.local_size` of 16), at most the device's limit, and on CPU devices at most
    ``PRIVATE_BUDGET // private_bytes`` work-items (at least 1)."""
    local = rt.local_size(16) if local_size is None else check_int(local_size, "local_size", 1)
    local = min(local, max(1, rt.max_work_group))
    pb = check_int(private_bytes, "private_bytes", 0)
    if rt.is_cpu and pb > 0:
        local = min(local, max(1, PRIVATE_BUDGET // pb))
    return local
