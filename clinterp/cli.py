"""The ``clinterp`` command: fit a distortion model, correct point-cloud files, demo, benchmarks.

::

    clinterp fit MEASURED TRUTH -o MODEL [--degree 5|auto] [--basis bernstein|bspline]
                 [--margin M] [--folds 5] [--weights FILE] [--robust huber|tukey] [--progress]
                 [--plot FILE.png]
    clinterp correct -m MODEL INPUT [OUTPUT] [--chunk N] [--device D] [--outside MODE]
                 [--in-place] [--new-offset] [--keep-normals] [--serial]
    clinterp correct -m MODEL INPUT... -O DIR [-j N | --scheduler tcp://HOST:8786|local:N] [...]
    clinterp devices [-v] [--device D]
    clinterp tune [--device D] [--families F1,F2] [--dtypes float32,float64] [--dry-run]
    clinterp selfcheck [--device D] [--points N] [--variant lanes|scalar|both]
    clinterp demo [--points 10000000] [--degree 5] [--device D]
    clinterp bench [ARGS ...]

Exit status 0 on success; on a user error (bad file, bad argument, missing optional package,
no OpenCL device) one line ``clinterp <command>: error: ...`` on stderr and status 1 (argparse
usage errors: 2; interrupted by SIGINT: 130, terminated by SIGTERM, SIGHUP or SIGQUIT: 128 + the
signal number (143, 129, 131), in every case with no output or temporary file left; only
SIGKILL can leave a hidden ``.NAME.XXXX.partEXT`` beside the output). ``CLINTERP_DEBUG=1`` shows
the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from . import __version__, _signals
from ._signals import Terminated
from .errors import ClinterpError

__all__ = ["build_parser", "cross_validate", "main", "plot_fit", "synthetic_warp"]

#: cross-validated RMS above this multiple of the training RMS is reported as over-fitting
OVERFIT_RATIO = 1.5


class UserError(Exception):
    """A problem with the user's input, reported as one line without a traceback."""


# ---------------------------------------------------------------------------------- helpers


def _positive_int(text: str) -> int:
    try:
        v = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _degree_arg(text: str) -> int | str:
    """``--degree``: a positive integer, or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return _positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected a positive integer or 'auto', got {text!r}") from None


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


#: library parameter spellings in error messages -> the command's options
_CLI_SPELLING: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"\bin_place=True\b"), "--in-place"),
    (re.compile(r"\bnew_offset=True\b"), "--new-offset"),
    (re.compile(r"\bnormals=False\b"), "--keep-normals"),
    (re.compile(r"\boutside=['\"](\w+)['\"]"), r"--outside \1"),
    (re.compile(r"\bchunk=(\d+)"), r"--chunk \1"),
)


def cli_spelling(message: str) -> str:
    """``message`` with the library's parameter names (``in_place=True``, ``outside='nan'``)
    written as this command's options (``--in-place``, ``--outside nan``).

    Parameters
    ----------
    message : str
        An error message of the library.

    Returns
    -------
    str
    """
    for pattern, flag in _CLI_SPELLING:
        message = pattern.sub(flag, message)
    return message


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    first = text.splitlines()[0].strip()
    if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in first:
        first += f": {exc.filename}"
    return first


def _refuse_overwriting_inputs(outputs: Sequence[tuple[str, Any]],
                               inputs: Sequence[tuple[str, Any]]) -> None:
    """A clear error, before any work, if an output names (or links to) one of the inputs.

    ``outputs`` and ``inputs`` are ``(what, path)`` pairs; ``what`` is how the command line
    names the argument. Identity is the file's (device, inode): hard and symbolic links count.
    """
    ids: dict[tuple[int, int], str] = {}
    for what, path in inputs:
        if path is None:
            continue
        try:
            st = os.stat(path)
        except OSError:
            continue
        ids.setdefault((st.st_dev, st.st_ino), f"{what} {str(path)!r}")
    seen: dict[tuple[Any, ...], str] = {}
    for what, path in outputs:
        if path is None:
            continue
        try:
            st = os.stat(path)
        except OSError:  # not there yet: it cannot be an input (two new outputs: see below)
            key = None
        else:
            key = (st.st_dev, st.st_ino)
        if key is not None and key in ids:
            raise UserError(f"{what} {str(path)!r} is the {ids[key]}: writing it would destroy "
                            "an input; choose another name")
        name: tuple[Any, ...] = (key,) if key is not None else (None, os.path.abspath(path))
        if name in seen:
            raise UserError(f"{what} {str(path)!r} and {seen[name]} are the same file")
        seen[name] = f"{what} {str(path)!r}"


def _n_coefficients(basis: str, degree: int) -> int:
    if basis == "bernstein":
        return (degree + 1) ** 3
    from .distortion import DEFAULT_N_KNOTS

    return (DEFAULT_N_KNOTS + degree + 1) ** 3


def _require_matplotlib() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UserError(
            "--plot needs matplotlib, which is not installed; install it with "
            "`pip install 'clinterp[plot]'`"
        ) from None
    return plt


def _fmt(v: float) -> str:
    return f"{v:.4g}"


# ------------------------------------------------------------------------ cross-validation


def cross_validate(
    measured: np.ndarray,
    truth: np.ndarray,
    degree: int,
    *,
    basis: str = "bernstein",
    box: tuple[np.ndarray, np.ndarray],
    folds: int = 5,
    seed: int = 0,
) -> float:
    """k-fold cross-validated RMS of the 3-D residual length of a distortion fit.

    Each fold is fitted on the other samples with the same ``box`` (so the held-out points are
    scaled exactly as by the full model) and evaluated on its own samples.

    Parameters
    ----------
    measured, truth : ndarray, shape (n, 3)
        Samples.
    degree : int
        Degree per axis.
    basis : {"bernstein", "bspline"}
        Tensor basis.
    box : (ndarray, ndarray)
        The full model's box.
    folds : int
        Number of folds (>= 2).
    seed : int
        Seed of the fold assignment.

    Returns
    -------
    float
        ``sqrt(mean |truth - corrected|**2)`` over all held-out samples.
    """
    from .distortion import fit_distortion

    n = len(measured)
    if folds < 2 or folds > n:
        raise ValueError(f"folds must be in [2, {n}], got {folds}")
    perm = np.random.default_rng(seed).permutation(n)
    sq = 0.0
    for test in np.array_split(perm, folds):
        train = np.setdiff1d(perm, test, assume_unique=True)
        m = fit_distortion(measured[train], truth[train], degree, basis=basis, box=box)
        pred = m.correct(measured[test], backend="numpy")
        sq += float(((truth[test] - pred) ** 2).sum())
    return math.sqrt(sq / n)


# ---------------------------------------------------------------------------------- plot


def plot_fit(
    path: str | os.PathLike,
    measured: np.ndarray,
    truth: np.ndarray,
    corrected: np.ndarray,
    *,
    title: str = "",
) -> None:
    """Write a PNG: residual-length histograms before/after, and error against position.

    Parameters
    ----------
    path : str or os.PathLike
        Output image (any format matplotlib writes; PNG intended).
    measured, truth, corrected : ndarray, shape (n, 3)
        The samples and the model's correction of ``measured``.
    title : str
        Figure title.
    """
    plt = _require_matplotlib()
    before = truth - measured
    after = truth - corrected
    lb = np.linalg.norm(before, axis=1)
    la = np.linalg.norm(after, axis=1)
    fig = plt.figure(figsize=(13, 10), dpi=100, layout="constrained")
    grid = fig.add_gridspec(3, 3, height_ratios=[1.1, 1, 1])
    ax = fig.add_subplot(grid[0, :])
    lo = max(min(lb.min(), la.min()), 1e-12 * max(lb.max(), 1e-300))
    hi = max(lb.max(), la.max())
    bins = np.geomspace(lo, hi * 1.0001, 60) if hi > lo else 30
    ax.hist(lb, bins=bins, alpha=0.6, color="tab:orange",
            label=f"before: RMS {_fmt(np.sqrt((lb**2).mean()))}, max {_fmt(lb.max())}")
    ax.hist(la, bins=bins, alpha=0.6, color="tab:blue",
            label=f"after: RMS {_fmt(np.sqrt((la**2).mean()))}, max {_fmt(la.max())}")
    if hi > lo:
        ax.set_xscale("log")
    ax.set_xlabel("residual length |truth − point| (data units, log scale)")
    ax.set_ylabel("samples")
    ax.set_title("residual magnitude before and after correction")
    ax.legend(loc="upper left")
    for a, name in enumerate("xyz"):
        for row, (res, label, color) in enumerate(
            ((before, "before", "tab:orange"), (after, "after", "tab:blue")), start=1
        ):
            axp = fig.add_subplot(grid[row, a])
            axp.scatter(measured[:, a], res[:, a], s=4, alpha=0.5, color=color, linewidths=0)
            axp.axhline(0.0, color="0.3", lw=0.8)
            axp.set_xlabel(f"measured {name}")
            axp.set_ylabel(f"{label}: truth {name} − {'measured' if row == 1 else 'corrected'}"
                           f" {name}")
            rms = float(np.sqrt((res[:, a] ** 2).mean()))
            axp.set_title(f"{name} error {label} correction (RMS {_fmt(rms)})", fontsize=10)
            axp.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.savefig(path)
    plt.close(fig)


# ---------------------------------------------------------------------------------- fit


def _fit_progress(args: argparse.Namespace) -> bool:
    """A progress bar with ``--progress``, or when stderr is a terminal and tqdm is there."""
    if args.progress:
        return True
    return sys.stderr.isatty() and importlib.util.find_spec("tqdm") is not None


def _cmd_fit(args: argparse.Namespace) -> int:
    from .errors import FitError
    from .io import fit_files, read_points
    from .io._base import check_readable, check_writable, file_format

    out = check_writable(args.output, "-o MODEL")
    if args.plot:
        _require_matplotlib()
        check_writable(args.plot, "--plot")
    _refuse_overwriting_inputs(
        [("-o MODEL", args.output), ("--plot", args.plot)],
        [("MEASURED input", args.measured), ("TRUTH input", args.truth),
         ("--weights input", args.weights)])
    if args.folds == 1:
        raise UserError("--folds must be >= 2 (or 0 to skip cross-validation), got 1")
    for path, name in ((args.measured, "MEASURED"), (args.truth, "TRUTH")):
        file_format(path, name)
        check_readable(path, name)
    if args.weights is not None:
        check_readable(args.weights, "--weights")
    auto = args.degree == "auto"
    options = dict(weights=args.weights, basis=args.basis, margin=args.margin,
                   robust=args.robust, progress=_fit_progress(args))
    t0 = time.perf_counter()
    try:
        model = fit_files(args.measured, args.truth, args.degree, folds=args.folds, **options)
    except FitError as exc:
        if auto or exc.n_samples >= exc.n_coefficients:
            raise
        raise UserError(
            f"too few samples for degree {args.degree} ({args.basis}): {exc.n_samples} "
            f"samples, but the model has {exc.n_coefficients} coefficients per axis; give at "
            f"least {exc.n_coefficients} (several times more, well spread) or lower --degree"
        ) from None
    t_fit = time.perf_counter() - t0
    st = model.stats
    assert st is not None
    n, ncoef = st.n_samples, st.n_coefficients
    degree = model.degree[0]
    if auto:
        _report_selection(model, args, t_fit)
    else:
        print(f"fit: {n} samples, {args.basis} degree {degree}, "
              f"{ncoef} coefficients per axis ({3 * ncoef} in all), fitted in {t_fit:.2f} s")
    _report_fit(model, args)
    if st.folds:
        per_fold = n - math.ceil(n / st.folds)
        if st.cv_rms is None and per_fold < ncoef:
            print(f"cross-validation skipped: {st.folds}-fold training sets have about "
                  f"{per_fold} samples, fewer than the {ncoef} coefficients")
        elif st.cv_rms is None:
            print(f"cross-validation skipped: the training samples of a {st.folds}-fold split "
                  "do not determine the model")
        else:
            cv = st.cv_rms
            ratio = cv / st.rms_after_total if st.rms_after_total > 0 else math.inf
            print(f"{st.folds}-fold cross-validated RMS: {_fmt(cv)} "
                  f"({ratio:.2f} x the training RMS)")
            if ratio > OVERFIT_RATIO and not auto:
                _overfit_advice(args, options, n, cv, ratio)
    model.save(out)
    print(f"wrote {out}")
    if args.plot:  # the plot needs every sample in memory
        measured = read_points(args.measured, dtype=np.float64, name="MEASURED")
        truth = read_points(args.truth, dtype=np.float64, name="TRUTH")
        corrected = cast(np.ndarray, model.correct(measured, backend="numpy"))
        plot_fit(args.plot, measured, truth, corrected,
                 title=f"{Path(args.measured).name}: {args.basis} degree {degree}, "
                 f"{n} samples")
        print(f"wrote {args.plot}")
    return 0


def _report_fit(model: Any, args: argparse.Namespace) -> None:
    """Design matrix, box, weights, robust line and the residual table, from ``model.stats``."""
    st = model.stats
    lo, hi = model.box
    print(f"design matrix: rank {st.rank} of {st.n_coefficients}, "
          f"condition number {st.condition:.3g}")
    print(f"box: lo [{', '.join(_fmt(v) for v in lo)}]  hi [{', '.join(_fmt(v) for v in hi)}]")
    if st.weighted:
        print(f"weights: {args.weights} (the residuals below are unweighted)")
    if st.robust is not None:
        what = ("down-weighted (beyond 2.5 sigma)" if st.robust == "huber"
                else "rejected (beyond 7 sigma)")
        print(f"robust ({st.robust}): {st.n_downweighted} of {st.n_samples} samples {what}, "
              f"scale sigma {_fmt(st.robust_scale)}, {st.robust_iterations} "
              f"reweighted refit{'' if st.robust_iterations == 1 else 's'}")
    print(f"{'residual |truth - point|':<26}{'RMS':>11}{'max':>11}"
          f"{'RMS x':>11}{'RMS y':>11}{'RMS z':>11}")
    rows = (("before (measured)", st.rms_before_total, st.max_before_total, st.rms_before),
            ("after (corrected)", st.rms_after_total, st.max_after_total, st.rms_after))
    for label, r, m, a in rows:
        print(f"  {label:<24}{_fmt(r):>11}{_fmt(m):>11}"
              + "".join(f"{_fmt(v):>11}" for v in a))


def _report_selection(model: Any, args: argparse.Namespace, t_fit: float) -> None:
    """``--degree auto``: every degree's scores, and which one was kept and why."""
    from .distortion import AUTO_TOLERANCE

    st = model.stats
    rows = model.selection or ()
    degrees = [r.degree for r in rows]
    print(f"fit: {st.n_samples} samples, {args.basis}, degree auto: degrees "
          f"{min(degrees)}..{max(degrees)} by {st.folds}-fold cross-validation, fitted in "
          f"{t_fit:.2f} s")

    def num(v: float | None, spec: str = "") -> str:
        return "-" if v is None else (format(v, spec) if spec else _fmt(v))

    print(f"{'degree':>8}{'coefficients':>14}{'train RMS':>12}{'CV RMS':>12}{'condition':>12}"
          "  note")
    for r in rows:
        mark = "  <- chosen" if r.degree == model.degree[0] else ""
        print(f"{r.degree:>8}{r.n_coefficients:>14}{num(r.train_rms):>12}{num(r.cv_rms):>12}"
              f"{num(r.condition, '.3g'):>12}  {r.note}{mark}".rstrip())
    cv = {r.degree: float(r.cv_rms) for r in rows if r.cv_rms is not None}
    best = min(cv, key=lambda d: cv[d])
    chosen = next(r for r in rows if r.degree == model.degree[0])
    pct = round((AUTO_TOLERANCE - 1) * 100)
    head = f"chosen: degree {chosen.degree} ({chosen.n_coefficients} coefficients per axis): "
    if chosen.degree == best:
        print(head + f"the best CV RMS ({_fmt(cv[best])}); no smaller degree comes within "
              f"{pct} % of it")
    else:
        print(head + f"the smallest degree whose CV RMS ({_fmt(cv[chosen.degree])}) is within "
              f"{pct} % of the best ({_fmt(cv[best])}, degree {best})")


def _overfit_advice(args: argparse.Namespace, options: dict[str, Any], n: int, cv: float,
                    ratio: float) -> None:
    """Warn about over-fitting, with the CV RMS of up to three lower degrees (fitted again,
    streamed, with the same options and folds)."""
    from .errors import FitError
    from .io import fit_files

    lines = [f"warning: the {args.folds}-fold cross-validated RMS is {ratio:.1f} x the training "
             f"RMS: degree {args.degree} over-fits these {n} samples"]
    tried = []
    for d in range(args.degree - 1, max(0, args.degree - 4), -1):
        need = _n_coefficients(args.basis, d)
        if n - math.ceil(n / args.folds) < need:
            continue
        try:
            m = fit_files(args.measured, args.truth, d, folds=args.folds,
                          **{**options, "progress": False})
        except FitError:  # the lower-degree model is not determined either
            continue
        if m.stats is not None and m.stats.cv_rms is not None:
            tried.append((m.stats.cv_rms, d))
    better = sorted(t for t in tried if t[0] < cv)
    table = ", ".join(f"degree {d}: {_fmt(c)}" for c, d in sorted(tried, key=lambda t: -t[1]))
    if better:
        best_cv, best_d = better[0]
        lines.append(f"warning: by {args.folds}-fold CV, --degree {best_d} does better "
                     f"(CV RMS {_fmt(best_cv)} vs {_fmt(cv)}; {table})")
    else:
        lines.append("warning: no lower degree does better by CV"
                     + (f" ({table})" if table else "")
                     + "; more well-spread samples would make the fit more reliable")
    for line in lines:
        print(line, file=sys.stderr)


# ------------------------------------------------------------------------------ correct


def _resolve_device(spec: str | None) -> Any:
    if spec is None:
        return None
    from .engine import get_runtime

    get_runtime(spec)  # fails early with the list of devices
    return spec


def _cmd_correct(args: argparse.Namespace) -> int:
    from .distortion import load_model
    from .io import check_output, correct_file, open_cloud

    files = list(args.files)
    many = args.output_dir is not None or len(files) > 2 or (args.in_place and len(files) > 1)
    if not many:
        src = files[0]
        output = files[1] if len(files) == 2 else None
        if output is None:
            if not args.in_place:
                raise UserError("OUTPUT is required (or pass --in-place to replace INPUT, or "
                                "-O DIR for a folder)")
            output = src
        check_output(output, "output")  # e.g. .copc.laz: refused before the model loads
        _refuse_overwriting_inputs([("OUTPUT", output)], [("-m MODEL", args.model)])
    else:
        out_dir = args.output_dir
        _refuse_overwriting_inputs(
            [("output", Path(out_dir) / Path(f).name if out_dir is not None else f)
             for f in files], [("-m MODEL", args.model)])
    if args.scheduler is not None:
        if not many:
            raise UserError("--scheduler runs the many-files mode: give the output folder "
                            "with -O DIR")
        if args.jobs is not None:
            raise UserError("-j is for local worker processes; with --scheduler, the cluster's "
                            "workers run the files (local:N starts N)")
    # with --scheduler the workers resolve --device: no OpenCL in this process
    device = args.device if args.scheduler is not None else _resolve_device(args.device)
    model = load_model(args.model)
    options = dict(chunk=args.chunk, outside=args.outside, device=device,
                   in_place=args.in_place, new_offset=args.new_offset,
                   pipeline=not args.serial, normals=not args.keep_normals)
    if many:
        return _correct_many(args, model, files, options)
    with open_cloud(src, name="input") as reader:
        dtype = reader.dtype
        has_normals = reader.normals_dtype is not None
    # build the kernel before the clock starts, so the throughput is the steady state
    centre = (model.box[0] + model.box[1]) / 2
    model.correct(centre[None, :].astype(dtype), device=device)
    if has_normals and not args.keep_normals:
        model.correct_normals(centre[None, :].astype(dtype), np.ones((1, 3), dtype),
                              device=device)
    res = correct_file(model, src, output, **options)
    n = res.n_points
    pct = 100.0 * res.n_outside / n if n else 0.0
    print(f"corrected {n:,} points: {src} -> {output}")
    print(f"outside the model's box: {res.n_outside:,} ({pct:.2f} %), outside={args.outside}")
    if res.n_normals:
        print(f"normals (nx ny nz) transformed by J^-T: {res.n_normals:,}")
    elif has_normals and args.keep_normals:
        print("normals (nx ny nz) copied unchanged (--keep-normals)")
    if res.offsets_changed:
        print("the corrected coordinates did not fit the input's offset: the output has a new "
              "one (--new-offset)")
    corr = n / res.correct_seconds if res.correct_seconds > 0 else math.nan
    mb = (res.bytes_in + res.bytes_out) / 2 / 1e6
    print(f"time {res.seconds:.2f} s in {res.chunks} chunk(s): {res.points_per_second / 1e6:.3g} "
          f"Mpoints/s end to end ({mb / res.seconds if res.seconds else math.nan:.0f} MB/s: "
          f"reading, correcting, writing), correction alone {corr / 1e6:.3g} Mpoints/s")
    return 0


def _correct_many(args: argparse.Namespace, model: Any, files: list[str],
                  options: dict[str, Any]) -> int:
    from .io import correct_files

    if args.output_dir is None and not args.in_place:
        raise UserError(f"{len(files)} files given: name the output folder with -O DIR (or "
                        "pass --in-place)")
    t0 = time.perf_counter()

    def summary(o: Any) -> None:
        if o.ok:
            r = o.result
            print(f"ok      {o.input} -> {o.output}: {r.n_points:,} points, "
                  f"{r.n_outside:,} outside, "
                  + (f"{r.n_normals:,} normals, " if r.n_normals else "")
                  + f"{r.seconds:.2f} s "
                  f"({r.points_per_second / 1e6:.3g} Mpoints/s)", flush=True)
        else:
            print(f"FAILED  {o.input}: {cli_spelling(o.error or '')}", flush=True)

    if args.scheduler is not None:
        from .dask import correct_files as correct_on_cluster

        outs = correct_on_cluster(model, files, args.output_dir, args.scheduler,
                                  outputs=None if args.output_dir else files, on_done=summary,
                                  **options)
    else:
        outs = correct_files(model, files, args.output_dir, outputs=None if args.output_dir
                             else files, jobs=args.jobs, on_done=summary, **options)
    failed = [o for o in outs if not o.ok]
    n = sum(o.result.n_points for o in outs if o.result is not None)
    dt = time.perf_counter() - t0
    print(f"{len(outs) - len(failed)} of {len(outs)} files corrected, {n:,} points in "
          f"{dt:.2f} s ({n / dt / 1e6 if dt else math.nan:.3g} Mpoints/s)")
    if failed:
        names = ", ".join(str(o.input) for o in failed)
        raise UserError(f"{len(failed)} of {len(outs)} files failed: {names}")
    return 0


# ------------------------------------------------------------------------------ devices


def _cmd_devices(args: argparse.Namespace) -> int:
    from .engine import FAMILIES, devices, get_runtime

    for d in devices():
        print(d)
    rt = get_runtime(_resolve_device(args.device) if args.device is not None else None)
    print(f"default: {get_runtime(None).name}"
          + (f" (CLINTERP_DEVICE={os.environ['CLINTERP_DEVICE']})"
             if os.environ.get("CLINTERP_DEVICE") else ""))
    tuned = rt.tuned()
    print(f"\nkernel layouts on {rt.name} (points per work-item x work-items per group; "
          f"variant {rt.variant}; tuning file: "
          f"{'used' if tuned else 'none'}):")
    dts = [np.dtype(np.float32)] + ([np.dtype(np.float64)] if rt.fp64 else [])
    print(f"  {'family':17s} " + "".join(f"{dt.name:29s}" for dt in dts) + "computes")
    for fam, info in FAMILIES.items():
        cells = []
        for dt in dts:
            lay = rt.layout(fam, dt)
            cell = f"{lay.lanes:2d} x {lay.local_size:3d} ({lay.origin})"
            cells.append(f"{cell:29s}")
        print(f"  {fam:17s} " + "".join(cells) + info.doc)
    if args.verbose:
        from .tune import build_families

        build_families(rt)
        print("\nbuild logs (compiler output of the default builds; CLINTERP_DEBUG=1 prints "
              "them as they happen):")
        if not rt.build_logs:
            print("  (the compiler printed nothing)")
        for label, log in rt.build_logs.items():
            print(f"-- {label}")
            print("\n".join("   " + line for line in log.splitlines()))
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from .engine import get_runtime
    from .tune import format_table, tune

    rt = get_runtime(_resolve_device(args.device) if args.device is not None else None)
    families = args.families.split(",") if args.families else None
    dtypes = args.dtypes.split(",")
    for d in dtypes:
        if d not in ("float32", "float64"):
            raise UserError(f"--dtypes takes float32 and/or float64, got {d!r}")
    print(f"tuning {rt.name}: {args.points or 'default'} points per call, median of "
          f"{args.repeat} calls per layout", file=sys.stderr)
    rows, path = tune(rt, families=families, dtypes=dtypes, points=args.points,
                      repeat=args.repeat, save=not args.dry_run,
                      progress=lambda line: print(line, file=sys.stderr, flush=True))
    print(format_table(rows, rt.name, path))
    return 0


def _cmd_selfcheck(args: argparse.Namespace) -> int:
    from .engine import VARIANTS, get_runtime
    from .selfcheck import format_rows, selfcheck

    rt = get_runtime(_resolve_device(args.device) if args.device is not None else None)
    variants = VARIANTS if args.variant == "both" else (args.variant,)
    rows = selfcheck(rt, points=args.points, variants=variants)
    print(format_rows(rows, rt.name))
    return 0 if all(r.ok for r in rows) else 1


# --------------------------------------------------------------------------------- demo

#: tracking volume of the synthetic EM tracker (mm): field generator at the origin
DEMO_BOX = (np.array([-250.0, -250.0, 50.0]), np.array([250.0, 250.0, 550.0]))


def synthetic_warp(p: np.ndarray) -> np.ndarray:
    """A smooth EM-tracker-like distortion of true positions ``p`` (mm) into measured ones.

    Position error grows with distance from the field generator (a radial scale error of up to
    about 1 %), a slow swirl about the z axis, and a few-mm bulge towards a metal object near
    one corner of the volume.

    Parameters
    ----------
    p : ndarray, shape (n, 3)
        True positions in millimetres.

    Returns
    -------
    ndarray, shape (n, 3)
        Distorted (measured) positions, without noise.
    """
    p = np.asarray(p, dtype=np.float64)
    r = np.sqrt(np.einsum("ij,ij->i", p, p))[:, None]
    radial = p * (0.004 + 0.006 * (r / 600.0) ** 2)
    ang = 0.004 * (p[:, 2:3] - 50.0) / 500.0
    swirl = np.concatenate([-p[:, 1:2] * ang, p[:, 0:1] * ang, np.zeros_like(ang)], axis=1)
    metal = np.array([200.0, -200.0, 450.0])
    d = p - metal
    bump = 3.0 * np.exp(-np.einsum("ij,ij->i", d, d) / (2 * 180.0**2))[:, None]
    pull = -bump * d / 180.0
    return p + radial + swirl + pull


def _cmd_demo(args: argparse.Namespace) -> int:
    from .distortion import fit_distortion
    from .engine import get_runtime

    rt = get_runtime(args.device)  # the default device unless --device
    dtype = np.dtype(args.dtype)
    rng = np.random.default_rng(args.seed)
    lo, hi = DEMO_BOX
    ncoef = _n_coefficients("bernstein", args.degree)
    if args.samples < ncoef:
        raise UserError(f"--samples {args.samples} is fewer than the {ncoef} coefficients of "
                        f"degree {args.degree}")
    print(f"synthetic EM tracker: volume {lo.tolist()} .. {hi.tolist()} mm, noise "
          f"{args.noise} mm per axis")
    # calibration: a jittered grid of samples, measured with noise
    truth = rng.uniform(lo, hi, (args.samples, 3))
    measured = synthetic_warp(truth) + rng.normal(0.0, args.noise, truth.shape)
    t0 = time.perf_counter()
    model = fit_distortion(measured, truth, args.degree, margin=0.02)
    t_fit = time.perf_counter() - t0
    st = model.stats
    cond = f", condition {st.condition:.3g}" if st is not None else ""
    print(f"fit: {args.samples} samples, Bernstein degree {args.degree} ({ncoef} coefficients "
          f"per axis){cond}, {t_fit:.2f} s")
    n, block = args.points, min(args.points, 1 << 21)
    sq_b = sq_a = 0.0
    max_b = max_a = 0.0
    n_out = 0
    t_corr = 0.0
    model.correct(measured[:8].astype(dtype), device=rt)  # build the kernel outside the clock
    for start in range(0, n, block):
        m = min(block, n - start)
        p = rng.uniform(lo, hi, (m, 3))
        q = (synthetic_warp(p) + rng.normal(0.0, args.noise, (m, 3))).astype(dtype)
        t1 = time.perf_counter()
        c, k = model.correct(q, return_outside=True, device=rt)
        t_corr += time.perf_counter() - t1
        n_out += k
        eb = np.einsum("ij,ij->i", q - p, q - p)
        ea = np.einsum("ij,ij->i", c - p, c - p)
        sq_b += float(eb.sum())
        sq_a += float(ea.sum())
        max_b = max(max_b, float(eb.max()))
        max_a = max(max_a, float(ea.max()))
    rate = n / t_corr if t_corr > 0 else math.nan
    noise_rms = args.noise * math.sqrt(3)
    print(f"corrected {n:,} {dtype.name} points on {rt.name} in {t_corr:.2f} s: "
          f"{rate / 1e6:.3g} Mpoints/s ({rate:.4g} points/s); {n_out:,} outside the box")
    print(f"{'error |point - truth| (mm)':<28}{'RMS':>10}{'max':>10}")
    print(f"  {'before (measured)':<26}{math.sqrt(sq_b / n):>10.4f}{math.sqrt(max_b):>10.4f}")
    print(f"  {'after (corrected)':<26}{math.sqrt(sq_a / n):>10.4f}{math.sqrt(max_a):>10.4f}")
    print(f"  {'noise floor':<26}{noise_rms:>10.4f}")
    return 0


# -------------------------------------------------------------------------------- bench


def _bench_path() -> Path:
    """Where the checkout keeps the benchmark suite (``<repo>/bench/run.py``)."""
    return Path(__file__).resolve().parent.parent / "bench" / "run.py"


def _load_bench() -> Any:
    """``main`` of the benchmark suite: ``clinterp.bench.run`` (wheel) or ``bench/run.py``."""
    try:
        return importlib.import_module("clinterp.bench.run").main
    except ModuleNotFoundError as exc:
        if exc.name not in ("clinterp.bench", "clinterp.bench.run"):
            raise
    path = _bench_path()
    if not path.is_file():
        raise UserError(
            "the benchmark suite is not available in this installation (neither the module "
            f"clinterp.bench.run nor {path} exists)"
        )
    root = str(path.parent.parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    mod = importlib.import_module(f"{path.parent.name}.run")  # a package: run.py imports .cases
    if Path(mod.__file__ or "").resolve() != path or not callable(getattr(mod, "main", None)):
        raise UserError(f"{path} could not be imported as the benchmark suite with main(argv)")
    return mod.main


def _cmd_bench(argv: list[str]) -> int:
    rc = _load_bench()(argv)
    return int(rc) if isinstance(rc, (int, np.integer)) else 0


# ------------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``clinterp`` command (one subparser per subcommand)."""
    parser = argparse.ArgumentParser(
        prog="clinterp",
        description="OpenCL batch interpolation and 3-D distortion correction of point clouds.",
        epilog="Point-cloud formats (by extension): .npy .csv .txt .xyz .ply .las .laz. "
        "Run `clinterp COMMAND --help` for each command.",
    )
    parser.add_argument("--version", action="version", version=f"clinterp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "fit", help="fit a distortion correction from measured and true points",
        description="Fit a tensor-product correction mapping MEASURED points to TRUTH, print a "
        "fit report (residuals before/after, condition number, k-fold cross-validated RMS with "
        "an over-fitting warning) and save the model. The files are streamed in chunks (every "
        "pass of the fit re-reads them), so they may be larger than memory.",
    )
    p.add_argument("measured", metavar="MEASURED", help="points as the sensor reported them")
    p.add_argument("truth", metavar="TRUTH", help="the same points' true positions, same order")
    p.add_argument("-o", "--output", metavar="MODEL", required=True,
                   help="model file to write (.npz)")
    p.add_argument("--degree", type=_degree_arg, default=5,
                   help="degree per axis (default 5: 216 coefficients per axis), or 'auto': "
                   "degrees 1..8 by k-fold cross-validation, the smallest within 5 %% of the "
                   "best")
    p.add_argument("--basis", choices=("bernstein", "bspline"), default="bernstein",
                   help="tensor basis (default bernstein)")
    p.add_argument("--margin", type=_nonneg_float, default=0.0,
                   help="grow the measured bounding box by this fraction per side (default 0)")
    p.add_argument("--folds", type=int, default=5,
                   help="k of the k-fold cross-validation (default 5; 0 skips it)")
    p.add_argument("--weights", metavar="FILE",
                   help="one weight per sample (1/sigma, >= 0): .npy of shape (n,) or text, "
                   "one number per line")
    p.add_argument("--robust", choices=("huber", "tukey"),
                   help="resist outliers: iteratively reweighted least squares")
    p.add_argument("--progress", action="store_true",
                   help="a progress bar per pass over the files on stderr (default: only when "
                   "stderr is a terminal)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="write residual histograms and error-vs-position plots (matplotlib; "
                   "reads every sample into memory)")
    p.set_defaults(func=_cmd_fit)

    p = sub.add_parser(
        "correct", help="correct point-cloud files with a model",
        description="Correct every point of INPUT with MODEL and write OUTPUT (format from its "
        "extension; the same format keeps every other byte). Streams in chunks, reading, "
        "correcting and writing at once; OUTPUT is written to a temporary file and renamed at "
        "the end. With -O DIR, corrects each of several files into DIR, -j at once; the exit "
        "status is 1 and the message names the files that failed while the others complete.",
    )
    p.add_argument("-m", "--model", required=True, metavar="MODEL", help="model from `fit`")
    p.add_argument("files", metavar="FILE", nargs="+",
                   help="INPUT [OUTPUT], or several INPUTs with -O DIR")
    p.add_argument("-O", "--output-dir", metavar="DIR",
                   help="correct every FILE into DIR (same names; made when missing)")
    p.add_argument("-j", "--jobs", type=_positive_int, default=None,
                   help="with several files: worker processes (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="with several files: run them on a Dask cluster, one task per file: "
                   "a scheduler address (tcp://host:8786; the files must be at the same paths "
                   "on every worker) or local:N (N one-thread worker processes started for "
                   "this call); needs `pip install 'clinterp[dask]'`")
    p.add_argument("--chunk", type=_positive_int, default=1 << 20,
                   help="points per chunk; bounds the memory (default 1048576)")
    p.add_argument("--device", metavar="D",
                   help="OpenCL device: index or name substring (see `clinterp devices`)")
    p.add_argument("--outside", choices=("extrapolate", "clamp", "nan", "raise"),
                   default="extrapolate",
                   help="points outside the model's box (default extrapolate)")
    p.add_argument("--in-place", action="store_true",
                   help="allow OUTPUT to be INPUT (replaced atomically)")
    p.add_argument("--new-offset", action="store_true",
                   help="LAS/LAZ: when corrected coordinates do not fit the file's int32 "
                   "scale/offset, give the output a new offset instead of failing")
    p.add_argument("--keep-normals", action="store_true",
                   help="normals nx/ny/nz in PLY input are transformed by the inverse "
                   "transpose of the correction's Jacobian unless this is given (then they are "
                   "copied unchanged)")
    p.add_argument("--serial", action="store_true",
                   help="read, correct and write one after the other (no pipeline threads; "
                   "the same output)")
    p.set_defaults(func=_cmd_correct)

    p = sub.add_parser("devices", help="list the OpenCL devices and the kernel layouts",
                       description="List the OpenCL devices (with their native vector widths), "
                       "the default one, and the layout each kernel family uses there.")
    p.add_argument("--device", default=None,
                   help="device whose layouts to show (default: the default device)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also build each kernel family and show the compiler's output")
    p.set_defaults(func=_cmd_devices)

    p = sub.add_parser(
        "tune", help="time the kernel layouts on a device and keep the fastest",
        description="Time the candidate layouts (points per work-item, work-group size) of "
        "every kernel family and dtype on the device and store the winners in a per-device "
        "tuning file in the user's cache directory (keyed by device, driver and clinterp "
        "version); the runtime uses it from then on (CLINTERP_TUNING=0 ignores it). Prints "
        "the chosen layouts with the speed-up over the default (the native vector width).")
    p.add_argument("--device", default=None,
                   help="OpenCL device: index or name substring (see `clinterp devices`)")
    p.add_argument("--families", default=None, metavar="F1,F2",
                   help="kernel families to tune (default all; names: `clinterp devices`)")
    p.add_argument("--dtypes", default="float32,float64", help="default float32,float64")
    p.add_argument("--points", type=_positive_int, default=None,
                   help="points per timed call (default 1000000 on CPUs, 4000000 elsewhere)")
    p.add_argument("--repeat", type=_positive_int, default=5,
                   help="timed calls per layout, the median counts (default 5)")
    p.add_argument("--dry-run", action="store_true",
                   help="measure and print, but do not write the tuning file")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser(
        "selfcheck", help="check every kernel on a device against the numpy reference",
        description="Run every kernel family in each kernel layout (vector lanes, one point "
        "per work-item) and dtype on the device, compare with the numpy reference against the "
        "error bound of clinterp.bounds, and print the error, the bound and the points/s. "
        "Exit status 1 if any case fails: run it on a new GPU.")
    p.add_argument("--device", default=None,
                   help="OpenCL device: index or name substring (see `clinterp devices`)")
    p.add_argument("--points", type=_positive_int, default=200_000,
                   help="points per case (default 200000)")
    p.add_argument("--variant", choices=("lanes", "scalar", "both"), default="both",
                   help="kernel layouts to check (default both)")
    p.set_defaults(func=_cmd_selfcheck)

    p = sub.add_parser(
        "demo", help="synthetic distorted cloud: fit, correct, report accuracy and throughput",
        description="Make a synthetic EM-tracker-like distorted cloud, fit a Bernstein "
        "correction on calibration samples, correct --points points on the device and print "
        "accuracy before/after and throughput.",
    )
    p.add_argument("--points", type=_positive_int, default=10_000_000,
                   help="points to correct (default 10000000)")
    p.add_argument("--degree", type=_positive_int, default=5, help="degree per axis (default 5)")
    p.add_argument("--device", metavar="D", help="OpenCL device (default: the default device)")
    p.add_argument("--samples", type=_positive_int, default=3000,
                   help="calibration samples (default 3000)")
    p.add_argument("--noise", type=_nonneg_float, default=0.05,
                   help="measurement noise per axis, mm (default 0.05)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                   help="precision of the corrected points (default float64)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser(
        "bench", help="run the benchmark suite (bench/run.py)",
        description="Run the benchmark suite; every ARG is passed to its main(argv) "
        "(`clinterp bench --help` also shows the suite's own options when it is installed).",
    )
    p.add_argument("args", nargs=argparse.REMAINDER, metavar="ARGS",
                   help="arguments for the benchmark suite")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``clinterp`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit status.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    restore = _signals.install()  # SIGTERM, SIGHUP, SIGQUIT: clean up like an interrupt
    try:
        return _main(argv)
    finally:
        restore()


def _main(argv: list[str]) -> int:
    parser = build_parser()
    command = argv[0] if argv else ""
    try:
        if command == "bench":
            rest = argv[1:]
            if rest in (["-h"], ["--help"]):
                bench = parser._subparsers._group_actions[0].choices["bench"]  # type: ignore
                print(bench.format_help())
                try:
                    fn = _load_bench()
                except UserError as exc:
                    print(f"({exc})")
                    return 0
                print("benchmark suite options:")
                try:
                    fn(["--help"])
                except SystemExit:
                    pass
                return 0
            return _cmd_bench(rest)
        args = parser.parse_args(argv)
        from ._env import check_environment

        check_environment()  # every CLINTERP_* setting, before any work
        return int(args.func(args))
    except Terminated as exc:
        print(f"clinterp {command}: terminated ({exc.name})", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print(f"clinterp {command}: interrupted", file=sys.stderr)
        return 130
    except (UserError, ClinterpError, ValueError, TypeError, OSError, ImportError) as exc:
        if os.environ.get("CLINTERP_DEBUG"):
            raise
        print(f"clinterp {command}: error: {cli_spelling(_one_line(exc))}",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in the tests
    sys.exit(main())
