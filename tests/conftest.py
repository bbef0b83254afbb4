"""Shared fixtures: the benchmark model files and small catenaries built from them."""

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
def nominal_benchmark_run(benchmark_catenary, pantograph_model):
    """The nominal 20-span benchmark at 300 km/h (168.47 N), simulated once per session."""
    from uqcat.model.simulation import simulate

    return simulate(benchmark_catenary, pantograph_model, speed_kmh=300, uplift_n=168.47)
