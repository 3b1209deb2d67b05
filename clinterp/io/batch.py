"""Many files in one call: each corrected atomically into an output folder, N processes at once.

The unit of work is :func:`correct_one`, a pure function of (model bytes, input path, output
path, options): it loads the model from its bytes, corrects the file into a temporary name
beside the output and renames it, so running it again after a failure (a killed worker) is safe.
:func:`correct_files` runs it in ``jobs`` worker processes started with ``spawn`` (no OpenCL
state crosses a fork); each worker takes its own PoCL kernel cache directory (PoCL's cache
breaks when processes share one), holding a lock on it for its lifetime, and is given a share of
the cores for PoCL's and lazrs's threads. A failed file is reported and the others go on.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import multiprocessing
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import _signals
from ._base import check_output, check_readable, file_format, optional, same_file
from .pipeline import CorrectionResult, correct_file

__all__ = ["FileOutcome", "as_model_bytes", "correct_files", "correct_one", "pocl_cache_slot"]


@dataclass
class FileOutcome:
    """What happened to one file of :func:`correct_files`.

    Attributes
    ----------
    input, output : Path
        The files.
    result : CorrectionResult or None
        Set when the file was corrected.
    error : str or None
        One line (``TypeName: message``) when it failed.
    worker : str or None
        The Dask worker that ran the file's last attempt (:func:`clinterp.dask.correct_files`).
    """

    input: Path
    output: Path
    result: CorrectionResult | None = None
    error: str | None = None
    worker: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the file was corrected."""
        return self.result is not None


_MODELS: dict[str, Any] = {}
_PROGRESS: Any = None
_SLOT_LOCK: Any = None


def _model_from_bytes(data: bytes) -> Any:
    key = hashlib.sha256(data).hexdigest()
    model = _MODELS.get(key)
    if model is None:
        from ..distortion import load_model

        model = _MODELS[key] = load_model(data)
    return model


def as_model_bytes(model: Any) -> bytes:
    """The saved bytes of ``model`` (a :class:`~clinterp.DistortionModel`, its bytes or a model
    file path), validated: what travels to worker processes instead of a pickled model.

    Raises
    ------
    TypeError
        ``model`` is none of these.
    clinterp.ModelFileError
        The bytes or the file are not a readable model.
    """
    from ..distortion import DistortionModel, load_model

    if isinstance(model, DistortionModel):
        return model.to_bytes()
    if isinstance(model, (bytes, bytearray)):
        data = bytes(model)
        load_model(data)  # fails here, before any work, on a bad model
        return data
    if isinstance(model, (str, os.PathLike)):
        load_model(model)
        return Path(model).read_bytes()
    raise TypeError(f"model must be a DistortionModel, its bytes or a model file path, got "
                    f"{type(model).__name__}")


def correct_one(model_bytes: bytes, input: str | os.PathLike, output: str | os.PathLike,
                options: dict[str, Any] | None = None) -> CorrectionResult:
    """Correct one file with the model whose :meth:`~clinterp.DistortionModel.to_bytes` are
    ``model_bytes``: the task :func:`correct_files` (and a cluster) runs.

    Parameters
    ----------
    model_bytes : bytes
        The model file's contents.
    input, output : str or os.PathLike
        As in :func:`~clinterp.io.correct_file`.
    options : dict, optional
        Keyword arguments of :func:`~clinterp.io.correct_file` (``chunk``, ``outside``,
        ``device``, ``backend``, ``parallel``, ``new_offset``, ``in_place``, ``pipeline``,
        ``normals``).

    Returns
    -------
    CorrectionResult
    """
    opts = dict(options or {})
    model = _model_from_bytes(bytes(model_bytes))
    progress = _PROGRESS.put if _PROGRESS is not None else opts.pop("progress", None)
    opts.pop("progress", None)
    return correct_file(model, input, output, progress=progress, **opts)


def pocl_cache_slot(root: Path | None = None) -> Path:
    """Take a PoCL kernel-cache directory no other live process holds (a lock for this process's
    lifetime) and point ``POCL_CACHE_DIR`` at it; call before the first OpenCL use.

    The slots live under ``root`` (default: ``$POCL_CACHE_DIR`` when set, else
    ``~/.cache/clinterp/pocl``), named ``worker-0``, ``worker-1``, ...; a later process reuses a
    free slot's compiled kernels.
    """
    global _SLOT_LOCK
    if root is None:
        env = os.environ.get("POCL_CACHE_DIR")
        root = Path(env) if env else Path.home() / ".cache" / "clinterp" / "pocl"
    for i in range(1024):
        d = root / f"worker-{i}"
        d.mkdir(parents=True, exist_ok=True)
        fh = open(d / ".lock", "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _SLOT_LOCK = fh
        os.environ["POCL_CACHE_DIR"] = str(d)
        return d
    raise RuntimeError(f"no free PoCL cache slot under {root}")  # pragma: no cover


def _init_worker(progress: Any, threads: int, cache_root: str | None) -> None:
    """Worker set-up: its own PoCL cache, its share of the cores, SIGTERM/SIGHUP/SIGQUIT as an
    interrupt (the task removes its temporary file)."""
    global _PROGRESS
    _PROGRESS = progress
    pocl_cache_slot(Path(cache_root) if cache_root else None)
    for var in ("POCL_MAX_PTHREAD_COUNT", "POCL_CPU_MAX_CU_COUNT", "RAYON_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))
    _signals.install()


def _plan(inputs: Sequence[str | os.PathLike], output_dir: str | os.PathLike | None,
          outputs: Sequence[str | os.PathLike] | None, in_place: bool) -> list[tuple[Path, Path]]:
    """Validate every input and output name before any work."""
    if isinstance(inputs, (str, os.PathLike)):
        raise TypeError("inputs must be a sequence of paths, got a single path")
    if not inputs:
        raise ValueError("inputs is empty: give at least one file")
    if (output_dir is None) == (outputs is None):
        raise ValueError("give exactly one of output_dir and outputs")
    if outputs is not None and len(outputs) != len(inputs):
        raise ValueError(f"outputs has {len(outputs)} paths for {len(inputs)} inputs")
    out_dir = Path(output_dir) if output_dir is not None else None
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"output folder {str(out_dir)!r} is not a folder")
    pairs: list[tuple[Path, Path]] = []
    seen: dict[Path, Path] = {}
    for k, raw in enumerate(inputs):
        file_format(raw, "input")
        src = check_readable(raw, "input")
        dst = out_dir / src.name if out_dir is not None else Path(outputs[k])  # type: ignore
        if dst in seen:
            raise ValueError(f"inputs {str(seen[dst])!r} and {str(src)!r} would both be written "
                             f"to {str(dst)!r}")
        seen[dst] = src
        if same_file(src, dst) and not in_place:
            raise ValueError(f"output {str(dst)!r} is the input file; pass in_place=True "
                             "to replace it")
        pairs.append((src, dst))
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    for _, dst in pairs:
        check_output(dst, "output")
    return pairs


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def correct_files(
    model: Any,
    inputs: Sequence[str | os.PathLike],
    output_dir: str | os.PathLike | None = None,
    *,
    outputs: Sequence[str | os.PathLike] | None = None,
    jobs: int | None = None,
    progress: bool | None = None,
    on_done: Callable[[FileOutcome], None] | None = None,
    cache_root: str | os.PathLike | None = None,
    **options: Any,
) -> list[FileOutcome]:
    """Correct each of ``inputs`` into ``output_dir`` (same file names), ``jobs`` at once.

    Parameters
    ----------
    model : DistortionModel, bytes or path
        The model (a model object is sent to the workers as its bytes, never pickled).
    inputs : sequence of str or os.PathLike
        Point-cloud files (any supported format); their names must differ.
    output_dir : str or os.PathLike, optional
        Folder of the corrected files (made when missing). Each is written atomically.
    outputs : sequence of str or os.PathLike, optional
        Instead of ``output_dir``: the output path of each input (``in_place=True`` allows an
        input's own path).
    jobs : int, optional
        Worker processes (default: the number of cores; at most one per file). ``1`` corrects
        the files one after the other in this process.
    progress : bool, optional
        One tqdm bar over the points of all files (default: when stderr is a terminal).
    on_done : callable, optional
        Called with each file's :class:`FileOutcome` as it finishes (the command prints its
        summary line there).
    cache_root : str or os.PathLike, optional
        Where the workers' PoCL cache slots live (see :func:`pocl_cache_slot`).
    **options
        Passed to :func:`~clinterp.io.correct_file` (``chunk``, ``outside``, ``device``,
        ``backend``, ``parallel``, ``new_offset``, ``in_place``, ``pipeline``, ``normals``:
        ``False`` copies PLY normals unchanged instead of transforming them).

    Returns
    -------
    list of FileOutcome
        In the order of ``inputs``. Failed files have ``error`` set and no output; the others
        are complete.
    """
    model_bytes = as_model_bytes(model)
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be a positive int, got {jobs!r}")
    pairs = _plan(inputs, output_dir, outputs, bool(options.get("in_place", False)))
    cores = os.cpu_count() or 1
    jobs = min(jobs or cores, len(pairs))
    total = 0
    for src, _ in pairs:
        with contextlib.suppress(Exception):  # a bad file fails in its task, with its message
            from .pipeline import open_cloud

            with open_cloud(src) as r:
                total += r.n if r.format != "text" else 0
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        bar = optional("tqdm").tqdm(total=total or None, unit="pt", unit_scale=True,
                                    desc=f"{len(pairs)} files", file=sys.stderr)
    outcomes = [FileOutcome(src, dst) for src, dst in pairs]

    def finished(i: int, result: CorrectionResult | None, error: str | None) -> None:
        outcomes[i].result, outcomes[i].error = result, error
        if on_done is not None:
            on_done(outcomes[i])

    try:
        if jobs == 1:
            _serial(model_bytes, pairs, options, bar, finished)
        else:
            _parallel(model_bytes, pairs, options, bar, finished, jobs, cores, cache_root)
    finally:
        if bar is not None:
            bar.close()
    return outcomes


def _serial(model_bytes: bytes, pairs: list[tuple[Path, Path]], options: dict[str, Any],
            bar: Any, finished: Callable[..., None]) -> None:
    opts = dict(options)
    if bar is not None:
        opts["progress"] = bar.update
    else:
        opts["progress"] = False
    for i, (src, dst) in enumerate(pairs):
        try:
            res = correct_one(model_bytes, src, dst, opts)
        except Exception as exc:
            finished(i, None, _one_line(exc))
        else:
            finished(i, res, None)


def _parallel(model_bytes: bytes, pairs: list[tuple[Path, Path]], options: dict[str, Any],
              bar: Any, finished: Callable[..., None], jobs: int, cores: int,
              cache_root: Any) -> None:
    ctx = multiprocessing.get_context("spawn")
    progress_q = ctx.Queue() if bar is not None else None
    threads = max(1, cores // jobs)
    opts = {k: v for k, v in options.items() if k != "progress"}
    opts["progress"] = False
    stop = threading.Event()

    def pump() -> None:  # worker progress -> the bar
        assert progress_q is not None
        while not stop.is_set():
            try:
                n = progress_q.get(timeout=0.1)
            except (queue.Empty, OSError, EOFError):
                continue
            bar.update(n)

    pumper = None
    if progress_q is not None:
        pumper = threading.Thread(target=pump, name="clinterp-progress", daemon=True)
        pumper.start()
    ex = ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker,
        initargs=(progress_q, threads, None if cache_root is None else str(cache_root)),
    )
    futures: dict[Future, int] = {}
    try:
        for i, (src, dst) in enumerate(pairs):
            futures[ex.submit(correct_one, model_bytes, str(src), str(dst), opts)] = i
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in done:
                i = futures[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # the task's error, or a worker that died
                    finished(i, None, _one_line(exc))
                else:
                    finished(i, res, None)
    except BaseException:
        # interrupted: stop the workers (SIGTERM: each deletes its temporary file) and wait
        for f in futures:
            f.cancel()
        procs = list(getattr(ex, "_processes", {}).values())
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        deadline = time.monotonic() + 10
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        ex.shutdown(wait=True)
    finally:
        stop.set()
        if pumper is not None:
            pumper.join(1)
            # what arrived after the last poll
            while True:
                try:
                    assert progress_q is not None
                    bar.update(progress_q.get_nowait())
                except Exception:
                    break
