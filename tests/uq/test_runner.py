"""The trial runner: backends agree, failures are isolated, set-up runs once per worker."""

import numpy as np
import pytest

from uqcat.uq.analytic import ExpensiveSetupModel, FaultyModel, Ishigami, SobolG
from uqcat.uq.ledger import Ledger
from uqcat.uq.runner import TrialResults, TrialsInterrupted, run_trials
from uqcat.uq.sampling import design, spawn


def _design(n=240, seed=3):
    m = Ishigami()
    return design(m.distribution, n, rule="lhs", rng=spawn(seed, "design"))


def test_serial_loky_and_dask_give_identical_results():
    distributed = pytest.importorskip("distributed")
    model = FaultyModel(Ishigami(), threshold=2.6)
    X = _design()
    serial = run_trials(model, X, chunk_size=17)
    loky = run_trials(model, X, workers=2, backend="loky", chunk_size=17)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        dask = run_trials(model, X, workers=2, backend="dask", scheduler=cluster, chunk_size=17)
        dask_addr = run_trials(model, X, backend="dask", scheduler=cluster.scheduler_address,
                               chunk_size=40)
    assert serial.backend == "sequential" and loky.backend == "loky" and dask.backend == "dask"
    assert serial.n_failed > 0
    for other in (loky, dask, dask_addr):
        assert np.array_equal(other.Y, serial.Y, equal_nan=True)
        assert np.array_equal(other.status, serial.status)
        assert other.errors == serial.errors
        assert other.failure_reasons == serial.failure_reasons


def test_outputs_match_direct_evaluation_and_counters():
    model = Ishigami()
    X = _design(100)
    res = run_trials(model, X, chunk_size=30)
    assert np.array_equal(res.Y, model(X))
    assert res.n_chunks == 4
    assert res.n_evaluated == 100 and res.n_resumed == 0 and res.n_failed == 0
    assert res.ok.all() and np.all(res.wall_s >= 0)


def test_max_chunk_size_bounds_the_default_chunks_only():
    """A caller's bound on the default chunk size (long trials: the work an interruption
    loses) splits the design further; a given chunk size or a model's own wins over it."""
    model = Ishigami()
    X = _design(100)
    assert run_trials(model, X, workers=2).n_chunks == 15  # the default, 7 trials each
    bounded = run_trials(model, X, workers=2, max_chunk_size=3)
    assert bounded.n_chunks == 34 and np.array_equal(bounded.Y, model(X))
    assert run_trials(model, X, chunk_size=30, max_chunk_size=3).n_chunks == 4
    assert run_trials(model, X, max_chunk_size=1000).n_chunks == 8  # above the default, 13


def test_raising_trials_are_isolated_row_by_row():
    model = FaultyModel(Ishigami(), input_index=0, threshold=2.0, mode="raise")
    X = _design(200)
    bad = model.faulty(X)
    res = run_trials(model, X, workers=2, chunk_size=25)
    assert res.n_failed == int(bad.sum()) > 0
    assert set(res.errors) == set(np.flatnonzero(bad).tolist())
    assert res.failure_reasons == {"ValueError": int(bad.sum())}
    assert all(r.startswith("ValueError: diverged") for r in res.errors.values())
    assert np.isnan(res.Y[bad]).all()
    assert np.array_equal(res.Y[~bad], Ishigami()(X[~bad]))
    assert res.n_chunks_retried > 0


def test_non_finite_outputs_are_failures():
    model = FaultyModel(SobolG(), input_index=1, threshold=0.7, mode="nan")
    X = design(model.distribution, 64, rng=1)
    res = run_trials(model, X)
    bad = model.faulty(X)
    assert res.n_failed == int(bad.sum()) > 0
    assert res.failure_reasons == {"non-finite output": int(bad.sum())}
    assert res.n_chunks_retried == 0


class _WrongShape:
    input_names = ("x1", "x2", "x3")
    output_names = ("y", "z")

    def __call__(self, X):
        return np.zeros((len(X), 1))


def test_wrong_output_shape_fails_every_trial_with_a_reason():
    res = run_trials(_WrongShape(), _design(10))
    assert res.n_failed == 10
    assert "expected (1, 2)" in res.errors[0]


def test_model_setup_runs_once_per_worker_not_per_chunk(tmp_path):
    log = tmp_path / "builds.txt"
    model = ExpensiveSetupModel(Ishigami(), key=f"setup-{tmp_path.name}", log_path=str(log))
    res = run_trials(model, _design(200), workers=2, chunk_size=10)
    pids = log.read_text().split()
    assert res.n_chunks == 20
    assert len(pids) == len(set(pids))  # no process built twice
    assert 1 <= len(pids) <= 2 < res.n_chunks


class _WithoutPrepare:
    """A model seen through the bare protocol: no ``prepare``."""

    def __init__(self, model):
        self.model = model
        self.input_names, self.output_names = model.input_names, model.output_names

    def __call__(self, X):
        return self.model(X)


def test_a_models_set_up_is_not_timed_as_its_trials(tmp_path):
    """prepare() runs before a chunk's clock starts, so a worker's set-up (a batched
    engine's build in a multifidelity pilot) is not charged to its first trials, whose
    wall times give the cost ratios the allocation uses."""
    model = ExpensiveSetupModel(Ishigami(), key=f"timed-{tmp_path.name}", setup_seconds=0.3)
    res = run_trials(model, _design(40), chunk_size=10)
    assert res.ok.all() and res.wall_s.max() < 0.01
    bare = _WithoutPrepare(ExpensiveSetupModel(Ishigami(), key=f"bare-{tmp_path.name}",
                                               setup_seconds=0.3))
    res = run_trials(bare, _design(40), chunk_size=10)
    assert res.wall_s.max() >= 0.3 / 10  # the first chunk carries the set-up


def test_design_must_match_model_inputs():
    with pytest.raises(ValueError, match="shape"):
        run_trials(Ishigami(), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="backend"):
        run_trials(Ishigami(), np.zeros((5, 3)), backend="mpi")


class _InterruptAfter:
    """Raises KeyboardInterrupt (as Ctrl-C would) on the call number ``after``."""

    input_names = ("x1", "x2", "x3")
    output_names = ("y",)

    def __init__(self, after):
        self.after = after
        self.calls = 0

    def __call__(self, X):
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        return Ishigami()(X)


def test_ctrl_c_keeps_finished_chunks_and_reraises(tmp_path):
    X = _design(100)
    path = tmp_path / "run.sqlite"
    led = Ledger(path, definition="ctrl-c", seed=3, input_names=Ishigami().input_names,
                 output_names=("y",))
    with pytest.raises(KeyboardInterrupt) as info:
        run_trials(_InterruptAfter(3), X, chunk_size=10, ledger=led)
    assert isinstance(info.value, TrialsInterrupted)
    partial = info.value.partial
    assert partial.interrupted and partial.n_pending == 70 and partial.n_ok == 30
    assert led.n_trials() == 30
    resumed = run_trials(Ishigami(), X, chunk_size=10, ledger=led)
    led.close()
    assert resumed.n_resumed == 30 and resumed.n_evaluated == 70
    assert np.array_equal(resumed.Y, Ishigami()(X))


def test_progress_bar_never_prints_to_stdout(capsys):
    run_trials(Ishigami(), _design(20), progress=True, chunk_size=5)
    run_trials(Ishigami(), _design(20), progress=False)
    out = capsys.readouterr()
    assert out.out == ""
    assert "20/20" in out.err


def test_results_round_trip_through_strict_json():
    res = run_trials(FaultyModel(Ishigami(), threshold=2.0), _design(50))
    back = TrialResults.from_json(res.to_json())
    assert np.array_equal(back.Y, res.Y, equal_nan=True)
    assert back.errors == res.errors and back.input_names == res.input_names
    assert back.n_failed == res.n_failed > 0


def test_ray_backend_is_optional():
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="ray"):
            run_trials(Ishigami(), _design(4), backend="ray", workers=2)
    else:  # pragma: no cover - ray not installed here
        res = run_trials(Ishigami(), _design(8), backend="ray", workers=2)
        assert np.array_equal(res.Y, Ishigami()(_design(8)))


def _square_or_raise(x):
    if x < 0:
        raise ValueError(f"negative input {x}")
    return {"x": x, "y": np.full(3, x * x)}


def test_map_calls_keeps_the_order_of_the_calls_on_every_backend():
    from uqcat.uq.runner import map_calls

    calls = [(x,) for x in (5.0, 1.0, 4.0, 2.0, 3.0)]
    serial = map_calls(_square_or_raise, calls)
    loky = map_calls(_square_or_raise, calls, workers=2)
    assert [r["x"] for r in serial] == [5.0, 1.0, 4.0, 2.0, 3.0]
    for a, b in zip(serial, loky, strict=True):
        assert a["x"] == b["x"] and np.array_equal(a["y"], b["y"])
    with pytest.raises(ValueError, match="negative input -1"):
        map_calls(_square_or_raise, [(1.0,), (-1.0,)], workers=2)
    with pytest.raises(ValueError, match="unknown backend"):
        map_calls(_square_or_raise, calls, backend="mpi")


class _BlasThreads:
    """Outputs the number of BLAS threads the model sees while it runs."""

    input_names = ("x",)
    output_names = ("blas_threads",)

    def __call__(self, X):
        from threadpoolctl import threadpool_info

        n = max((p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"),
                default=1)
        return np.full((len(X), 1), float(n))


def test_trials_in_the_run_s_own_process_use_one_blas_thread():
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=2, user_api="blas"):  # what the process would use
        if not any(p["user_api"] == "blas" for p in threadpool_info()):
            pytest.skip("no BLAS library loaded")
        res = run_trials(_BlasThreads(), np.zeros((4, 1)), workers=1)
    assert np.all(res.Y == 1.0)


class _Batched:
    """Ishigami that also returns the size of the call each row was evaluated in."""

    preferred_chunk_size = 8

    def __init__(self):
        self.inner = Ishigami()
        self.input_names = self.inner.input_names
        self.output_names = ("y", "call_size")
        self.distribution = self.inner.distribution

    def __call__(self, X):
        y = self.inner(X)[:, 0]
        return np.column_stack([y, np.full(len(X), float(len(X)))])


def test_a_batched_model_gets_its_batch_whatever_the_workers():
    X = _design(60)
    one = run_trials(_Batched(), X)
    two = run_trials(_Batched(), X, workers=2, backend="loky")
    assert one.n_chunks == two.n_chunks == 8  # 7 batches of 8 and one of 4
    assert np.array_equal(one.Y, two.Y)
    assert np.array_equal(one.Y[:, 1], np.r_[np.full(56, 8.0), np.full(4, 4.0)])


def test_loky_workers_outlive_a_long_chunk_of_the_other():
    """An idle loky worker is kept for LOKY_IDLE_TIMEOUT_S, not loky's 300 s: a worker that
    waited for the other's long chunk was ended, restarted and reported as a memory leak."""
    from joblib.externals.loky import reusable_executor

    from uqcat.uq.runner import LOKY_IDLE_TIMEOUT_S

    model = Ishigami()
    run_trials(model, design(model.distribution, 8, rng=1), workers=2)
    assert LOKY_IDLE_TIMEOUT_S >= 1800
    assert reusable_executor._executor._timeout == LOKY_IDLE_TIMEOUT_S


class _GrowingModel:
    """Returns its worker's process id; from its second call on, the worker caches 400 MB
    more (:func:`uqcat.worker_cache`), as a worker that goes on to a second model does."""

    input_names = ("x",)
    output_names = ("pid",)

    def __call__(self, X):
        import os
        import time

        from uqcat.worker_cache import worker_cache

        calls = worker_cache("growing-model-calls", lambda: [0])
        calls[0] += 1
        if calls[0] >= 2:
            worker_cache("growing-model-second", lambda: np.ones(50_000_000))
        time.sleep(0.3)  # loky looks at a worker's memory at most once a second
        return np.full((len(X), 1), float(os.getpid()))


def test_a_worker_that_caches_more_models_is_not_ended_as_leaking():
    """loky ends a worker that grew by 300 MB since its first task; the runner allows
    LOKY_MEMORY_GROWTH_BYTES, so the same two workers run every chunk."""
    X = np.zeros((40, 1))
    res = run_trials(_GrowingModel(), X, workers=2, chunk_size=1)
    assert res.n_ok == 40
    assert len(set(res.Y[:, 0])) <= 2
