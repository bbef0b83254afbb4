"""Parallel evaluation of a black-box model on a design, with failures, progress and a ledger.

:func:`run_trials` evaluates a model (see :class:`uqcat.uq.protocol.BlackBoxModel`) on every
row of a design ``X (n_trials, n_inputs)``. Trials go out in chunks; the model is called on a
whole chunk, and if that call raises, the chunk is re-evaluated row by row so that only the
failing trials are lost. A trial that raises, or returns NaN/inf, is recorded with its reason
and does not stop the run.

Backends (all through joblib):

* ``"loky"`` — local processes (default); ``workers=1`` runs sequentially in-process.
* ``"dask"`` — joblib's Dask backend on a :class:`distributed.Client`: a ``LocalCluster`` of
  ``workers`` single-threaded processes started for the run, or the scheduler given as
  ``scheduler`` (an address ``"tcp://host:8786"``, a ``Client`` or a cluster object).
* ``"ray"`` — joblib's Ray backend (optional dependency ``ray``; call ``ray.init(address=...)``
  beforehand to use an existing cluster, otherwise a local one is started).

The outputs do not depend on the backend or the number of workers: the design is fixed before
the run and results are placed by trial index.
"""

from __future__ import annotations

import functools
import os
import threading
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uqcat.uq._results import ResultMixin
from uqcat.uq.ledger import Ledger, LedgerMismatchError
from uqcat.uq.protocol import BlackBoxModel, check_model

__all__ = [
    "BACKENDS",
    "BlackBoxModel",
    "TrialResults",
    "TrialsInterrupted",
    "WorkerCapWarning",
    "available_cores",
    "cap_workers",
    "default_chunk_size",
    "map_calls",
    "run_trials",
]

BACKENDS = ("loky", "dask", "ray", "sequential")
#: How long an idle loky worker lives [s]: loky's 300 s is shorter than a worker may wait
#: while the other finishes a long chunk (a batch of 64 batched-engine trials takes 3 to 8
#: minutes by the machine); a worker ended then is started again and rebuilds its models.
LOKY_IDLE_TIMEOUT_S = 1800.0
#: Memory a loky worker may gain after its first chunk before loky ends it as leaking
#: [bytes]. loky's 300 MB is less than what a worker caches for one more model of a study
#: (a batched engine's unit responses and a batch's state): in a multifidelity study each
#: worker was ended, restarted and reported ("a too short worker timeout or a memory leak")
#: when it went on from one model to the next.
LOKY_MEMORY_GROWTH_BYTES = 4_000_000_000
NONFINITE = "non-finite output"


@dataclass
class TrialResults(ResultMixin):
    """Outputs of :func:`run_trials`.

    Attributes
    ----------
    X : ndarray, shape (n, n_inputs)
        The design.
    Y : ndarray, shape (n, n_outputs)
        Outputs; NaN rows for failed (or, if interrupted, pending) trials.
    status : ndarray of str, shape (n,)
        ``"ok"``, ``"failed"`` or ``"pending"`` (never evaluated: interrupted run).
    errors : dict[int, str]
        Trial index -> reason: ``"ExceptionType: message"`` or ``"non-finite output"``.
    wall_s : ndarray, shape (n,)
        Wall time per trial in seconds: the wall time of its chunk in the worker divided by
        the chunk's rows (a chunk re-evaluated row by row includes the failed whole-chunk call).
    input_names, output_names : tuple of str
    failure_reasons : dict[str, int]
        Number of failed trials per kind of reason (the exception type, or
        ``"non-finite output"``).
    wall_total_s : float
        Wall time of the whole call, seconds.
    n_evaluated : int
        Trials evaluated by this call.
    n_resumed : int
        Trials taken from the ledger instead of being evaluated.
    n_chunks : int
        Chunks sent out.
    n_chunks_retried : int
        Chunks whose whole-chunk call raised and were re-evaluated row by row.
    backend : str
    workers : int
    interrupted : bool
        The run was stopped by KeyboardInterrupt (then some trials are ``"pending"``).
    """

    X: np.ndarray
    Y: np.ndarray
    status: np.ndarray
    errors: dict[int, str]
    wall_s: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    failure_reasons: dict[str, int] = field(default_factory=dict)
    wall_total_s: float = 0.0
    n_evaluated: int = 0
    n_resumed: int = 0
    n_chunks: int = 0
    n_chunks_retried: int = 0
    backend: str = "sequential"
    workers: int = 1
    interrupted: bool = False

    @property
    def n_trials(self) -> int:
        """Number of trials of the run."""
        return int(self.status.size)

    @property
    def ok(self) -> np.ndarray:
        """Boolean mask of the successful trials, shape (n,)."""
        return self.status == "ok"

    @property
    def n_ok(self) -> int:
        """Number of trials that finished with finite outputs."""
        return int(np.count_nonzero(self.ok))

    @property
    def n_failed(self) -> int:
        """Number of trials that failed (their rows are NaN)."""
        return int(np.count_nonzero(self.status == "failed"))

    @property
    def n_pending(self) -> int:
        """Number of trials not run (an interrupted run)."""
        return int(np.count_nonzero(self.status == "pending"))

    def output(self, name: str) -> np.ndarray:
        """Column ``name`` of ``Y``, shape (n,)."""
        return self.Y[:, self.output_names.index(name)]


class TrialsInterrupted(KeyboardInterrupt):
    """KeyboardInterrupt raised by :func:`run_trials`, carrying the partial results.

    ``partial`` is a :class:`TrialResults` with ``interrupted=True``; every chunk finished
    before the interrupt is in it and, if a ledger was given, committed to the ledger.
    """

    def __init__(self, partial: TrialResults) -> None:
        super().__init__(
            f"run interrupted after {partial.n_trials - partial.n_pending} of "
            f"{partial.n_trials} trials"
        )
        self.partial = partial


class WorkerCapWarning(UserWarning):
    """More workers were asked for than there are cores (or chunks of work) to use."""


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def cap_workers(workers: int, n_tasks: int, backend: str, scheduler: Any = None) -> int:
    """The number of worker processes to start for ``n_tasks`` chunks of work.

    On this machine (loky, Ray, a Dask cluster started for the run) at most one per core
    and one per chunk; a request above the cores gives a :class:`WorkerCapWarning`. With a
    Dask scheduler given, the cluster decides and nothing is capped here.
    """
    if backend == "dask" and scheduler is not None:
        return workers
    cores = available_cores()
    used = workers
    if workers > cores:
        warnings.warn(f"workers: {workers} asked for, {cores} used (the cores of this "
                      "machine)", WorkerCapWarning, stacklevel=3)
        used = cores
    return max(1, min(used, n_tasks))


# --- workers that do not outlive their run -----------------------------------------------

_WATCHED: list[int] = []


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie counts as ended)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except (OSError, IndexError):
        return False


def _watch_parent(parent: int | None, period_s: float = 0.5) -> None:
    """End a worker process soon after the run's process ends.

    In a worker process: end this process within ``period_s`` of the end of the run's
    process ``parent`` (however it ended, even SIGKILL), so that no worker keeps computing
    for a run that is gone. Started once per worker, by the first task it receives.
    """
    if parent is None or parent == os.getpid() or parent in _WATCHED:
        return
    _WATCHED.append(parent)
    ppid = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(period_s)
            if os.getppid() != ppid or _gone(parent):
                os._exit(1)

    threading.Thread(target=watch, name="uqcat-watch-parent", daemon=True).start()


@functools.cache
def _allow_worker_caches() -> None:
    """Raise loky's memory-leak limit in this worker to :data:`LOKY_MEMORY_GROWTH_BYTES`.

    loky checks, after each task, how much a worker has grown since its first one and ends
    it past a module constant; the models a worker caches (:func:`uqcat.worker_cache`) are
    not a leak. Nothing happens where loky is absent or has no such constant. Once per
    process.
    """
    try:
        from joblib.externals.loky import process_executor
    except ImportError:  # pragma: no cover - joblib without loky
        return
    if isinstance(getattr(process_executor, "_MAX_MEMORY_LEAK_SIZE", None), int):
        process_executor._MAX_MEMORY_LEAK_SIZE = max(
            process_executor._MAX_MEMORY_LEAK_SIZE, LOKY_MEMORY_GROWTH_BYTES)


def _watched(fn: Callable[..., Any], parent: int | None, *args: Any) -> Any:
    _watch_parent(parent)
    _allow_worker_caches()
    return fn(*args)


def _reason_kind(reason: str) -> str:
    return reason.split(":", 1)[0] if reason != NONFINITE else NONFINITE


def _call(model: Any, X: np.ndarray, m: int) -> np.ndarray:
    Y = np.asarray(model(X), dtype=float)
    if Y.ndim == 1 and m == 1:
        Y = Y[:, None]
    if Y.shape != (X.shape[0], m):
        raise ValueError(f"model returned shape {Y.shape}, expected {(X.shape[0], m)}")
    return Y


def _evaluate_chunk(
    model: Any, idx: np.ndarray, Xc: np.ndarray, m: int
) -> tuple[np.ndarray, np.ndarray, list[str | None], float, bool, int]:
    """Evaluate one chunk in a worker: ``(idx, Y, reasons, wall_s, retried, pid)``.

    The model's ``prepare()``, where it has one, runs first and off the clock (its
    per-process set-up, :mod:`uqcat.uq.protocol`); if it fails, the trials' own calls
    meet the error and record it.
    """
    prepare = getattr(model, "prepare", None)
    if callable(prepare):
        try:
            prepare()
        except Exception:  # the rows below fail with the same error, recorded per trial
            pass
    t0 = time.perf_counter()
    Y, reasons, retried = _evaluate_rows(model, Xc, m)
    return idx, Y, reasons, time.perf_counter() - t0, retried, os.getpid()


def _evaluate_rows(model: Any, Xc: np.ndarray, m: int
                   ) -> tuple[np.ndarray, list[str | None], bool]:
    """The chunk's outputs, failure reasons and whether it was re-evaluated row by row."""
    k = Xc.shape[0]
    retried = False
    try:
        Y = _call(model, Xc, m)
        reasons: list[str | None] = [None] * k
    except Exception:
        retried = True
        Y = np.full((k, m), np.nan)
        reasons = [None] * k
        for j in range(k):
            try:
                Y[j] = _call(model, Xc[j : j + 1], m)[0]
            except Exception as exc:
                reasons[j] = f"{type(exc).__name__}: {exc}"
    bad = ~np.isfinite(Y).all(axis=1)
    for j in np.flatnonzero(bad):
        if reasons[j] is None:
            reasons[j] = NONFINITE
        Y[j] = np.nan
    return Y, reasons, retried


def default_chunk_size(n_todo: int, workers: int) -> int:
    """Default chunk size: about 8 chunks per worker, at most 1000 trials per chunk."""
    return int(max(1, min(1000, -(-n_todo // (8 * max(1, workers))))))


def _joblib_iter(fn: Callable[..., Any], tasks: Sequence[Any], n_jobs: int,
                 **config: Any) -> Iterator[Any]:
    import joblib

    with joblib.parallel_config(**config):
        par = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered", batch_size=1)
        yield from par(joblib.delayed(fn)(*t) for t in tasks)


def _dask_iter(fn: Callable[..., Any], tasks: Sequence[Any], workers: int,
               scheduler: Any) -> Iterator[Any]:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("backend='dask' needs dask and distributed: "
                          "pip install 'uqcat[dask]'") from exc
    owned: list[Any] = []
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            owned.append(cluster)
            client = Client(cluster)
            owned.insert(0, client)
        elif isinstance(scheduler, Client):
            client = scheduler
        else:  # an address or a cluster object
            client = Client(scheduler)
            owned.append(client)
        n_jobs = max(1, sum(client.nthreads().values())) if scheduler is not None else workers
        yield from _joblib_iter(fn, tasks, n_jobs, backend="dask", client=client,
                                wait_for_workers_timeout=120)
    finally:
        for obj in owned:
            obj.close()


def _ray_iter(fn: Callable[..., Any], tasks: Sequence[Any], workers: int) -> Iterator[Any]:
    try:
        import joblib
        import ray
        from ray.util.joblib import register_ray
    except ImportError as exc:
        raise ImportError("backend='ray' needs the optional dependency ray: "
                          "pip install 'uqcat[ray]'") from exc
    register_ray()
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False)
    # joblib's Ray backend cannot return a generator: send waves of chunks so that finished
    # chunks still reach the ledger while the run goes on.
    wave = 2 * workers
    with joblib.parallel_config(backend="ray"):
        par = joblib.Parallel(n_jobs=workers, batch_size=1)
        for start in range(0, len(tasks), wave):
            yield from par(joblib.delayed(fn)(*t) for t in tasks[start:start + wave])


def _execute(fn: Callable[..., Any], tasks: Sequence[Any], workers: int, backend: str,
             scheduler: Any) -> Iterator[Any]:
    """``fn(*task)`` for every task on the backend, in the order they finish.

    Every task in a worker process of this machine first makes sure its worker watches
    this process (see :func:`_watch_parent`): loky workers and those of a Dask cluster
    started for the run. Ray's workers (possibly on other hosts) are left to Ray, which ends
    them with their driver, and a Dask scheduler given from outside keeps its own.
    """
    if backend == "sequential" or (backend == "loky" and workers == 1):
        # one BLAS/OpenMP thread, as in a worker process (joblib limits those): a model run
        # in the run's own process with every thread of the machine competes with itself,
        # and under `nice` beside another job a batched trial took 50 times its time
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            for t in tasks:
                yield fn(*t)
        return
    local = backend == "loky" or (backend == "dask" and scheduler is None)
    parent = os.getpid() if local else None
    tasks = [(fn, parent, *t) for t in tasks]
    fn = _watched
    if backend == "loky":
        yield from _joblib_iter(fn, tasks, workers, backend="loky",
                                idle_worker_timeout=LOKY_IDLE_TIMEOUT_S)
    elif backend == "dask":
        yield from _dask_iter(fn, tasks, workers, scheduler)
    else:
        yield from _ray_iter(fn, tasks, workers)


def _tagged(fn: Callable[..., Any], i: int, args: tuple[Any, ...]) -> tuple[int, Any]:
    return i, fn(*args)


def map_calls(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    workers: int = 1,
    backend: str = "loky",
    scheduler: Any = None,
) -> list[Any]:
    """``[fn(*args) for args in calls]`` on the same backends as :func:`run_trials`.

    For work that is not a design of a black-box model (a study's nominal runs, say): no
    ledger, no chunks, and the first exception raised by a call is raised here. ``fn`` and
    the arguments must be picklable for the parallel backends.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out: list[Any] = [None] * len(calls)
    tasks = [(fn, i, tuple(args)) for i, args in enumerate(calls)]
    workers = cap_workers(workers, max(1, len(tasks)), backend, scheduler)
    for i, value in _execute(_tagged, tasks, workers, backend, scheduler):
        out[i] = value
    return out


def run_trials(
    model: BlackBoxModel,
    X: Any,
    *,
    workers: int = 1,
    backend: str = "loky",
    scheduler: Any = None,
    chunk_size: int | None = None,
    ledger: Ledger | str | os.PathLike[str] | None = None,
    resume: bool = True,
    progress: bool = False,
    max_chunk_size: int | None = None,
) -> TrialResults:
    """Evaluate ``model`` on every row of ``X``.

    Parameters
    ----------
    model : BlackBoxModel
        Picklable callable with ``input_names``, ``output_names``; ``model(X (k, n_inputs))``
        returns ``(k, n_outputs)``.
    X : array_like, shape (n_trials, n_inputs)
        The design, in the model's units.
    workers : int
        Number of parallel workers (processes for loky and a started Dask cluster).
    backend : {"loky", "dask", "ray", "sequential"}
        See the module docstring.
    scheduler : str, distributed.Client or cluster, optional
        For ``backend="dask"``: where to run (default: a LocalCluster started for the run).
    chunk_size : int, optional
        Trials per chunk (default :func:`default_chunk_size`; a model's
        ``preferred_chunk_size`` if it has one). A chunk is the unit of work, of failure
        isolation and of ledger commits.
    ledger : Ledger or path, optional
        Commit each finished chunk there. A path opens a ledger with no study definition or
        seed; open a :class:`~uqcat.uq.ledger.Ledger` yourself to record them.
    resume : bool
        With a ledger, take the trials already in it (their inputs must equal ``X``'s rows)
        and evaluate only the missing indices. With ``resume=False`` a non-empty ledger is an
        error.
    progress : bool
        Show a tqdm progress bar (done/total, rate, time left) on stderr.
    max_chunk_size : int, optional
        An upper bound on the default chunk size (not on ``chunk_size`` or a model's
        ``preferred_chunk_size``): the work an interrupted run loses is the unfinished chunks,
        one per worker, so a caller that knows its trials are long bounds their time.

    Returns
    -------
    TrialResults

    Raises
    ------
    TrialsInterrupted
        (a ``KeyboardInterrupt``) on Ctrl-C; finished chunks are in ``.partial`` and in the
        ledger.
    LedgerMismatchError
        If the ledger holds trials whose inputs differ from ``X`` or other names.
    """
    t_start = time.perf_counter()
    input_names, output_names = check_model(model)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    X = np.ascontiguousarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != len(input_names):
        raise ValueError(f"X must have shape (n, {len(input_names)}), got {X.shape}")
    n, m = X.shape[0], len(output_names)
    Y = np.full((n, m), np.nan)
    status = np.full(n, "pending", dtype="<U7")
    wall = np.full(n, np.nan)
    errors: dict[int, str] = {}

    own_ledger = ledger is not None and not isinstance(ledger, Ledger)
    led: Ledger | None = None
    if ledger is not None:
        led = (ledger if isinstance(ledger, Ledger)
               else Ledger(ledger, input_names=input_names, output_names=output_names))
    try:
        n_resumed = 0
        if led is not None:
            if led.input_names != input_names or led.output_names != output_names:
                raise LedgerMismatchError(
                    f"ledger names {led.input_names} -> {led.output_names} differ from the "
                    f"model's {input_names} -> {output_names}")
            data = led.load()
            if data.n_trials and not resume:
                raise ValueError(f"ledger {led.path} already holds {data.n_trials} trials; "
                                 "pass resume=True or use a new file")
            if data.n_trials:
                if data.indices.max() >= n:
                    raise LedgerMismatchError(
                        f"ledger holds trial {data.indices.max()} but the design has {n} rows")
                if not np.array_equal(data.X, X[data.indices]):
                    raise LedgerMismatchError("inputs stored in the ledger differ from the design")
                Y[data.indices] = data.Y
                status[data.indices] = data.status
                wall[data.indices] = data.wall_s
                errors.update(data.errors)
                n_resumed = data.n_trials
        todo = np.flatnonzero(status == "pending")
        workers = cap_workers(workers, max(1, todo.size), backend, scheduler)
        # a batched model gets its batch per chunk, whatever the number of workers: the rows
        # computed together, and so the outputs' last bits, depend on the design alone
        preferred = int(getattr(model, "preferred_chunk_size", None) or 1)
        size = chunk_size or (preferred if preferred > 1
                              else min(default_chunk_size(todo.size, workers),
                                       max_chunk_size or todo.size or 1))
        if size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        chunks = [todo[i : i + size] for i in range(0, todo.size, size)]
        workers = cap_workers(workers, max(1, len(chunks)), backend, scheduler)
        tasks = [(model, idx, X[idx], m) for idx in chunks]
        used_backend = "sequential" if backend == "loky" and workers == 1 else backend
        counters = {"evaluated": 0, "retried": 0}

        def results(interrupted: bool) -> TrialResults:
            reasons = Counter(_reason_kind(errors[i]) for i in np.flatnonzero(status == "failed"))
            return TrialResults(
                X=X, Y=Y, status=status, errors=dict(sorted(errors.items())), wall_s=wall,
                input_names=input_names, output_names=output_names,
                failure_reasons=dict(sorted(reasons.items())),
                wall_total_s=time.perf_counter() - t_start, n_evaluated=counters["evaluated"],
                n_resumed=n_resumed, n_chunks=len(chunks), n_chunks_retried=counters["retried"],
                backend=used_backend, workers=workers, interrupted=interrupted)

        from tqdm.auto import tqdm

        bar = tqdm(total=n, initial=n_resumed, disable=not progress, unit="trial",
                   desc="trials", dynamic_ncols=True)
        try:
            for idx, Yc, reasons, elapsed, retried, _pid in _execute(
                    _evaluate_chunk, tasks, workers, backend, scheduler):
                Y[idx] = Yc
                status[idx] = ["ok" if r is None else "failed" for r in reasons]
                wall[idx] = elapsed / max(1, idx.size)
                for i, r in zip(idx.tolist(), reasons, strict=True):
                    if r is not None:
                        errors[i] = r
                if led is not None:
                    led.commit(idx, X[idx], Yc, status[idx], errors, wall[idx])
                counters["evaluated"] += idx.size
                counters["retried"] += int(retried)
                bar.update(idx.size)
        except KeyboardInterrupt as exc:
            raise TrialsInterrupted(results(True)) from exc
        finally:
            bar.close()
        return results(False)
    finally:
        if own_ledger and led is not None:
            led.close()
