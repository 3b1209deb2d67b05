"""Distortion correction on a Dask cluster: arrays block by block, files one task each.

Install the extra (``pip install 'clinterp[dask]'``: ``dask[array]`` and ``distributed``).

- :func:`correct_array` corrects a dask array of points ``(n, 3)`` by :func:`dask.array.map_blocks`
  over row blocks (float32 stays float32). The kernels are deterministic per point, so the
  result equals :meth:`DistortionModel.correct <clinterp.DistortionModel.correct>` of the whole
  array bit for bit, whatever the chunks (on workers with the same CPU and OpenCL driver).
- :func:`correct_files` corrects many point-cloud files, one task per file through the io
  layer's per-file function (:func:`clinterp.io.batch.correct_one`: temporary file, rename), on
  an existing cluster (``client=`` a :class:`distributed.Client` or a scheduler address) or on
  a :class:`~distributed.LocalCluster` started for the call (``client="local:N"``), and returns
  the per-file table of the command's many-files mode. A failing file is reported, the others
  complete. The files must be visible under the same absolute paths to the client and to every
  worker (one host, or a shared file system).

How the work travels (the model of ``dask-cuda``'s ``LocalCUDACluster`` and ``distributed``'s
worker plugins):

- The model travels as its saved bytes (:meth:`DistortionModel.to_bytes
  <clinterp.DistortionModel.to_bytes>`, the versioned npz), never as a pickled object holding
  OpenCL state. Each worker process loads it once (a cache keyed by the bytes' SHA-256) and
  builds its own OpenCL context and programs on first use. The client process never touches
  :mod:`clinterp.engine`, and ``distributed`` spawns its worker processes (it does not fork), so
  no OpenCL object exists before a process starts.
- Each worker process takes its own PoCL kernel-cache directory (PoCL's cache breaks when
  processes share one: :func:`clinterp.io.batch.pocl_cache_slot`, a locked slot under
  ``$POCL_CACHE_DIR`` or ``~/.cache/clinterp/pocl``) and limits its native threads to its share
  of the cores, its ``nthreads``: ``POCL_MAX_PTHREAD_COUNT`` and ``POCL_CPU_MAX_CU_COUNT``
  (PoCL's pool), ``RAYON_NUM_THREADS`` (lazrs's LAZ codec), ``OMP_NUM_THREADS``,
  ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` (BLAS). See :func:`setup_worker` for when each
  takes effect; values already in a worker's environment are kept.
- The device of a worker: ``CLINTERP_DEVICE`` in its environment (an index or name substring
  of :func:`clinterp.devices`), or ``device=``. For one worker per GPU, start each with its
  own ``CLINTERP_DEVICE`` and a resource, ``CLINTERP_DEVICE=0 dask worker tcp://host:8786
  --nthreads 1 --resources GPU=1``, and pass ``resources={"GPU": 1}`` to :func:`correct_files`
  (each task then holds one GPU; workers without the resource get none).
- Retries: a task whose worker dies (killed, out of memory, host lost) is run again on another
  worker by the scheduler, up to ``distributed.scheduler.allowed-failures`` times (default 3);
  a task is a pure function of bytes and paths, and its output appears only by a rename, so a
  rerun is safe. ``retries=`` also reruns a file whose task failed with an ``OSError``
  (a transient shared-file-system error); any other error is the file's (bad data) and is
  reported at once. The temporaries a killed worker leaves are removed when the call ends.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import pickle
import re
import signal
import sys
import threading
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

try:
    import dask
    import dask.array as da
    import distributed
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError as exc:  # pragma: no cover - the extra is installed in CI
    raise ImportError(
        f"clinterp.dask needs dask[array] and distributed ({exc}); install them with "
        "`pip install 'clinterp[dask]'`"
    ) from exc

from ._validate import check_outside
from .errors import OutsideDomainError
from .io import batch
from .io._base import optional
from .io.batch import FileOutcome
from .io.pipeline import CorrectionResult

__all__ = ["THREAD_VARS", "WorkerSetup", "correct_array", "correct_files", "local_cluster",
           "setup_worker", "worker_env"]

#: environment variables that bound a worker's native threads (set to its ``nthreads``)
THREAD_VARS = ("POCL_MAX_PTHREAD_COUNT", "POCL_CPU_MAX_CU_COUNT", "RAYON_NUM_THREADS",
               "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: keyword arguments of :func:`correct_files` passed on to :func:`clinterp.io.correct_file`
FILE_OPTIONS = ("chunk", "device", "backend", "parallel", "new_offset", "in_place", "pipeline",
                "normals")
#: key prefix of the file tasks (``clinterp-correct-<index>-<call token>``)
TASK_PREFIX = "clinterp-correct-"

_SETUP_LOCK = threading.Lock()
_SETUP: dict[str, str] | None = None


# ------------------------------------------------------------------------- worker set-up


def worker_env(threads: int) -> dict[str, str]:
    """The thread limits of a worker with ``threads`` threads, as environment variables.

    Pass them as ``env=`` to :class:`distributed.LocalCluster` or a ``Nanny`` (set in the worker
    process when it starts, before any library starts a pool), or export them before
    ``dask worker``.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive int, got {threads!r}")
    return {var: str(threads) for var in THREAD_VARS}


def setup_worker(threads: int | None = None, cache_root: str | os.PathLike | None = None
                 ) -> dict[str, str]:
    """Prepare this process to run clinterp tasks; the first call counts, later ones return
    what it set.

    Sets each of :data:`THREAD_VARS` to ``threads`` unless the environment has it already, and
    takes a PoCL cache slot (:func:`clinterp.io.batch.pocl_cache_slot` under ``cache_root``)
    unless this process holds one. Call it before the process's first OpenCL use.

    Parameters
    ----------
    threads : int, optional
        The process's share of the cores (default: the current Dask worker's ``nthreads``,
        else 1).
    cache_root : str or os.PathLike, optional
        Where the PoCL cache slots live.

    Returns
    -------
    dict
        The resulting values of :data:`THREAD_VARS` and ``POCL_CACHE_DIR``.

    Notes
    -----
    When each variable takes effect: PoCL reads ``POCL_*`` when OpenCL is first used in the
    process, rayon reads ``RAYON_NUM_THREADS`` when lazrs first compresses or decompresses in
    parallel; clinterp does neither before its first task, so setting them here (a worker
    plugin's ``setup``, or the first task) is in time unless other code in the worker used
    OpenCL or lazrs earlier. BLAS reads its variables when it is loaded (numpy's import), which
    in a Dask worker is before any plugin runs: there they take effect only from the process's
    environment at start. ``distributed``'s nanny sets them to 1 before it spawns a worker
    (``distributed.nanny.pre-spawn-environ``), and :func:`local_cluster` passes
    :func:`worker_env` as the workers' ``env=``; clinterp's correction does not use BLAS.
    """
    global _SETUP
    with _SETUP_LOCK:
        if _SETUP is not None:
            return dict(_SETUP)
        if threads is None:
            worker = _current_worker()
            threads = int(worker.state.nthreads) if worker is not None else 1
        for var, value in worker_env(max(1, int(threads))).items():
            os.environ.setdefault(var, value)
        if batch._SLOT_LOCK is None:
            batch.pocl_cache_slot(Path(cache_root) if cache_root is not None else None)
        _SETUP = {var: os.environ[var] for var in (*THREAD_VARS, "POCL_CACHE_DIR")}
        return dict(_SETUP)


class WorkerSetup(WorkerPlugin):
    """A worker plugin that runs :func:`setup_worker` with the worker's ``nthreads`` when the
    worker starts (and on every worker that joins later, restarted ones included).

    :func:`correct_files` registers it (name ``"clinterp-worker-setup"``); register it yourself
    to prepare the workers of your own cluster::

        client.register_plugin(clinterp.dask.WorkerSetup(), name="clinterp-worker-setup")

    Parameters
    ----------
    cache_root : str, optional
        Where the PoCL cache slots live (default: ``$POCL_CACHE_DIR`` or
        ``~/.cache/clinterp/pocl`` on each worker's host).
    """

    name = "clinterp-worker-setup"

    def __init__(self, cache_root: str | os.PathLike | None = None) -> None:
        self.cache_root = None if cache_root is None else str(cache_root)

    def setup(self, worker: Any) -> None:
        """Run :func:`setup_worker` in the worker process."""
        setup_worker(int(worker.state.nthreads), self.cache_root)


def _current_worker() -> Any:
    try:
        return distributed.get_worker()
    except ValueError:
        return None


def _setup_here(cache_root: str | None = None) -> None:
    """The lazy set-up at a task's start: in a Dask worker (its ``nthreads``), or in a child
    process of another scheduler (one thread); the caller's own process (dask's threaded
    scheduler) is left as it is."""
    if _SETUP is not None:
        return
    worker = _current_worker()
    if worker is not None:
        setup_worker(int(worker.state.nthreads), cache_root)
    elif multiprocessing.parent_process() is not None:
        setup_worker(1, cache_root)


def local_cluster(n_workers: int | None = None, *, threads_per_worker: int = 1,
                  **kwargs: Any) -> distributed.LocalCluster:
    """A :class:`distributed.LocalCluster` of worker processes set up for clinterp.

    ``n_workers`` processes (default: one per core) of ``threads_per_worker`` threads, each
    started with :func:`worker_env` in its environment; the dashboard (when bokeh is there) on a
    free port, warnings only. Other keyword arguments go to :class:`~distributed.LocalCluster`.
    Close it when done (it is a context manager).
    """
    n = n_workers if n_workers is not None else max(1, (os.cpu_count() or 1) // threads_per_worker)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n_workers must be a positive int, got {n_workers!r}")
    env = {**worker_env(threads_per_worker), **kwargs.pop("env", {})}
    opts: dict[str, Any] = dict(processes=True, dashboard_address=":0",
                                silence_logs=logging.WARNING)
    opts.update(kwargs)
    return distributed.LocalCluster(n_workers=n, threads_per_worker=threads_per_worker, env=env,
                                    **opts)


_LOCAL = re.compile(r"local(?::(\d+))?")


def _check_client(client: Any) -> None:
    """Refuse a ``client=`` that is neither a client, nor ``local:N``, nor an address."""
    if client is None or isinstance(client, distributed.Client):
        return
    if not isinstance(client, str):
        raise TypeError(f"client must be a distributed.Client, a scheduler address or "
                        f"'local:N', got {type(client).__name__}")
    spec = client.strip()
    m = _LOCAL.fullmatch(spec)
    if m is not None:
        if m.group(1) is not None and int(m.group(1)) < 1:
            raise ValueError(f"scheduler {spec!r}: local:N needs N >= 1 worker processes")
    elif not spec or spec.startswith("local") or re.search(r"\s", spec):
        raise ValueError(f"scheduler must be 'local:N' or a scheduler address such as "
                         f"tcp://host:8786, got {client!r}")


@contextlib.contextmanager
def _session(client: Any) -> Iterator[tuple[distributed.Client, bool]]:
    """The client to run on, and whether this call started its cluster (closed at the end)."""
    _check_client(client)
    if isinstance(client, distributed.Client):
        yield client, False
        return
    if client is None:
        try:
            current = distributed.default_client()
        except ValueError:
            client = "local"
        else:
            yield current, False
            return
    spec = client.strip()
    m = _LOCAL.fullmatch(spec)
    if m is not None:
        n = int(m.group(1)) if m.group(1) else None
        with local_cluster(n) as cluster, distributed.Client(cluster) as c:
            yield c, True
        return
    with distributed.Client(spec) as c:
        yield c, False


# --------------------------------------------------------------------------------- arrays


def _out_of_box(message: str, count: int, first_index: int) -> OutsideDomainError:
    return _PortableOutside(message, count=count, first_index=first_index)


class _PortableOutside(OutsideDomainError):
    """An :class:`~clinterp.errors.OutsideDomainError` that survives pickling (a worker's
    error travels to the client pickled; the base class's keyword-only arguments do not)."""

    def __reduce__(self) -> Any:
        return _out_of_box, (str(self), self.count, self.first_index)


def _portable(exc: BaseException) -> BaseException:
    """``exc`` when it survives pickling, else a RuntimeError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


def _correct_block(block: np.ndarray, model_bytes: bytes, outside: str, device: Any,
                   block_info: Any = None) -> np.ndarray:
    """One row block of :func:`correct_array` (runs in the worker)."""
    _setup_here()
    if block.shape[0] == 0:
        return np.empty((0, 3), np.float32 if block.dtype == np.float32 else np.float64)
    model = batch._model_from_bytes(model_bytes)
    try:
        return model.correct(block, outside=outside, device=device)
    except OutsideDomainError as exc:
        start = int(block_info[0]["array-location"][0][0]) if block_info else 0
        stop = start + block.shape[0]
        raise _out_of_box(
            f"{exc.count} of the {block.shape[0]} points of rows {start}:{stop} are outside "
            f"the model's box, the first at row {start + exc.first_index}; pass "
            "outside='extrapolate', outside='clamp' or outside='nan' to evaluate them",
            exc.count, start + exc.first_index) from None
    except Exception as exc:
        portable = _portable(exc)
        if portable is exc:
            raise
        raise portable from None


def correct_array(model: Any, points: Any, *, outside: str = "extrapolate",
                  device: Any = None) -> da.Array:
    """Correct a dask array of points, one task per row block.

    Parameters
    ----------
    model : DistortionModel, bytes or path
        The model (it travels to the workers as its saved bytes, once in the graph).
    points : dask.array.Array or array_like, shape (n, 3)
        Measured points, chunked by rows (other array-likes are wrapped by
        :func:`dask.array.asarray`); a last axis in several chunks is rechunked to one.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        As in :meth:`DistortionModel.correct <clinterp.DistortionModel.correct>`. ``"raise"``
        fails the computation with an :class:`~clinterp.errors.OutsideDomainError` of the
        first block found to have such points (``first_index``: its row in ``points``;
        ``count``: in that block).
    device : optional
        An OpenCL device index or name substring, resolved on each worker (default: the
        worker's default device, ``CLINTERP_DEVICE`` when set).

    Returns
    -------
    dask.array.Array, shape (n, 3)
        The corrected points, float32 for float32 points, else float64, with the row chunks of
        ``points``; bitwise equal to ``model.correct`` of the whole array. Nothing is computed
        until you compute it (``.compute()``, ``.persist()``, ``da.to_zarr``...).
    """
    model_bytes = batch.as_model_bytes(model)
    check_outside(outside)
    if device is not None and not isinstance(device, (int, str)):
        raise TypeError(f"device must be an index or a name substring (resolved on each "
                        f"worker), got {type(device).__name__}")
    if not isinstance(points, da.Array):
        points = da.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got shape {points.shape}")
    if points.dtype.kind not in "biuf":
        raise TypeError(f"points must be real numbers, got dtype {points.dtype}")
    dtype = np.dtype(np.float32 if points.dtype == np.float32 else np.float64)
    if len(points.chunks[1]) > 1:
        points = points.rechunk({1: -1})
    ref = dask.delayed(model_bytes, pure=True)  # one key in the graph, whatever the chunks
    name = "clinterp-correct-" + dask.base.tokenize(points, model_bytes, outside, device)
    return da.map_blocks(_correct_block, points, ref, outside, device, dtype=dtype,
                         meta=np.empty((0, 3), dtype), name=name)


# ---------------------------------------------------------------------------------- files


def _correct_task(model_bytes: bytes, src: str, dst: str, options: dict[str, Any],
                  cache_root: str | None) -> tuple[CorrectionResult | None, str | None, str]:
    """One file of :func:`correct_files` (runs in the worker): ``(result, error, worker)``."""
    _setup_here(cache_root)
    worker = _current_worker()
    where = worker.address if worker is not None else f"pid {os.getpid()}"
    try:
        return batch.correct_one(model_bytes, src, dst, options), None, where
    except OSError:
        raise  # perhaps transient (a shared file system): rerun up to retries= times
    except Exception as exc:  # the file's own problem: reported, not retried
        return None, batch._one_line(exc), where


def _temporaries(dst: Path) -> list[Path]:
    """Temporary files an interrupted correction of ``dst`` leaves (see
    :class:`clinterp.io._base.AtomicOutput`), its ``.wdp`` companion's included."""
    found = []
    for name in {dst.name, dst.with_suffix(".wdp").name}:
        pat = re.compile(rf"\.{re.escape(name)}\.[0-9a-f]{{12}}\.part"
                         rf"{re.escape(Path(name).suffix)}")
        with contextlib.suppress(OSError):
            found += [p for p in dst.parent.glob(f".{name}.*.part*") if pat.fullmatch(p.name)]
    return found


def _check_resources(c: distributed.Client, resources: Mapping[str, float] | None) -> None:
    if resources is None:
        return
    if not isinstance(resources, Mapping) or not all(
            isinstance(k, str) and isinstance(v, (int, float)) and v > 0
            for k, v in resources.items()):
        raise ValueError(f"resources must map names to positive numbers, got {resources!r}")
    try:
        info = c.scheduler_info(n_workers=-1)  # every worker (newer versions list 5 by default)
    except TypeError:  # pragma: no cover - distributed before n_workers=
        info = c.scheduler_info()
    workers = info.get("workers", {})
    if not any(all(w.get("resources", {}).get(k, 0) >= v for k, v in resources.items())
               for w in workers.values()):
        raise ValueError(f"no worker of the cluster has the resources {dict(resources)} (start "
                         "workers with e.g. `dask worker ADDRESS --resources GPU=1`)")


def _kill_workers(c: distributed.Client) -> None:
    """SIGKILL the worker processes of a cluster this call started (a task's thread cannot be
    interrupted; closing the cluster would let the running files finish)."""
    with contextlib.suppress(Exception):
        for pid in c.run(os.getpid, nanny=False).values():
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def correct_files(
    model: Any,
    inputs: Sequence[str | os.PathLike],
    output_dir: str | os.PathLike | None = None,
    client: Any = None,
    *,
    outputs: Sequence[str | os.PathLike] | None = None,
    outside: str = "extrapolate",
    retries: int = 1,
    resources: Mapping[str, float] | None = None,
    progress: bool | None = None,
    on_done: Callable[[FileOutcome], None] | None = None,
    cache_root: str | os.PathLike | None = None,
    **options: Any,
) -> list[FileOutcome]:
    """Correct each of ``inputs`` into ``output_dir`` on a Dask cluster, one task per file.

    Parameters
    ----------
    model : DistortionModel, bytes or path
        The model (sent to the workers as its bytes).
    inputs : sequence of str or os.PathLike
        Point-cloud files (any supported format); their names must differ. Every worker must
        see them under the same absolute paths as this process.
    output_dir : str or os.PathLike, optional
        Folder of the corrected files (made when missing), each written atomically.
    client : distributed.Client or str, optional
        Where to run: a client; a scheduler address (``"tcp://host:8786"``); ``"local:N"``, a
        :func:`local_cluster` of N one-thread worker processes started and closed by this call
        (``"local"``: one per core). Default: the current default client, else ``"local"``.
    outputs : sequence of str or os.PathLike, optional
        Instead of ``output_dir``: the output path of each input.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        Points outside the model's box (as in :func:`clinterp.io.correct_file`).
    retries : int
        Reruns of a file whose task failed with an ``OSError`` (a worker's death is handled by
        the scheduler anyway, see the module notes).
    resources : dict, optional
        Worker resources each task holds (``{"GPU": 1}``: only workers started with
        ``--resources GPU=1`` run them, one at a time each).
    progress : bool, optional
        A tqdm bar over the points of all files, advanced as each file finishes (default: when
        stderr is a terminal).
    on_done : callable, optional
        Called with each file's :class:`~clinterp.io.FileOutcome` as it finishes.
    cache_root : str or os.PathLike, optional
        Where each worker's PoCL cache slot lives (see :class:`WorkerSetup`).
    **options
        ``chunk``, ``device`` (index or name, resolved on the workers), ``backend``,
        ``parallel``, ``new_offset``, ``in_place``, ``pipeline``, ``normals``: as in
        :func:`clinterp.io.correct_file`.

    Returns
    -------
    list of FileOutcome
        In the order of ``inputs``, with the worker that ran each. Failed files have ``error``
        set and no output; the others are complete.

    Notes
    -----
    Interrupting the call (Ctrl-C, SIGTERM in the command) cancels the files not yet started. On
    a cluster this call started, the workers are killed at once and their temporary files
    removed: the output folder holds only the files finished before the interrupt. On an
    existing cluster, files already running finish there (atomically).
    """
    model_bytes = batch.as_model_bytes(model)
    check_outside(outside)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries must be an int >= 0, got {retries!r}")
    unknown = sorted(set(options) - set(FILE_OPTIONS))
    if unknown:
        raise TypeError(f"unexpected keyword argument(s) {unknown}; correct_files passes on "
                        f"{list(FILE_OPTIONS)}")
    device = options.get("device")
    if device is not None and not isinstance(device, (int, str)):
        raise TypeError(f"device must be an index or a name substring (resolved on each "
                        f"worker), got {type(device).__name__}")
    _check_client(client)
    pairs = batch._plan(inputs, output_dir, outputs, bool(options.get("in_place", False)))
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        total = 0
        for src, _ in pairs:
            with contextlib.suppress(Exception):  # a bad file fails in its task, with its message
                from .io.pipeline import open_cloud

                with open_cloud(src) as r:
                    total += r.n if r.format != "text" else 0
        bar = optional("tqdm").tqdm(total=total or None, unit="pt", unit_scale=True,
                                    desc=f"{len(pairs)} files", file=sys.stderr)
    outcomes = [FileOutcome(src, dst) for src, dst in pairs]
    opts = {**options, "outside": outside, "progress": False}
    root = None if cache_root is None else str(cache_root)
    owned = finished = False
    try:
        with _session(client) as (c, owned):
            _check_resources(c, resources)
            c.register_plugin(WorkerSetup(root), name=WorkerSetup.name)
            token = uuid.uuid4().hex[:12]
            futures = {}
            for i, (src, dst) in enumerate(pairs):
                fut = c.submit(_correct_task, model_bytes, os.path.abspath(src),
                               os.path.abspath(dst), opts, root, key=f"{TASK_PREFIX}{i}-{token}",
                               pure=False, retries=retries, resources=resources)
                futures[fut.key] = (i, fut)
            try:
                for fut in distributed.as_completed([f for _, f in futures.values()]):
                    i = futures[fut.key][0]
                    o = outcomes[i]
                    if fut.status == "finished":
                        o.result, o.error, o.worker = fut.result()
                    else:  # an OSError past its retries, a worker killed too often, cancelled
                        exc = fut.exception() if fut.status == "error" else None
                        o.error = batch._one_line(exc) if exc is not None else fut.status
                    fut.release()
                    if bar is not None and o.result is not None:
                        bar.update(o.result.n_points)
                    if on_done is not None:
                        on_done(o)
            except BaseException:
                c.cancel([f for _, f in futures.values()])
                if owned:  # stop the files under way now: their temporaries go below
                    _kill_workers(c)
                raise
            finished = True
    finally:
        if bar is not None:
            bar.close()
        if finished or owned:  # no task of this call runs any more: remove what killed ones left
            for _, dst in pairs:
                for tmp in _temporaries(dst):
                    with contextlib.suppress(OSError):
                        tmp.unlink()
    return outcomes
