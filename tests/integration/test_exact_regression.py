"""The exact solver's outputs pinned: the nominal benchmark and three installed catenaries.

``tests/data/exact_outputs.json`` holds every output of the 20-span benchmark at 300 km/h
(offline-online, 1 ms) and of three installed catenaries of scenario (d) (dropper length and
support height errors, the paper's sigmas), as computed by the numpy Online loop before
the loop was compiled. Any later change of an output beyond 1e-10 relative, by a faster
kernel, a refactoring or a changed default, fails here; a deliberate change of the model
regenerates the file (``benchmarks/exact_outputs.py``) and says why in its commit.

The nominal run's check is in ``test_benchmark_nominal.py`` beside Table 3's, so that one
test worker simulates the nominal benchmark for both.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from uqcat.model.installed_catenary import InstalledCatenaryModel

DATA = json.loads((Path(__file__).parents[1] / "data" / "exact_outputs.json").read_text())
RTOL = 1e-10


def assert_outputs_equal(got: dict, expected: dict) -> None:
    assert set(expected) <= set(got)
    bad = {k: (got[k], v) for k, v in expected.items()
           if not abs(got[k] - v) <= RTOL * max(abs(v), 1e-300)}
    assert not bad, f"outputs moved beyond {RTOL:g} relative: {bad}"


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(len(DATA["installed"])))
def test_installed_trial_outputs_unchanged(trial, benchmark_catenary, pantograph_model):
    model = InstalledCatenaryModel(benchmark_catenary, pantograph_model,
                                   errors=DATA["errors"], speed_kmh=300, uplift_n=168.47)
    case = DATA["installed"][trial]
    out = model.evaluate_one(np.asarray(case["x"]))
    assert_outputs_equal(out, case["outputs"])
