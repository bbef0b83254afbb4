"""Shared fixtures: the benchmark model files and small catenaries built from them."""

from pathlib import Path

import pytest

from uqcat.catenary.spec import vary
from uqcat.model.files import load_catenary

ROOT = Path(__file__).resolve().parents[1]
CATENARY_FILE = ROOT / "models" / "catenary" / "benchmark.toml"
PANTOGRAPH_FILE = ROOT / "models" / "pantograph" / "benchmark.toml"


# The files whose tests take longest (20-span runs), first in the order of collection: with
# pytest-xdist's --dist loadfile the workers take whole files in that order, so the long ones
# run side by side at the start and the short ones fill in at the end.
LONGEST_FIRST = (
    "integration/test_exact_regression.py",
    "integration/test_benchmark_nominal.py",
    "verification/test_installation.py",
    "integration/test_simulate.py",
    "integration/test_report_study.py",
    "integration/test_multifidelity_study.py",
    "integration/test_sobol_study.py",
    "integration/test_model.py",
    "integration/test_faults.py",
    "integration/test_cli_study.py",
)


def pytest_collection_modifyitems(config, items):
    """Put the files of ``LONGEST_FIRST`` first, in its order (stable otherwise)."""
    tests = ROOT / "tests"

    def rank(item):
        try:
            path = item.path.relative_to(tests).as_posix()
        except ValueError:
            return len(LONGEST_FIRST)
        return LONGEST_FIRST.index(path) if path in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)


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
    """The nominal 20-span benchmark at 300 km/h (168.47 N), simulated once per session.

    Only ``test_benchmark_nominal.py`` uses it, so under pytest-xdist's ``--dist loadfile``
    one worker simulates it.
    """
    from uqcat.model.simulation import simulate

    return simulate(benchmark_catenary, pantograph_model, speed_kmh=300, uplift_n=168.47)
