"""Multifidelity Monte Carlo studies end to end: an analytic model ensemble with known answers
(pilot, allocation, several low-fidelity models) and one small catenary with a coarse model;
the summary's estimates are those of uqcat.uq.multifidelity on the ledgers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import CATENARY_FILE, PANTOGRAPH_FILE

from uqcat.cli import main

CATENARY, PANTOGRAPH = CATENARY_FILE.as_posix(), PANTOGRAPH_FILE.as_posix()

ANALYTIC = """
[study]
name = "mono-mf"
seed = 3
[model]
kind = "monomial"
power = 5
sleep_s = 0.004
[analysis]
method = "monte_carlo"
trials = 30
[analysis.multifidelity]
estimator = "mfmc"
pilot = 20
resamples = 200
[analysis.multifidelity.models.x4]
power = 4
sleep_s = 0.0004
[analysis.multifidelity.models.x3]
power = 3
trials = 400
[analysis.multifidelity.exceedance]
y = 0.5
[outputs]
coverage = [0.9]
[report]
figures = false
"""

CATENARY_STUDY = f"""
[study]
name = "small-mf"
seed = 8
[model]
catenary = "{CATENARY}"
pantograph = "{PANTOGRAPH}"
n_spans = 3
[operation]
speed_kmh = 300
uplift_n = 168.47
[errors]
dropper_length = 6.6e-3
support_height = 0.02
[analysis]
method = "monte_carlo"
trials = 6
[analysis.multifidelity.models.coarse]
trials = 14
element_length_m = 1.2
dt_s = 2e-3
[analysis.multifidelity.models.batched]
kind = "batched"
trials = 14
[report]
spectra_trials = 0
figures = false
[execution]
workers = 2
"""


def _run(tmp_path_factory, name, text):
    tmp = tmp_path_factory.mktemp(name)
    study = tmp / f"{name}.toml"
    study.write_text(text)
    out = tmp / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    return study, out


@pytest.fixture(scope="module")
def analytic(tmp_path_factory):
    return _run(tmp_path_factory, "mono", ANALYTIC)


@pytest.fixture(scope="module")
def catenary(tmp_path_factory):
    return _run(tmp_path_factory, "cat", CATENARY_STUDY)


def _ledgers(out, names):
    from uqcat.uq.ledger import read_ledger

    return [read_ledger(out / f"ledger-p000-{p}.sqlite") for p in names]


def test_the_pilot_allocates_and_every_model_shares_the_design(analytic):
    from uqcat.study.multifidelity import paired
    from uqcat.uq.multifidelity import allocate

    _, out = analytic
    hi, x4, x3 = _ledgers(out, ["mc", "mflo-x4", "mflo-x3"])
    assert hi.n_trials == 30 and x3.n_trials == 400  # a fixed model keeps its trials
    assert json.loads(hi.metadata["mf_allocation"])["models"] == ["x3", "x4"]
    assert np.array_equal(x4.X[:30], hi.X) and np.array_equal(x3.X[:30], hi.X)
    assert np.allclose(x4.Y[:30], hi.X**4) and np.allclose(hi.Y, hi.X**5)
    # the allocation is the optimiser's on the pilot's 20 pairs and measured costs
    stored = json.loads(hi.metadata["mf_allocation"])
    pilot = paired([hi, x3, x4], "y", 20)
    again = allocate([pilot], stored["pilot_cost_ratios"], n_hi=30, max_ratio=100)
    assert stored["n"][2] == again.n[2] == x4.n_trials
    # x^4 is cheaper than x^5 (sleeps of 0.4 ms and 4 ms) and correlates at 0.995: worth
    # more runs than the exact model's
    assert stored["pilot_cost_ratios"][1] < 0.5 and x4.n_trials > 30


def test_the_summary_holds_estimates_with_errors(analytic):
    from uqcat.uq.analytic import Monomial
    from uqcat.uq.multifidelity import mf_estimate

    _, out = analytic
    s = json.loads((out / "summary.json").read_text())
    p = s["points"][0]
    b = p["outputs"]["y"]["multifidelity"]
    hi, x4, x3 = _ledgers(out, ["mc", "mflo-x4", "mflo-x3"])
    assert [m["name"] for m in b["models"]] == ["x3", "x4"]  # sorted by name
    assert [m["n"] for m in b["models"]] == [400, x4.n_trials]
    w = [float(np.mean(d.wall_s)) / float(np.mean(hi.wall_s)) for d in (x3, x4)]
    assert [m["cost_ratio"] for m in b["models"]] == pytest.approx(w)
    assert b["models"][1]["rho"] == pytest.approx(np.corrcoef(hi.Y[:, 0], x4.Y[:30, 0])[0, 1])
    assert b["cost_exact_equivalents"] == pytest.approx(
        30 + 400 * w[0] + x4.n_trials * w[1])
    truth = Monomial(5)
    ys = [hi.Y[:, 0], x3.Y[:, 0], x4.Y[:, 0]]
    for statistic, exact in (("mean", truth.mean()), ("std", truth.std())):
        r = mf_estimate(ys, statistic=statistic)
        block = b[statistic]
        assert block["estimate"] == pytest.approx(r.estimate, rel=1e-12)
        assert block["std_error"] == pytest.approx(r.std_error, rel=1e-12)
        assert block["equivalent_hi_trials"] > 3 * 30  # the low-fidelity models pay
        assert block["hi_only"] == pytest.approx(p["outputs"]["y"][statistic])
        assert abs(block["estimate"] - exact) < 4 * block["std_error"]
    prob = b["probability"]
    assert prob["threshold"] == 0.5
    assert abs(prob["estimate"] - float(truth.exceedance(0.5))) < 4 * prob["std_error"]
    cov = b["coverage"]["0.9"]
    assert cov["high"]["method"] == "bootstrap"
    assert cov["low"]["estimate"] < cov["high"]["estimate"]
    assert abs(cov["high"]["estimate"] - float(truth.quantile(0.95))) < 4 * cov["high"][
        "std_error"]
    assert np.isfinite(cov["lambda_percent"]["estimate"])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Multifidelity estimates" in html and "worth exact trials" in html
    assert "These are the exact trials' alone" in html  # Table 4 says whose it is
    worth = b["mean"]["equivalent_hi_trials"]
    assert f">{round(worth):,}</td>" in html  # a count, not 1.2e+04


def test_check_counts_the_allocation_as_an_upper_bound(analytic, capsys):
    study, _ = analytic
    assert main(["check", str(study)]) == 0
    text = capsys.readouterr().out
    assert "mflo-x4 3000" in text and "mflo-x3 400" in text and "at most" in text


def test_a_given_cost_ratio_makes_the_allocation(tmp_path_factory, capsys):
    """The allocation uses a model's given cost ratio instead of the pilot's measured one,
    and records both; check counts the model at it; a bad value names the key."""
    from uqcat.study import StudyError, estimate_cost, load_study
    from uqcat.study.multifidelity import paired
    from uqcat.uq.multifidelity import allocate

    text = ANALYTIC.replace("sleep_s = 0.0004", "sleep_s = 0.0004\ncost_ratio = 0.25")
    study, out = _run(tmp_path_factory, "given", text)
    hi, x3, x4 = _ledgers(out, ["mc", "mflo-x3", "mflo-x4"])
    stored = json.loads(hi.metadata["mf_allocation"])
    assert stored["models"] == ["x3", "x4"]
    # the pilot's measurement is recorded beside it: about 0.1 on an idle machine (x4 sleeps a
    # tenth of the exact model's time a trial), higher under load, below 1 (the per-trial
    # overhead is common to both)
    assert stored["cost_ratios"][1] == 0.25 and 0 < stored["pilot_cost_ratios"][1] < 1
    assert stored["cost_ratios"][0] == stored["pilot_cost_ratios"][0]  # x3: measured
    again = allocate([paired([hi, x3, x4], "y", 20)], stored["cost_ratios"], n_hi=30,
                     max_ratio=100)
    assert again.used[1] and stored["n"][2] == again.n[2] == x4.n_trials
    # the given ratio decides: a tenth of it allocates more of x4
    cheaper = allocate([paired([hi, x3, x4], "y", 20)], [stored["cost_ratios"][0], 0.025],
                       n_hi=30, max_ratio=100)
    assert cheaper.n[2] > x4.n_trials
    assert estimate_cost(load_study(study)).weights["mflo-x4"] == 0.25
    capsys.readouterr()
    bad = study.with_name("bad.toml")
    bad.write_text(text.replace("cost_ratio = 0.25", "cost_ratio = -1"))
    with pytest.raises(StudyError, match=r"bad\.toml.*models\.x4\.cost_ratio.*-1"):
        load_study(bad)


def test_a_coarse_and_a_batched_catenary_as_control_variates(catenary):
    from uqcat.uq.multifidelity import mf_estimate

    study, out = catenary
    hi, bat, lo = _ledgers(out, ["mc", "mflo-batched", "mflo-coarse"])
    assert hi.n_trials == 6 and lo.n_trials == bat.n_trials == 14
    assert np.array_equal(lo.X[:6], hi.X) and np.array_equal(bat.X, lo.X)  # same catenaries
    assert not np.array_equal(lo.Y[:6], hi.Y)  # by other models
    assert not np.array_equal(bat.Y[:6], hi.Y)
    j = list(hi.output_names).index("dz_max_mm")
    assert np.corrcoef(hi.Y[:, j], lo.Y[:6, j])[0, 1] > 0.9
    # the batched engine follows the exact solver from trial to trial (docs/fast.md)
    for name in ("nu", "dz_max_mm", "f_max_n"):
        k = list(hi.output_names).index(name)
        assert np.corrcoef(hi.Y[:, k], bat.Y[:6, k])[0, 1] > 0.98, name
    s = json.loads((out / "summary.json").read_text())
    assert s["n_trials"] == 6 + 14 + 14
    p = s["points"][0]
    for name in ("nu", "dz_max_mm"):
        b = p["outputs"][name]["multifidelity"]
        assert [(m["name"], m["n"]) for m in b["models"]] == [("batched", 14), ("coarse", 14)]
        assert all(0 < m["cost_ratio"] < 1 for m in b["models"])  # measured in this run
        k = list(hi.output_names).index(name)
        r = mf_estimate([hi.Y[:, k], bat.Y[:, k], lo.Y[:, k]], statistic="mean")
        assert b["mean"]["estimate"] == pytest.approx(r.estimate, rel=1e-12)
    # t_cl is zero in every trial: the probability of contact loss from the exact trials
    prob = p["outputs"]["t_cl_percent"]["multifidelity"]["probability"]
    assert prob["estimate"] == 0 and prob["method"] == "exact-only"
    assert s["definition"]["analysis"]["multifidelity"]["models"] == {
        "coarse": {"kind": "coarse", "trials": 14, "element_length_m": 1.2, "dt_s": 2e-3},
        "batched": {"kind": "batched", "trials": 14}}
    assert main(["check", str(study)]) == 0


def test_a_pilot_within_one_batch_goes_out_in_two_chunks():
    """A batched model's pilot is split so that two workers share it, by the pilot's size
    alone (the outputs must not depend on the workers)."""
    from types import SimpleNamespace

    from uqcat.study.multifidelity import pilot_chunk_size

    batched = SimpleNamespace(preferred_chunk_size=64)
    assert pilot_chunk_size(batched, 64) == 32
    assert pilot_chunk_size(batched, 30) == 15
    assert pilot_chunk_size(batched, 31) == 16
    assert pilot_chunk_size(batched, 100) is None  # two batches already
    assert pilot_chunk_size(SimpleNamespace(), 64) is None  # a model of one row per call
    assert pilot_chunk_size(SimpleNamespace(preferred_chunk_size=None), 64) is None


def test_a_batched_models_allocation_fills_its_last_batch():
    """The trials after the pilot go out in whole batches (a partial one costs about as
    much), up to the allocation's cap; a model of one row per call keeps its allocation."""
    from pathlib import Path

    from uqcat.study import load_study, with_trials
    from uqcat.study.cost import predicted_allocation
    from uqcat.study.multifidelity import fill_batches

    assert fill_batches(121, 30, 64, 1500) == 158  # 30 + 64 + 64
    assert fill_batches(158, 30, 64, 1500) == 158
    assert fill_batches(1499, 30, 64, 1500) == 1500  # 1502 would pass the cap
    assert fill_batches(1600, 30, 64, 1500) == 1600  # never fewer than allocated
    assert fill_batches(30, 30, 64, 1500) == 30  # the pilot alone
    assert fill_batches(121, 30, None, 1500) == fill_batches(121, 30, 1, 1500) == 121
    root = Path(__file__).resolve().parents[2]
    study = load_study(root / "studies" / "combined-multifidelity.toml")
    sizes = predicted_allocation(with_trials(study, 30))
    assert (sizes["batched"] - 30) % 64 == 0 and sizes["batched-coarse"] == 1500
