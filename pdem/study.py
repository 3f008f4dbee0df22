"""The generic study driver: run a deterministic model at many representative points.

This module knows nothing about the model it drives. A model is what a picklable **factory**
builds (called once per worker process, so an expensive model, e.g. FMU instances, is created once
and reused for every sample that worker computes):

* ``model(point) -> dict name → ndarray (n_steps,)`` — one sample; ``point`` has shape (n_dim,);
* optionally ``model.run_batch(points) -> dict name → ndarray (n, n_steps)`` — many samples at
  once (used when :attr:`DriverConfig.batch_size` > 1, e.g. a model that integrates many samples in one solve);
* optionally ``model.close()`` — release resources when the worker is done with it.

:func:`run_samples` evaluates the model at the pending sample indices and hands every finished
sample to a **sink** ``sink(index, outputs)`` in the calling process, in the order of the pending
indices (so a sink that writes to a file makes the run resumable: what is written stays written;
and a sink that accumulates statistics gets the same sequence, so the same rounding, from every
executor). Three executors, chosen
by :class:`DriverConfig`:

* in-process (``workers=1``, no scheduler);
* a local process pool (``workers=N``, or a live :class:`WorkerPool` in :attr:`DriverConfig.pool`):
  :class:`concurrent.futures.ProcessPoolExecutor` with a ``spawn`` (default) or ``forkserver``
  context (``fork`` is refused: FMU libraries and threads do not survive it reliably). Each
  worker process builds a model on its first task of a factory and keeps it, keyed by a hash of
  the pickled factory, for every later task of that factory; one :class:`WorkerPool` can so
  serve many calls (a sweep of studies starts its workers once);
* a dask.distributed cluster (``scheduler="tcp://host:8786"`` or a ``distributed.Client``): the
  model is built once per worker thread on first use and cached there, keyed by a hash of the
  pickled factory.

Failures: a sample whose evaluation raises is retried once on a freshly built model; if it fails
again it is recorded as a :class:`SampleFailure` with its index and the error text, and the run
goes on with the others. The :class:`DriverReport` lists the failures;
:meth:`DriverReport.raise_for_failures` raises :class:`SampleFailureError` naming them. A failing
batch is re-run sample by sample, so one bad sample never costs its batch-mates.

Interruption (Ctrl-C): :exc:`KeyboardInterrupt` propagates after pending work is cancelled and
the pool's workers are terminated; everything already handed to the sink stays. An interrupt that
a model turns into an error of its own (an FMU reports ``fmi2Fatal``) is still an interrupt, never
a failed sample. Workers ignore SIGINT, leave within :data:`WATCHDOG_PERIOD` seconds of their
parent's death and remove their temporary folder (:func:`worker_guard`). A worker that dies breaks
the pool: a new pool takes over and the samples that were in flight are rerun one at a time; one
that kills ``retries + 1`` workers on its own is a :class:`SampleFailure`.

Example
-------
>>> import numpy as np
>>> from pdem.study import DriverConfig, run_samples
>>> store = {}
>>> report = run_samples(MyFactory(), points, range(len(points)),
...                      lambda i, out: store.__setitem__(i, out), DriverConfig(workers=2))
>>> report.raise_for_failures()
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import importlib
import logging
import multiprocessing
import multiprocessing.util
import os
import pickle
import shutil
import signal
import tempfile
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

logger = logging.getLogger(__name__)

__all__ = [
    "DriverConfig",
    "SampleFailure",
    "SampleFailureError",
    "DriverReport",
    "WorkerPool",
    "run_samples",
    "weighted_moments",
    "worker_guard",
    "sigint_deferred",
]

Outputs = dict[str, NDArray[np.float64]]
Sink = Callable[[int, Mapping[str, NDArray[np.float64]]], None]


@dataclass(frozen=True)
class DriverConfig:
    """How :func:`run_samples` executes.

    Parameters
    ----------
    workers : int
        Worker processes of the local pool; 1 runs in-process. Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of a dask.distributed scheduler (``"tcp://10.0.0.5:8786"``) or a connected
        client; the samples then run on that cluster.
    batch_size : int
        Samples per task. With ``batch_size > 1`` and a model that has ``run_batch``, each task
        evaluates its samples in one ``run_batch`` call.
    retries : int
        Extra attempts for a failing sample (each on a freshly built model); default 1.
    mp_context : {"spawn", "forkserver"}
        Start method of the local pool.
    max_in_flight : int, optional
        Tasks submitted ahead of the results (default ``2 × workers``, at least 2), which bounds
        memory and keeps Ctrl-C prompt.
    progress : bool
        Show a tqdm bar (samples done, rate, time left).
    description : str
        Label of the progress bar.
    pool : WorkerPool, optional
        Live local workers to run on (their number replaces ``workers``); the caller closes it.
    """

    workers: int = 1
    scheduler: Any = None
    batch_size: int = 1
    retries: int = 1
    mp_context: str = "spawn"
    max_in_flight: int | None = None
    progress: bool = True
    description: str = "samples"
    pool: Any = None

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, (int, np.integer)) \
                or self.workers < 1:
            raise ValueError(f"workers must be a positive integer, got {self.workers!r}")
        if isinstance(self.batch_size, bool) or not isinstance(self.batch_size, (int, np.integer)) \
                or self.batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {self.batch_size!r}")
        if not isinstance(self.retries, (int, np.integer)) or self.retries < 0:
            raise ValueError(f"retries must be a non-negative integer, got {self.retries!r}")
        if self.mp_context not in ("spawn", "forkserver"):
            raise ValueError(f"mp_context must be 'spawn' or 'forkserver', got "
                             f"{self.mp_context!r} (fork is unsafe with FMU libraries)")
        if self.max_in_flight is not None and self.max_in_flight < 1:
            raise ValueError(f"max_in_flight must be positive, got {self.max_in_flight!r}")


@dataclass(frozen=True)
class SampleFailure:
    """A sample that failed on every attempt.

    Attributes
    ----------
    index : int
        The sample's index (row of the points).
    error : str
        ``ExceptionType: message`` of the last attempt.
    attempts : int
        How many times it was tried.
    details : str
        The last attempt's traceback.
    """

    index: int
    error: str
    attempts: int
    details: str = ""

    def __str__(self) -> str:
        return f"sample {self.index}: {self.error} ({self.attempts} attempts)"


class SampleFailureError(RuntimeError):
    """Some samples failed; ``failures`` lists them (the message names every index)."""

    def __init__(self, failures: Sequence[SampleFailure]):
        self.failures = list(failures)
        ids = ", ".join(str(f.index) for f in self.failures)
        lines = "\n".join(f"  {f}" for f in self.failures[:20])
        more = f"\n  ... and {len(self.failures) - 20} more" if len(self.failures) > 20 else ""
        super().__init__(f"{len(self.failures)} sample(s) failed: {ids}\n{lines}{more}")


@dataclass
class DriverReport:
    """What :func:`run_samples` did.

    Attributes
    ----------
    completed : list of int
        Indices handed to the sink, in arrival order.
    failures : list of SampleFailure
    wall_time : float
        Wall-clock time of the call [s].
    executor : str
        ``"in-process"``, ``"pool"`` or ``"dask"``.
    """

    completed: list[int] = field(default_factory=list)
    failures: list[SampleFailure] = field(default_factory=list)
    wall_time: float = 0.0
    executor: str = "in-process"

    @property
    def ok(self) -> bool:
        return not self.failures

    def raise_for_failures(self) -> None:
        """Raise :class:`SampleFailureError` if any sample failed."""
        if self.failures:
            raise SampleFailureError(self.failures)


# --------------------------------------------------------------------------------------------
# evaluation of one task (shared by every executor)
# --------------------------------------------------------------------------------------------


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _as_outputs(raw: Mapping[str, ArrayLike], index: int) -> Outputs:
    if not isinstance(raw, Mapping):
        raise TypeError(f"the model returned {type(raw).__name__} for sample {index}, "
                        "expected a mapping name -> history")
    return {str(k): np.asarray(v, dtype=float) for k, v in raw.items()}


#: Set by the SIGINT handler of :func:`run_samples` while it runs in the main thread.
_INTERRUPTED = threading.Event()


def _on_sigint(signum, frame) -> None:
    _INTERRUPTED.set()
    raise KeyboardInterrupt


class _ModelHolder:
    """Builds the model lazily from the factory and rebuilds it after a failure."""

    def __init__(self, factory: Callable[[], Any]):
        self.factory = factory
        self.model = None

    def get(self):
        if self.model is None:
            self.model = self.factory()
        return self.model

    def discard(self) -> None:
        model, self.model = self.model, None
        close = getattr(model, "close", None)
        if close is not None:
            try:
                close()
            except Exception:  # a broken model may not close cleanly; it is dropped anyway
                logger.debug("closing a failed model raised", exc_info=True)


def _evaluate_one(holder: _ModelHolder, index: int, point: NDArray, retries: int) -> tuple:
    """``("ok", index, outputs)`` or ``("failed", index, error, attempts, traceback)``."""
    last = None
    for attempt in range(1, retries + 2):
        try:
            return ("ok", index, _as_outputs(holder.get()(point), index))
        except Exception as exc:  # noqa: BLE001 — any model error is a sample failure
            if _INTERRUPTED.is_set():  # Ctrl-C inside the model (an FMU turns it into Fatal)
                raise KeyboardInterrupt from None
            last = (_error_text(exc), traceback.format_exc())
            logger.warning("sample %d failed (attempt %d of %d): %s", index, attempt,
                           retries + 1, last[0])
            holder.discard()
    return ("failed", index, last[0], retries + 1, last[1])


def _evaluate_task(holder: _ModelHolder, indices: Sequence[int], points: NDArray,
                   retries: int, batched: bool) -> list[tuple]:
    """Evaluate one task's samples; a failing batch falls back to one sample at a time."""
    if batched and len(indices) > 1:
        model = holder.get()
        if hasattr(model, "run_batch"):
            try:
                raw = model.run_batch(points)
                out = {str(k): np.asarray(v, dtype=float) for k, v in raw.items()}
                for name, values in out.items():
                    if values.shape[0] != len(indices):
                        raise ValueError(f"run_batch returned {values.shape[0]} rows of "
                                         f"{name} for {len(indices)} points")
                return [("ok", int(i), {k: v[j] for k, v in out.items()})
                        for j, i in enumerate(indices)]
            except Exception as exc:  # noqa: BLE001 — isolate the bad sample(s) below
                if _INTERRUPTED.is_set():
                    raise KeyboardInterrupt from None
                logger.warning("batch of samples %d..%d failed (%s); running them one by one",
                               indices[0], indices[-1], _error_text(exc))
                holder.discard()
    return [_evaluate_one(holder, int(i), points[j], retries) for j, i in enumerate(indices)]


# --- local process pool: one model per worker process and factory, kept between tasks ------

#: Models a worker keeps (most recent factories): a sweep moves from study to study, and an
#: engine holds FMU instances, so older ones are closed.
_WORKER_MODELS_KEPT = 2
_WORKER_MODELS: "OrderedDict[str, _ModelHolder]" = OrderedDict()
_WORKER_TMP: str | None = None
#: Seconds between two checks of a worker that its parent is alive.
WATCHDOG_PERIOD = 0.5


def _remove_worker_tmp() -> None:
    if _WORKER_TMP is not None:
        shutil.rmtree(_WORKER_TMP, ignore_errors=True)


def _worker_exit() -> None:
    """Normal end of a worker: close its models, remove its temporary folder."""
    while _WORKER_MODELS:
        _WORKER_MODELS.popitem()[1].discard()
    _remove_worker_tmp()


def _die(code: int) -> None:
    """Leave now: remove the temporary folder, skip every other finaliser (the FMU libraries')."""
    _remove_worker_tmp()
    os._exit(code)


#: Name prefix of a worker's private temporary folder (``<prefix><pid>_<random>``).
WORKER_DIR_PREFIX = "pdem_worker_"


def _sweep_stale_worker_dirs(root: str) -> None:
    """Remove the temporary folders of workers that died without cleaning up (SIGKILL)."""
    for path in Path(root).glob(f"{WORKER_DIR_PREFIX}*"):
        try:
            pid = int(path.name.split("_")[2])
            os.kill(pid, 0)
        except (IndexError, ValueError):
            continue
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except PermissionError:  # alive, another user's
            continue


@contextlib.contextmanager
def sigint_deferred():
    """Hold SIGINT back (blocked, not lost) while worker processes are started.

    A worker inherits the signal mask it was started with, so a Ctrl-C in the terminal cannot
    reach a worker still importing its modules (before :func:`worker_guard` ignores SIGINT) and
    print its traceback; the parent receives the interrupt as soon as the block ends.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def worker_guard(parent_pid: int) -> None:
    """Make this worker process leave no trace and never outlive its parent.

    Called first in every worker process (a pool initializer):

    * SIGINT is ignored: Ctrl-C in a terminal reaches the whole process group, and the parent
      alone decides what an interrupt stops (otherwise a worker's model is interrupted in the
      middle of a sample and reports it failed);
    * SIGTERM (what the parent sends to stop a worker) leaves at once, after removing the
      worker's temporary folder;
    * a watchdog thread checks every :data:`WATCHDOG_PERIOD` seconds that ``parent_pid`` is
      still the parent, and leaves the same way when it is not (the parent was killed);
    * the worker's temporary files (e.g. extracted FMUs) go to a private folder
      ``pdem_worker_<pid>_*`` (:data:`WORKER_DIR_PREFIX`) in the system temporary folder, removed when the worker ends;
      folders of workers that were killed outright are removed by the next worker.

    Parameters
    ----------
    parent_pid : int
        Process id of the parent that started the pool.
    """
    global _WORKER_TMP
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: _die(128 + signum))
    root = tempfile.gettempdir()
    _sweep_stale_worker_dirs(root)
    _WORKER_TMP = tempfile.mkdtemp(prefix=f"{WORKER_DIR_PREFIX}{os.getpid()}_", dir=root)
    tempfile.tempdir = _WORKER_TMP
    multiprocessing.util.Finalize(None, _worker_exit, exitpriority=100)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCHDOG_PERIOD)
        logger.warning("worker %d: parent %d is gone; leaving", os.getpid(), parent_pid)
        _die(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _pool_init(modules: Sequence[str], parent_pid: int | None = None) -> None:
    """Start of a worker: :func:`worker_guard` (with the parent's pid), then import the named
    modules once (while the parent prepares work)."""
    if parent_pid is not None:
        worker_guard(parent_pid)
    for name in modules:
        importlib.import_module(name)


def _pool_task(token: str, blob: bytes, indices, points, retries, batched):
    holder = _WORKER_MODELS.get(token)
    if holder is None:
        holder = _WORKER_MODELS[token] = _ModelHolder(pickle.loads(blob))
        while len(_WORKER_MODELS) > _WORKER_MODELS_KEPT:
            _WORKER_MODELS.popitem(last=False)[1].discard()
    _WORKER_MODELS.move_to_end(token)
    return _evaluate_task(holder, indices, points, retries, batched)


class WorkerPool:
    """Local worker processes started once and shared by every :func:`run_samples` call.

    Parameters
    ----------
    workers : int
        Number of processes (all started at once, in the background).
    mp_context : {"spawn", "forkserver"}
    preload : sequence of str
        Modules every worker imports as it starts (e.g. the model's), so that its first task
        does not pay for them.

    Examples
    --------
    >>> with WorkerPool(2, preload=("mymodel",)) as pool:
    ...     for factory in factories:
    ...         run_samples(factory, points, range(n), sink, DriverConfig(pool=pool))
    """

    def __init__(self, workers: int, mp_context: str = "spawn",
                 preload: Sequence[str] = ()):
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if mp_context not in ("spawn", "forkserver"):
            raise ValueError(f"mp_context must be 'spawn' or 'forkserver', got {mp_context!r}")
        self.workers = int(workers)
        self._context = multiprocessing.get_context(mp_context)
        self._preload = tuple(preload)
        self.executor = self._start()

    def _start(self) -> cf.ProcessPoolExecutor:
        """A new executor whose workers run :func:`worker_guard` for this process, all started
        now (the executor would otherwise spawn one per submitted task), with SIGINT held back
        while they start."""
        executor = cf.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=self._context, initializer=_pool_init,
            initargs=(self._preload, os.getpid()))
        with sigint_deferred():
            for _ in range(self.workers):
                executor.submit(int, 0)
        return executor

    def stop(self) -> None:
        """Stop the workers now: cancel what is queued and terminate them (SIGTERM)."""
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        self.executor.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(5)

    def restart(self) -> None:
        """Replace a broken pool (a worker died) by a new one of the same size."""
        self.stop()
        self.executor = self._start()

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        """Run ``fn(*args)`` in a worker process."""
        return self.executor.submit(fn, *args)

    def close(self, cancel: bool = False) -> None:
        """Stop the workers (``cancel``: drop queued work and terminate them now)."""
        if cancel:
            self.stop()
        else:
            self.executor.shutdown(wait=True)

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(cancel=exc_type is not None)


# --- dask: one model per worker thread, cached by the factory's hash ------------------------

_DASK_CACHE = threading.local()


def _dask_task(token: str, factory, indices, points, retries, batched):
    holders = getattr(_DASK_CACHE, "holders", None)
    if holders is None:
        holders = _DASK_CACHE.holders = {}
    holder = holders.get(token)
    if holder is None:
        holder = holders[token] = _ModelHolder(factory)
    return _evaluate_task(holder, indices, points, retries, batched)


# --------------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------------


def _chunks(indices: Sequence[int], size: int) -> list[list[int]]:
    return [list(indices[k:k + size]) for k in range(0, len(indices), size)]


class _Progress:
    def __init__(self, total: int, initial: int, config: DriverConfig):
        self.bar = None
        if config.progress:
            from tqdm import tqdm

            # disable=None: a bar on a terminal only, not in a redirected log
            self.bar = tqdm(total=total, initial=initial, unit="sample",
                            desc=config.description, mininterval=0.5, smoothing=0.1,
                            disable=None)

    def update(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _InOrder:
    """Hands results to the sink in the order of the pending indices, whatever order they
    finish in (a pool or a cluster completes them out of order), so that a sink that
    accumulates (running moments) sees the same sequence, hence the same rounding, on every
    executor. A result waits until every index before it has arrived or failed; the
    executors stop submitting while ``backlog`` (results waiting) is large."""

    def __init__(self, order: Sequence[int], sink: Sink):
        self.sink = sink
        self.order = list(order)
        self.next = 0
        self.waiting: dict[int, Any] = {}

    @property
    def backlog(self) -> int:
        return len(self.waiting)

    def __call__(self, index: int, outputs: Any) -> None:
        self.waiting[index] = outputs
        self._drain()

    def skip(self, index: int) -> None:
        """A failed index: the ones after it need not wait for it."""
        self.waiting[index] = None
        self._drain()

    def _drain(self) -> None:
        while self.next < len(self.order) and self.order[self.next] in self.waiting:
            index = self.order[self.next]
            outputs = self.waiting.pop(index)
            self.next += 1
            if outputs is not None:
                self.sink(index, outputs)

    def flush(self) -> None:
        """Hand over whatever waits (the run stopped early), in index order."""
        for index in sorted(self.waiting):
            outputs = self.waiting.pop(index)
            if outputs is not None:
                self.sink(index, outputs)


def _deliver(results: list[tuple], sink: Sink, report: DriverReport, bar: _Progress) -> None:
    for item in results:
        if item[0] == "ok":
            sink(item[1], item[2])
            report.completed.append(item[1])
        else:
            _, index, error, attempts, details = item
            report.failures.append(SampleFailure(index, error, attempts, details))
            skip = getattr(sink, "skip", None)
            if skip is not None:
                skip(index)
        bar.update(1)


def _may_submit(running: Mapping, window: int, sink: Sink, cfg: "DriverConfig") -> bool:
    """Below the in-flight window, and fewer than a window of results waiting for an earlier
    one (so the results held in memory stay within two windows, however slow one task is)."""
    backlog = getattr(sink, "backlog", 0)
    return len(running) < window and (not running or backlog < window * cfg.batch_size)


def run_samples(
    factory: Callable[[], Any],
    points: ArrayLike,
    indices: Iterable[int],
    sink: Sink,
    config: DriverConfig | None = None,
    total: int | None = None,
) -> DriverReport:
    """Evaluate a model at the pending sample indices and sink each result as it arrives.

    Parameters
    ----------
    factory : callable
        ``factory() -> model``, picklable (it is sent to every worker process). See the module
        docstring for what a model offers.
    points : array_like, shape (n_samples, n_dim)
        All representative points; only the rows in ``indices`` are evaluated.
    indices : iterable of int
        The pending samples (e.g. those not yet in a result file), each in ``[0, n_samples)``.
    sink : callable
        ``sink(index, outputs)`` with ``outputs`` a dict name → ndarray (n_steps,); called in
        this process, once per finished sample, in the order of ``indices`` (a sample that
        finishes early waits for the ones before it, so every executor feeds the sink the
        same sequence; failed samples are skipped).
    config : DriverConfig, optional
        Executor, batching, retries, progress.
    total : int, optional
        Size of the whole study for the progress bar (default ``len(indices)``; a resumed run
        passes ``n_samples`` so the bar starts at the samples already done).

    Returns
    -------
    DriverReport
        Completed indices and failures (the run does not raise for failed samples; call
        :meth:`DriverReport.raise_for_failures`).

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C, after cancelling queued work; samples already sunk stay.
    """
    cfg = config or DriverConfig()
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2:
        raise ValueError(f"points must have shape (n_samples, n_dim), got {pts.shape}")
    todo = [int(i) for i in indices]
    bad = [i for i in todo if not 0 <= i < pts.shape[0]]
    if bad:
        raise IndexError(f"sample indices must lie in [0, {pts.shape[0]}), got {bad[:5]}")
    if len(set(todo)) != len(todo):
        raise ValueError("indices must not repeat")
    n_total = len(todo) if total is None else int(total)
    batched = cfg.batch_size > 1
    tasks = _chunks(todo, cfg.batch_size)
    report = DriverReport()
    t0 = time.perf_counter()
    bar = _Progress(n_total, n_total - len(todo), cfg)
    _INTERRUPTED.clear()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, _on_sigint)
    in_order = _InOrder(todo, sink)
    sink = in_order
    try:
        if not todo:
            pass
        elif cfg.scheduler is not None:
            report.executor = "dask"
            _run_dask(factory, pts, tasks, sink, cfg, batched, report, bar)
        elif cfg.pool is not None:
            report.executor = "pool"
            _run_pool(cfg.pool, factory, pts, tasks, sink, cfg, batched, report, bar)
        elif cfg.workers > 1:
            report.executor = "pool"
            with WorkerPool(cfg.workers, cfg.mp_context) as pool:
                _run_pool(pool, factory, pts, tasks, sink, cfg, batched, report, bar)
        else:
            holder = _ModelHolder(factory)
            try:
                for task in tasks:
                    _deliver(_evaluate_task(holder, task, pts[task], cfg.retries, batched),
                             sink, report, bar)
            finally:
                holder.discard()
    finally:
        in_order.flush()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        bar.close()
        report.wall_time = time.perf_counter() - t0
    if report.failures:
        logger.error("%d of %d samples failed: %s", len(report.failures), len(todo),
                     ", ".join(str(f.index) for f in report.failures))
    return report


def _run_pool(pool: WorkerPool, factory, pts, tasks, sink, cfg, batched, report, bar) -> None:
    """The local pool. A worker that dies (SIGKILL, a crash in native code) breaks the pool: the
    pool is restarted and the samples that were in flight are run again, each alone, so that
    the one that kills its worker is known; a sample that kills ``retries + 1`` workers while
    running alone is reported failed by its index."""
    window = cfg.max_in_flight or max(2, 2 * pool.workers)
    blob = pickle.dumps(factory)
    token = hashlib.sha256(blob).hexdigest()
    queue = list(reversed(tasks))
    isolate: list[int] = []  # samples in flight when a worker died, to be run one at a time
    running: dict[cf.Future, list[int]] = {}
    deaths: dict[int, int] = {}
    try:
        while queue or running or isolate:
            with sigint_deferred():  # submit() may start worker processes
                if isolate and not running:
                    task = [isolate.pop()]
                    running[pool.submit(_pool_task, token, blob, task, pts[task], cfg.retries,
                                        batched)] = task
                while queue and not isolate and _may_submit(running, window, sink, cfg):
                    task = queue.pop()
                    running[pool.submit(_pool_task, token, blob, task, pts[task], cfg.retries,
                                        batched)] = task
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            broken = False
            for fut in done:
                try:
                    results = fut.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    continue
                _deliver(results, sink, report, bar)
                del running[fut]
            if not broken:
                continue
            for fut, task in list(running.items()):
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    _deliver(fut.result(), sink, report, bar)
                    del running[fut]
            lost = sorted(i for task in running.values() for i in task)
            alone = len(lost) == 1
            running.clear()
            pool.restart()
            logger.warning("a worker process died; samples %s were in flight", lost)
            for i in lost:
                if alone:
                    deaths[i] = deaths.get(i, 0) + 1
                if deaths.get(i, 0) > cfg.retries:
                    _deliver([("failed", i, "its worker process died (killed, or a crash in "
                               "native code)", deaths[i], "")], sink, report, bar)
                else:
                    isolate.append(i)
            multiprocessing.active_children()  # reap the dead, so their folders go
            _sweep_stale_worker_dirs(tempfile.gettempdir())
    except BaseException:
        pool.stop()
        raise


def _run_dask(factory, pts, tasks, sink, cfg, batched, report, bar) -> None:
    import distributed

    own_client = not isinstance(cfg.scheduler, distributed.Client)
    client = distributed.Client(cfg.scheduler) if own_client else cfg.scheduler
    token = hashlib.sha256(pickle.dumps(factory)).hexdigest()
    n_threads = max(1, sum(client.nthreads().values()))
    window = cfg.max_in_flight or max(2, 2 * n_threads)
    queue = list(reversed(tasks))
    running: dict[Any, list[int]] = {}
    [remote_factory] = client.scatter([factory], broadcast=True)
    try:
        while queue or running:
            while queue and _may_submit(running, window, sink, cfg):
                task = queue.pop()
                fut = client.submit(_dask_task, token, remote_factory, task, pts[task],
                                    cfg.retries, batched, pure=False)
                running[fut] = task
            done, _ = distributed.wait(list(running), return_when="FIRST_COMPLETED")
            for fut in done:
                task = running.pop(fut)
                try:
                    results = fut.result()
                except Exception as exc:  # noqa: BLE001 — e.g. a worker lost twice
                    results = [("failed", i, f"dask task lost: {_error_text(exc)}", 0,
                                traceback.format_exc()) for i in task]
                _deliver(results, sink, report, bar)
    except BaseException:
        client.cancel(list(running))
        raise
    finally:
        if own_client:
            client.close()


def weighted_moments(samples: ArrayLike, probabilities: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Probability-weighted mean and standard deviation of sample histories.

    Parameters
    ----------
    samples : array_like, shape (n_samples, n_steps)
    probabilities : array_like, shape (n_samples,)
        Non-negative, summing to one.

    Returns
    -------
    mean, std : ndarray, shape (n_steps,)
        ``Σ P_q X_q`` and ``sqrt(Σ P_q (X_q − mean)²)``.
    """
    x = np.asarray(samples, dtype=float)
    p = np.asarray(probabilities, dtype=float)
    if x.ndim != 2 or p.shape != (x.shape[0],):
        raise ValueError(f"samples (n_samples, n_steps) and probabilities (n_samples,) must "
                         f"agree, got {x.shape} and {p.shape}")
    if np.any(p < 0) or abs(p.sum() - 1.0) > 1e-8:
        raise ValueError(f"probabilities must be non-negative and sum to one, sum = {p.sum()!r}")
    mean = p @ x
    var = p @ (x - mean) ** 2
    return mean, np.sqrt(np.maximum(var, 0.0))
