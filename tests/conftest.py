"""Shared fixtures: the benchmark model files and small catenaries built from them."""

import fcntl
import os
import pickle
from pathlib import Path

import pytest

from uqcat.catenary.spec import vary
from uqcat.model.files import load_catenary

ROOT = Path(__file__).resolve().parents[1]
CATENARY_FILE = ROOT / "models" / "catenary" / "benchmark.toml"
PANTOGRAPH_FILE = ROOT / "models" / "pantograph" / "benchmark.toml"


@pytest.fixture(scope="session")
def benchmark_catenary():
    """The 20-span benchmark catenary of models/catenary/benchmark.toml."""
    return load_catenary(CATENARY_FILE)


@pytest.fixture(scope="session")
def small_catenary(benchmark_catenary):
    """The benchmark catenary cut to 4 spans, for tests that would be slow on 20."""
    return vary(benchmark_catenary, n_spans=4)


@pytest.fixture(scope="session")
def pantograph_model():
    """The benchmark pantograph of models/pantograph/benchmark.toml."""
    from uqcat.model.files import load_pantograph

    return load_pantograph(PANTOGRAPH_FILE)


@pytest.fixture(scope="session")
def nominal_benchmark_run(benchmark_catenary, pantograph_model, tmp_path_factory):
    """The nominal 20-span benchmark at 300 km/h (168.47 N), simulated once per session.

    Under pytest-xdist the workers share one run: the first to need it simulates it under a
    file lock in the session's common temporary folder, the others read it from there.
    """
    from uqcat.model.simulation import simulate

    def run():
        return simulate(benchmark_catenary, pantograph_model, speed_kmh=300, uplift_n=168.47)

    if "PYTEST_XDIST_WORKER" not in os.environ:
        return run()
    shared = tmp_path_factory.getbasetemp().parent
    path = shared / "nominal_benchmark_run.pickle"
    with open(shared / "nominal_benchmark_run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        result = run()
        path.write_bytes(pickle.dumps(result))
        return result
