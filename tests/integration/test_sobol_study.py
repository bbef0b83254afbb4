"""Catenary Sobol' studies: every combination of groupings through the study, its summary and
its report, with cheap stand-ins for the catenary (same inputs, analytic outputs), and a
reduced run of the real catenary with the multifidelity estimator."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_report_study import check_page, chromium

from uqcat.model.error_space import OUTPUTS
from uqcat.study import definition, execution, load_study, run_study

ROOT = Path(__file__).resolve().parents[2]
CATENARY = (ROOT / "models" / "catenary" / "benchmark.toml").as_posix()
PANTOGRAPH = (ROOT / "models" / "pantograph" / "benchmark.toml").as_posix()
GROUPINGS = ("type", "dropper", "span")
NAMES = ["nu", "t_cl_percent", "dz_max_mm", "f_max_n"]


def study_text(groups: list[str], *, samples: int = 4, n_spans: int = 4, mf: str = "",
               figures: bool = False, extra_model: str = "") -> str:
    return f"""
[study]
name = "sobol-{'-'.join(groups)}"
seed = 3
[model]
catenary = "{CATENARY}"
pantograph = "{PANTOGRAPH}"
n_spans = {n_spans}
{extra_model}
[operation]
speed_kmh = 300
uplift_n = 168.47
[errors]
dropper_length = 6.6e-3
dropper_spacing = 0.02
support_height = 0.02
[analysis]
method = "sobol"
samples = {samples}
groups = {json.dumps(groups)}
resamples = 100
{mf}
[outputs]
names = {json.dumps(NAMES)}
[report]
figures = {str(figures).lower()}
spectra_trials = 0
"""


@dataclass(eq=False)
class CheapCatenary:
    """The inputs of a catenary model with analytic outputs: nu, dz and F from a weighted sum
    of the errors by type and span, t_cl always 0 (as in the paper's runs)."""

    model: Any
    scale: float = 1.0

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.model.input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        return OUTPUTS

    @property
    def space(self) -> Any:
        return self.model.space

    @property
    def distribution(self) -> Any:
        return self.model.distribution

    def __call__(self, X: np.ndarray) -> np.ndarray:
        sp = self.model.space
        w = np.where(np.array([k.startswith("dropper_length") for k in sp.kinds]), 150.0,
                     np.where(np.array([k.startswith("dropper_spacing") for k in sp.kinds]),
                              4.0, 10.0)) * (1 + (sp.span == 2))
        lin = X @ w
        Y = np.zeros((len(X), len(OUTPUTS)))
        Y[:, OUTPUTS.index("nu")] = 0.2 + self.scale * lin + 0.1 * lin**2 * self.scale**2
        Y[:, OUTPUTS.index("dz_max_mm")] = 60 + 100 * X[:, 0] * X[:, -1] + lin
        Y[:, OUTPUTS.index("f_max_n")] = 250 + 20 * self.scale * lin
        return Y  # t_cl_percent and the others: 0 in every trial


def fake_spectra(study, point, model, X, n_trials, **execution_kw):
    return {"nominal": {n: 0.0 for n in OUTPUTS},
            "spectra": {"frequency_hz": [0.0, 1.0], "nominal": [0.0, 0.0], "trials": [],
                        "span_pass_hz": 1.5, "span_length_m": 55.0, "window_m": [55.0, 165.0],
                        "filter_hz": 20.0}}


@pytest.fixture
def cheap(monkeypatch):
    real = definition.Study.build_model

    def build(self, point, *, fidelity="high"):  # the low-fidelity one: a perturbed copy
        return CheapCatenary(real(self, point), scale=1.0 if fidelity == "high" else 0.9)

    monkeypatch.setattr(definition.Study, "build_model", build)
    monkeypatch.setattr(execution, "_spectra", fake_spectra)


COMBOS = [list(c) for r in (1, 2, 3) for c in itertools.combinations(GROUPINGS, r)]


@pytest.mark.parametrize("groups", COMBOS, ids=["+".join(c) for c in COMBOS])
def test_every_combination_of_groupings_summarises(tmp_path, cheap, groups):
    path = tmp_path / "s.toml"
    path.write_text(study_text(groups))
    run = run_study(load_study(path), tmp_path / "out")
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    factors = {"type": {"dropper_length", "dropper_spacing", "support_height"},
               "dropper": {f"dropper={d}" for d in range(1, 10)} | {"support"},
               "span": {f"span={k}" for k in range(1, 5)}}
    steps = {g: len(factors[g]) + 2 for g in GROUPINGS}
    assert run.n_trials == s["n_trials"] == sum(4 * steps[g] for g in groups)
    for name in NAMES:
        o = s["points"][0]["outputs"][name]
        assert list(o["sobol_by"]) == groups
        for g in groups:
            block = o["sobol_by"][g]
            assert set(block["first"]) == set(block["total_conf"]) == factors[g]
            assert block["estimator"].startswith("saltelli2010-jansen1999")
            assert block["n_base"] == 4 and block["n_evaluations"] == 4 * steps[g]
            assert block["constant"] is (name == "t_cl_percent")
        merged = o["sobol"]
        assert set(merged["first"]) == set().union(*(factors[g] for g in groups))
        assert merged["n_evaluations"] == sum(4 * steps[g] for g in groups)
    # an output constant over the trials: no indices (None), a sentence in the report
    tcl = s["points"][0]["outputs"]["t_cl_percent"]["sobol_by"][groups[0]]
    assert all(v is None for v in tcl["first"].values())
    html = (tmp_path / "out" / "report.html").read_text()
    assert "is 0 in every one of the" in html


def test_multifidelity_study_with_every_grouping(tmp_path, cheap):
    path = tmp_path / "s.toml"
    mf = "[analysis.multifidelity]\nsamples = 64\nelement_length_m = 1.2\n"
    path.write_text(study_text(list(GROUPINGS), samples=16, mf=mf, figures=True))
    study = load_study(path)
    assert study.analysis.multifidelity["models"] == {"coarse": {
        "kind": "coarse", "samples": 64, "element_length_m": 1.2, "dt_s": None}}
    from uqcat.study.cost import estimate_cost, runs_per_point

    parts = runs_per_point(study)
    assert parts["sobol-type"] == 16 * 5 and parts["sobollo-type"] == 64 * 5
    assert parts["sobollo-dropper"] == 64 * 12 and parts["sobollo-span"] == 64 * 6
    est = estimate_cost(study)
    assert 0 < est.weights["sobollo-span"] < 1
    run_study(study, tmp_path / "out")
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    o = s["points"][0]["outputs"]["nu"]
    for g in GROUPINGS:
        b = o["sobol_by"][g]
        assert b["estimator"].startswith("multifidelity control variate")
        assert (b["n_base"], b["n_base_lo"]) == (16, 64)
        assert b["low_fidelity"] == {"name": "coarse", "kind": "coarse", "samples": 64,
                                     "element_length_m": 1.2}
        assert 0.9 < b["rho"] <= 1.0
        assert set(b["first_hi"]) == set(b["first"])
    # the cheap model's runs are in their own ledgers, on the same design rows
    from uqcat.uq.ledger import read_ledger

    hi = read_ledger(tmp_path / "out" / "ledger-p000-sobol-span.sqlite")
    lo = read_ledger(tmp_path / "out" / "ledger-p000-sobollo-span.sqlite")
    assert np.array_equal(lo.X[: hi.n_trials], hi.X)
    # each ledger keeps the plan its design was drawn with, which the summary reads back
    from uqcat.uq.sobol import SobolPlan

    plan_hi = SobolPlan.from_dict(json.loads(hi.metadata["sobol_plan"]))
    plan_lo = SobolPlan.from_dict(json.loads(lo.metadata["sobol_plan"]))
    assert (plan_hi.n_base, plan_lo.n_base) == (16, 64)
    assert plan_hi.factors == plan_lo.factors == tuple(f"span={k}" for k in range(1, 5))
    assert plan_hi.n_rows == hi.n_trials and len(plan_hi.groups) == len(hi.input_names)
    # and the error space it sampled: names, groupings, laws
    space = json.loads(hi.metadata["error_space"])
    assert space["names"] == list(hi.input_names)
    assert tuple(space["groups"]["span"]) == plan_hi.groups
    assert set(space["distributions"]) == {"dropper_length", "dropper_spacing",
                                           "support_height"}
    figures = {f.stem for f in (tmp_path / "out" / "figures").glob("*.png")}
    assert {"sobol-p000-nu", "sobol-span-p000-nu"} <= figures
    assert not any(f.startswith("pdf-p000-t_cl") for f in figures)
    # headless Chromium: every figure decodes, the page raises no error
    assert check_page(tmp_path / "out") == len(figures)
    html = (tmp_path / "out" / "report.html").read_text()
    assert "outside the measurement window no span" in html and "dominate" in html
    assert "no variance to share out" in html
    if chromium() is None:
        pytest.skip("rendered without Chromium (apt-get install chromium)")


def test_base_samples_by_grouping(tmp_path, cheap):
    """``samples`` as a table: each grouping its own base samples, the exact model's and the
    low-fidelity model's, through the plan, the run, the summary and the report."""
    path = tmp_path / "s.toml"
    mf = ("[analysis.multifidelity]\nsamples = {type = 40, dropper = 12, span = 8}\n"
          "element_length_m = 1.2\n")
    path.write_text(study_text(list(GROUPINGS), mf=mf, figures=True).replace(
        "samples = 4", "samples = {type = 10, dropper = 6, span = 4}"))
    study = load_study(path)
    assert study.analysis.samples == {"type": 10, "dropper": 6, "span": 4}
    from uqcat.study.cost import runs_per_point

    parts = runs_per_point(study)
    assert (parts["sobol-type"], parts["sobol-dropper"], parts["sobol-span"]) == (
        10 * 5, 6 * 12, 4 * 6)
    assert (parts["sobollo-type"], parts["sobollo-dropper"], parts["sobollo-span"]) == (
        40 * 5, 12 * 12, 8 * 6)
    run_study(study, tmp_path / "out")
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["definition"]["analysis"]["samples"] == {"type": 10, "dropper": 6, "span": 4}
    o = s["points"][0]["outputs"]["nu"]
    assert [(o["sobol_by"][g]["n_base"], o["sobol_by"][g]["n_base_lo"])
            for g in GROUPINGS] == [(10, 40), (6, 12), (4, 8)]
    html = (tmp_path / "out" / "report.html").read_text()
    assert "N = 10 (type), 6 (dropper), 4 (span) base samples" in html
    assert "M = 40 (type), 12 (dropper), 8 (span)" in html
    # --trials: every grouping's exact base samples, at most the partner's fewest
    assert definition.with_trials(study, 8).analysis.samples == 8
    with pytest.raises(definition.StudyError, match="--trials: 9 exceeds the 8 base samples"):
        definition.with_trials(study, 9)


def test_a_batched_partner_leaves_the_spacing_errors_out(tmp_path):
    """The batched engine cannot move droppers: as the low-fidelity partner of a study with
    spacing errors it runs every installed catenary with its droppers at their nominal
    places (``spacing = "nominal"``), and only so."""
    path = tmp_path / "s.toml"
    mf = ('[analysis.multifidelity.models.lo]\nkind = "batched"\nsamples = 8\n'
          'spacing = "nominal"\n')
    path.write_text(study_text(["type"], samples=4, n_spans=3, mf=mf))
    study = load_study(path)
    hi = study.build_model(study.points[0])
    lo = study.build_model(study.points[0], fidelity="lo")
    assert (hi.solver, hi.spacing, lo.solver, lo.spacing) == (
        "offline-online", "moved", "batched", "nominal")
    x = np.asarray(hi.distribution.sample(1, seed=2)).ravel()
    assert np.any(hi.deviations(x).dropper_spacing != 0)
    d = lo.deviations(x)
    assert np.all(d.dropper_spacing == 0)
    np.testing.assert_array_equal(d.dropper_length, hi.deviations(x).dropper_length)
    np.testing.assert_array_equal(d.steady_arm, hi.deviations(x).steady_arm)
    path.write_text(study_text(["type"], samples=4, n_spans=3,
                               mf=mf.replace('spacing = "nominal"\n', "")))
    with pytest.raises(definition.StudyError, match=r"models\.lo\.kind: 'batched' keeps the "
                                                    r"nominal mesh.*spacing = 'nominal'"):
        load_study(path)
    import dataclasses

    with pytest.raises(ValueError, match="spacing = 'nominal'"):
        dataclasses.replace(lo, spacing="moved")


def test_a_reduced_study_on_its_batched_partner(tmp_path):
    """The real catenary (3 spans, 1.2 m, 2 ms) with the batched engine as the partner: its
    rows that differ from the base row in the spacing errors alone give the base row's
    outputs, to the last bit (the droppers stay where they were)."""
    path = tmp_path / "s.toml"
    mf = ('[analysis.multifidelity.models.lo]\nkind = "batched"\nsamples = 4\n'
          'spacing = "nominal"\n')
    path.write_text(study_text(["type"], samples=3, n_spans=3, mf=mf,
                               extra_model="element_length_m = 1.2\ndt_s = 0.002"))
    out = tmp_path / "out"
    run = run_study(load_study(path), out, workers=1)
    assert run.n_failed == 0 and run.n_trials == 3 * 5 + 4 * 5
    from uqcat.uq.ledger import read_ledger
    from uqcat.uq.sobol import SobolPlan

    lo = read_ledger(out / "ledger-p000-sobollo-type.sqlite")
    plan = SobolPlan.from_dict(json.loads(lo.metadata["sobol_plan"]))
    g = 1 + plan.factors.index("dropper_spacing")  # its A_B row after the A row
    Y = lo.Y.reshape(4, plan.step, -1)
    np.testing.assert_array_equal(Y[:, g], Y[:, 0])
    assert not np.array_equal(Y[:, 1], Y[:, 0])  # the dropper lengths do move it
    hi = read_ledger(out / "ledger-p000-sobol-type.sqlite").Y.reshape(3, plan.step, -1)
    assert not np.array_equal(hi[:, g], hi[:, 0])  # the exact runs move the droppers
    b = json.loads((out / "summary.json").read_text())["points"][0]["outputs"]["nu"][
        "sobol_by"]["type"]
    assert (b["n_base"], b["n_base_lo"]) == (3, 4)
    assert "Janon" in b["estimator"]


def test_a_second_order_multifidelity_study_is_refused(tmp_path):
    path = tmp_path / "s.toml"
    mf = "second_order = true\n[analysis.multifidelity]\nsamples = 16\ndt_s = 0.002\n"
    path.write_text(study_text(["type"], mf=mf))
    with pytest.raises(definition.StudyError, match="second_order"):
        load_study(path)


def test_reduced_catenary_sobol_study(tmp_path):
    """The real catenary, reduced: 3 spans on a coarse mesh, 2 base samples, groups by type
    and by span (20 exact runs); and the coarser model a multifidelity study would run."""
    path = tmp_path / "s.toml"
    path.write_text(study_text(["type", "span"], samples=2, n_spans=3, figures=True,
                               extra_model="element_length_m = 1.2\ndt_s = 0.002"))
    out = tmp_path / "out"
    run = run_study(load_study(path), out, workers=2)
    assert run.n_failed == 0 and run.n_trials == 2 * 5 * 2
    s = json.loads((out / "summary.json").read_text())
    p = s["points"][0]
    assert set(p["nominal"]) == set(NAMES)
    for name in NAMES:
        o = p["outputs"][name]
        assert list(o["sobol_by"]) == ["type", "span"]
        for g, factors in (("type", {"dropper_length", "dropper_spacing", "support_height"}),
                           ("span", {"span=1", "span=2", "span=3"})):
            b = o["sobol_by"][g]
            assert set(b["first"]) == set(b["total"]) == set(b["total_conf"]) == factors
            assert b["n_base"] == 2 and b["estimator"].startswith("saltelli2010-jansen1999")
            assert b["constant"] is (o["std"] == 0)
            if not b["constant"]:
                assert all(v is not None for v in b["first"].values())
        assert set(o["sobol"]["first"]) == {"dropper_length", "dropper_spacing",
                                            "support_height", "span=1", "span=2", "span=3"}
    side = json.loads((out / "spectra-p000.json").read_text())
    assert side["span_length_m"] == 55.0 and side["window_m"] == [55.0, 110.0]
    figures = {f.stem for f in (out / "figures").glob("*.png")}
    assert {"sobol-p000-nu", "sobol-span-p000-nu"} <= figures
    assert check_page(out) == len(figures)


def test_the_low_fidelity_model_of_a_sobol_study_is_the_coarse_catenary(tmp_path):
    path = tmp_path / "s.toml"
    mf = "[analysis.multifidelity]\nsamples = 8\nelement_length_m = 2.4\ndt_s = 0.004\n"
    path.write_text(study_text(["type"], samples=4, n_spans=3, mf=mf,
                               extra_model="element_length_m = 1.2\ndt_s = 0.002"))
    study = load_study(path)
    hi = study.build_model(study.points[0])
    lo = study.build_model(study.points[0], fidelity="coarse")
    assert (hi.catenary.element_length, hi.dt) == (1.2, 0.002)
    assert (lo.catenary.element_length, lo.dt) == (2.4, 0.004)
    assert lo.input_names == hi.input_names
