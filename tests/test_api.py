"""The top-level names, and a study run from Python rather than from the command line."""

import json
from pathlib import Path

import pytest

import uqcat

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", uqcat.__all__)
def test_every_exported_name_resolves(name):
    assert getattr(uqcat, name) is not None


def test_a_study_from_python(tmp_path):
    study = uqcat.load_study(ROOT / "studies" / "ishigami-sobol.toml")
    run = uqcat.run_study(study, tmp_path / "out", workers=1)
    assert run.n_failed == 0 and run.n_trials == 1024 * 5
    summary = uqcat.summarize(tmp_path / "out")
    assert summary == json.loads((tmp_path / "out" / "summary.json").read_text())
    first = summary["points"][0]["outputs"]["y"]["sobol"]["first"]
    # Ishigami, a = 7, b = 0.1: S1 = 0.314, S2 = 0.442, S3 = 0 (closed form)
    assert first["x1"] == pytest.approx(0.314, abs=0.08)
    assert first["x2"] == pytest.approx(0.442, abs=0.08)
    assert abs(first["x3"]) < 0.08
