"""The nominal 20-span benchmark at 300 km/h against the paper's Table 3 and Eq. 9.

Only what the model meets is asserted here; docs/validation.md records every output against
Table 3, including nu and dz_max, which the benchmark data as given do not reach.
"""

import pytest
from test_exact_regression import DATA, assert_outputs_equal

from uqcat.model.simulation import target_mean_force

TABLE3 = {"nu": 0.2589, "dz_max_mm": 50.22, "f_max_n": 256.24}  # the paper, Table 3


@pytest.fixture(scope="module")
def nominal(nominal_benchmark_run):
    return nominal_benchmark_run


def test_mean_contact_force_meets_eq9(nominal):
    assert nominal.metrics["f_mean_n"] == pytest.approx(target_mean_force(300), rel=0.02)


def test_no_contact_loss_and_level_steady_arms(nominal):
    assert nominal.metrics["t_cl_percent"] == 0.0
    assert nominal.metrics["ss_max_permille"] == pytest.approx(0.0, abs=1e-9)
    assert nominal.metrics["dss_max_permille"] == pytest.approx(0.0, abs=1e-9)


def test_largest_force_within_ten_percent_of_table3(nominal):
    assert nominal.metrics["f_max_n"] == pytest.approx(TABLE3["f_max_n"], rel=0.10)


def test_outputs_are_plausible(nominal):
    # EN 50318 plausibility band at 300 km/h (benchmark-data.md): statistical maximum
    # 210-230 N for its reference model; the benchmark catenary sits near it
    m = nominal.metrics
    assert 0.15 < m["nu"] < 0.35
    assert 30.0 < m["dz_max_mm"] < 120.0
    assert m["f_stat_min_n"] > 0.0


@pytest.mark.slow
def test_nominal_benchmark_outputs_unchanged(nominal):
    """Every output of the nominal run pinned at 1e-10 (``tests/data/exact_outputs.json``;
    the installed trials are in ``test_exact_regression.py``)."""
    assert_outputs_equal(nominal.metrics, DATA["nominal"])
