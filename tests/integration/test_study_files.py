"""Study files: the shipped studies are valid, and each kind of mistake gets its own message
naming the file and the key path (StudyError, exit status 2 on the command line)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uqcat.cli import main
from uqcat.study import StudyError, estimate_cost, load_study

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "studies").glob("*.toml"))
CATENARY = (ROOT / "models" / "catenary" / "benchmark.toml").as_posix()
PANTOGRAPH = (ROOT / "models" / "pantograph" / "benchmark.toml").as_posix()

GOOD_CATENARY = f"""
[study]
name = "t"
seed = 1
[model]
catenary = "{CATENARY}"
pantograph = "{PANTOGRAPH}"
[operation]
speed_kmh = 300
uplift_n = 168.47
[errors]
dropper_length = 6.6e-3
support_height = 0.02
[analysis]
method = "monte_carlo"
trials = 20
"""

GOOD_ANALYTIC = """
[study]
name = "a"
seed = 1
[model]
kind = "ishigami"
[analysis]
method = "monte_carlo"
trials = 20
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_paper_studies_are_shipped():
    names = {p.stem for p in STUDIES}
    assert {"dropper-length", "dropper-spacing", "support-height", "support-height-steady-arm",
            "combined", "combined-50", "speeds", "robust-presag", "sizing", "sobol",
            "ishigami-sobol", "combined-small", "quick"} <= names


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_check_accepts_every_shipped_study(path, capsys):
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "valid" in out and "model runs:" in out and "estimated time:" in out


def test_the_two_minimal_studies_resolve_with_their_defaults():
    ish = load_study(ROOT / "studies" / "ishigami-sobol.toml")
    assert ish.model.kind == "ishigami" and ish.analysis.samples == 1024
    assert ish.outputs == ("y",) and ish.coverage == (0.95,)
    assert estimate_cost(ish).runs == 1024 * (3 + 2)
    small = load_study(ROOT / "studies" / "combined-small.toml")
    assert small.model.solver == "offline-online" and small.speeds == (300.0,)
    assert small.errors.distributions["dropper_length"] == {"dist": "normal", "mean": 0.0,
                                                            "sigma": 6.6e-3}
    assert small.errors.support_mode == "common"
    # 20 trials + the nominal + the default 3 spectra trials, one point
    assert estimate_cost(small).runs == 24


def test_paper_studies_carry_the_paper_settings():
    speeds = load_study(ROOT / "studies" / "speeds.toml")
    assert [p.speed_kmh for p in speeds.points] == [200, 250, 300]
    assert [p.uplift_n for p in speeds.points] == [114.07, 138.33, 168.47]
    assert speeds.analysis.trials == 10000 and speeds.model.solver == "offline-online"
    presag = load_study(ROOT / "studies" / "robust-presag.toml")
    assert len(presag.points) == 3 * 11
    assert sorted({round(p.changes["presag_m"], 3) for p in presag.points}) == [
        round(0.01 * k, 3) for k in range(11)]
    sobol = load_study(ROOT / "studies" / "sobol.toml")
    # by type: 3 groups; by dropper position: 9 droppers + the supports
    assert sobol.n_factors("type") == 3 and sobol.n_factors("dropper") == 10
    assert sobol.n_factors("span") == 20 and sobol.n_inputs() == 379
    # base samples by grouping, the partner (the coarse batched engine in float32, the
    # droppers at their nominal places) at its reference cost ratio
    cost = estimate_cost(sobol)
    assert cost.runs_by_part["sobol-type"] == 64 * 5
    assert cost.runs_by_part["sobol-span"] == 8 * 22
    assert cost.runs_by_part["sobollo-span"] == 64 * 22
    from uqcat.study.cost import FLOAT32_TIME, REFERENCE_ENGINES

    coarse = (2.0, 2.0)
    assert cost.weights["sobollo-span"] == pytest.approx(
        REFERENCE_ENGINES[coarse][0] * FLOAT32_TIME[coarse])
    assert sobol.build_model(sobol.points[0], fidelity="batched-coarse").spacing == "nominal"
    arm = load_study(ROOT / "studies" / "support-height-steady-arm.toml")
    assert arm.errors.support_mode == "steady_arm_only"


def test_inputs_counted_from_the_layout_match_the_model():
    study = load_study(ROOT / "studies" / "sobol.toml")
    from uqcat.model.error_space import error_space
    from uqcat.study.definition import chaospy_distribution

    space = error_space(study.catenary_at(study.points[0]),
                        {k: chaospy_distribution(v) for k, v in study.errors.distributions.items()},
                        support_mode=study.errors.support_mode)
    assert study.n_inputs() == space.n_inputs
    for by in ("type", "dropper", "span"):
        assert study._input_layout(by) == space.group_names(by)


def test_distribution_tables_and_options(tmp_path):
    text = GOOD_CATENARY.replace(
        "support_height = 0.02",
        'support_height = {dist = "truncnormal", sigma = 0.02, lower = -0.06, upper = 0.06}\n'
        'dropper_spacing = {dist = "uniform", lower = -0.03, upper = 0.03}\n'
        'support_mode = "independent"\n'
        '[errors.fixed]\n"steady_arm_height[support=2]" = 0.01')
    s = load_study(write(tmp_path, text))
    assert s.errors.distributions["support_height"]["dist"] == "truncnormal"
    assert s.errors.distributions["dropper_spacing"] == {"dist": "uniform", "lower": -0.03,
                                                        "upper": 0.03}
    assert s.errors.fixed == {"steady_arm_height[support=2]": 0.01}
    model = s.build_model(s.points[0])
    assert "steady_arm_height[support=2]" not in model.input_names
    assert len(model.input_names) == s.n_inputs()


def test_eq9_uplift(tmp_path):
    text = GOOD_CATENARY.replace("speed_kmh = 300\nuplift_n = 168.47", "speed_kmh = [200, 300]")
    s = load_study(write(tmp_path, text))
    assert s.uplifts == pytest.approx((70 + 0.00097 * 200**2, 70 + 0.00097 * 300**2))
    assert s.uplift_rule == "eq9"


BROKEN = [
    # (id, base, old, new, expected text after "FILE: ")
    ("unknown-key", "a", "seed = 1", "seed = 1\ncolour = 1", "study.colour: unknown key"),
    ("unknown-table", "a", "[analysis]", "[analysys]\nx=1\n[analysis]", "analysys: unknown key"),
    ("wrong-type", "a", "seed = 1", 'seed = "one"', "study.seed: expected an integer"),
    ("negative-seed", "a", "seed = 1", "seed = -1", "study.seed: must be at least 0"),
    ("missing-key", "a", 'name = "a"\n', "", "study.name: missing"),
    ("missing-table", "a", '[analysis]\nmethod = "monte_carlo"\ntrials = 20', "",
     "analysis: missing"),
    ("bad-name", "a", 'name = "a"', 'name = "a b/c"', "study.name: expected letters"),
    ("bad-method", "a", '"monte_carlo"', '"montecarlo"', "analysis.method: expected one of"),
    ("too-few-trials", "a", "trials = 20", "trials = 1", "analysis.trials: must be at least 2"),
    ("float-trials", "a", "trials = 20", "trials = 20.5", "analysis.trials: expected an integer"),
    ("bad-kind", "a", '"ishigami"', '"ishigamy"', "model.kind: expected one of"),
    ("catenary-key-on-analytic", "a", 'kind = "ishigami"', 'kind = "ishigami"\nsolver = "fast"',
     "model.solver: applies to catenary models only"),
    ("errors-on-analytic", "a", "[analysis]", "[errors]\ndropper_length = 0.01\n[analysis]",
     "errors: applies to catenary models only"),
    ("bootstrap-too-big", "a", "trials = 20", "trials = 20\n[analysis.bootstrap]\nsizes = [50]",
     "analysis.bootstrap.sizes: 50 exceeds analysis.trials"),
    ("sizing-on-sobol", "a", '"monte_carlo"\ntrials = 20',
     '"sobol"\nsamples = 64\n[analysis.sizing]', "analysis.sizing: applies to monte_carlo"),
    ("bad-group-member", "a", '"monte_carlo"\ntrials = 20',
     '"sobol"\nsamples = 64\n[analysis.groups]\ng = ["x1", "x9"]', "analysis.groups.g: expected "
     "one of x1, x2, x3"),
    ("coverage-out-of-range", "a", "[analysis]", "[outputs]\ncoverage = [0.95, 1.5]\n[analysis]",
     "outputs.coverage: every value must lie strictly between 0 and 1"),
    ("unknown-output", "a", "[analysis]", '[outputs]\nnames = ["nu"]\n[analysis]',
     "outputs.names: expected one of y"),
    ("missing-model-file", "c", f'catenary = "{CATENARY}"', 'catenary = "nope/cat.toml"',
     "model.catenary: model file not found: 'nope/cat.toml'"),
    ("negative-sigma", "c", "dropper_length = 6.6e-3", "dropper_length = -6.6e-3",
     "errors.dropper_length: must be a positive finite number of metres"),
    ("sigma-in-mm", "c", "dropper_length = 6.6e-3", "dropper_length = 6.6",
     "errors.dropper_length: expected a standard deviation in metres"),
    ("misspelt-error", "c", "dropper_length = 6.6e-3", "dropper_lenght = 6.6e-3",
     "errors.dropper_lenght: unknown key"),
    ("no-errors", "c", "dropper_length = 6.6e-3\nsupport_height = 0.02", "support_mode = "
     '"common"', "errors: give at least one error type"),
    ("bad-dist", "c", "support_height = 0.02", 'support_height = {dist = "lognormal", sigma = 1}',
     "errors.support_height.dist: expected one of normal, truncnormal, uniform"),
    ("uniform-bounds", "c", "support_height = 0.02",
     'support_height = {dist = "uniform", lower = 0.01, upper = -0.01}',
     "errors.support_height.upper: must exceed lower"),
    ("dist-unknown-key", "c", "support_height = 0.02",
     'support_height = {dist = "normal", sigma = 0.02, sd = 1}',
     "errors.support_height.sd: unknown key"),
    ("bad-support-mode", "c", "support_height = 0.02",
     'support_height = 0.02\nsupport_mode = "both"', "errors.support_mode: expected one of"),
    ("unknown-fixed", "c", "support_height = 0.02",
     'support_height = 0.02\n[errors.fixed]\n"support_height[support=99]" = 0.01',
     "errors.fixed: fixed: no variable 'support_height[support=99]'"),
    ("bad-solver", "c", "[operation]", '[model.x]\n[operation]', "model.x: unknown key"),
    ("solver-choice", "c", f'pantograph = "{PANTOGRAPH}"',
     f'pantograph = "{PANTOGRAPH}"\nsolver = "newmark"',
     "model.solver: expected one of offline-online, direct"),
    ("uplift-per-speed", "c", "speed_kmh = 300", "speed_kmh = [200, 250, 300]",
     "operation.uplift_n: expected one uplift force per speed (3), got 1"),
    ("speed-negative", "c", "speed_kmh = 300", "speed_kmh = -300",
     "operation.speed_kmh: must be positive"),
    ("uplift-word", "c", "uplift_n = 168.47", 'uplift_n = "auto"',
     "operation.uplift_n: expected one of eq9"),
    ("few-spans", "c", f'pantograph = "{PANTOGRAPH}"',
     f'pantograph = "{PANTOGRAPH}"\nn_spans = 1', "model.n_spans: must be at least 3"),
    ("impossible-presag", "c", "[errors]", "[sweep]\npresag_m = [0.0, 0.9]\n[errors]",
     "sweep.presag_m: 0.9: presag"),
    ("bad-workers", "c", "[errors]", "[execution]\nworkers = 0\n[errors]",
     "execution.workers: must be at least 1"),
    ("bad-backend", "c", "[errors]", '[execution]\nbackend = "mpi"\n[errors]',
     "execution.backend: expected one of loky, dask, ray"),
    ("mf-on-analytic", "a", "trials = 20", "trials = 20\n[analysis.multifidelity]\n"
     "trials = 40\ndt_s = 2e-3", "analysis.multifidelity: the flat trials/element_length_m/dt_s "
     "describe a coarse catenary"),
    ("mf-analytic-bad", "a", "trials = 20", "trials = 20\n[analysis.multifidelity.models.lo]\n"
     "c = 1", "analysis.multifidelity.models.lo.c: not a 'ishigami' model"),
    ("mf-on-lhs", "c", "trials = 20", 'trials = 20\nrule = "lhs"\n[analysis.multifidelity]\n'
     "trials = 40\ndt_s = 2e-3", "analysis.multifidelity: needs a design whose first N rows"),
    ("mf-too-few", "c", "trials = 20", "trials = 20\n[analysis.multifidelity]\ntrials = 10\n"
     "dt_s = 2e-3", "analysis.multifidelity.trials: must be at least 20"),
    ("mf-nothing-coarser", "c", "trials = 20", "trials = 20\n[analysis.multifidelity]\n"
     "trials = 40", "analysis.multifidelity.element_length_m: give the coarse model's"),
    ("mf-unknown-key", "c", "trials = 20", "trials = 20\n[analysis.multifidelity]\n"
     "trials = 40\ndt = 2e-3", "analysis.multifidelity.dt: unknown key"),
    ("mf-batched-spacing", "c", "support_height = 0.02", "support_height = 0.02\n"
     "dropper_spacing = 0.02\n[analysis.multifidelity.models.b]\nkind = \"batched\"",
     "analysis.multifidelity.models.b.kind: 'batched' keeps the nominal mesh"),
    ("mf-batched-spacing-word", "c", "support_height = 0.02", "support_height = 0.02\n"
     "dropper_spacing = 0.02\n[analysis.multifidelity.models.b]\nkind = \"batched\"\n"
     'spacing = "ignored"', "analysis.multifidelity.models.b.spacing: expected one of moved, "
     "nominal, got 'ignored'"),
    ("sobol-samples-unknown-grouping", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\nsamples = {type = 8, cantilever = 4}',
     "analysis.samples.cantilever: expected one of the study's groups (type)"),
    ("sobol-samples-missing-grouping", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\ngroups = ["type", "span"]\nsamples = {type = 8}',
     "analysis.samples: give the base samples of every grouping (type, span): span missing"),
    ("sobol-samples-too-few", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\nsamples = {type = 1}', "analysis.samples.type: must be at least 2, got 1"),
    ("sobol-mf-samples-below-exact", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\ngroups = ["type", "span"]\nsamples = {type = 8, span = 4}\n'
     '[analysis.multifidelity.models.lo]\nsamples = {type = 16, span = 3}\ndt_s = 2e-3',
     "analysis.multifidelity.models.lo.samples.span: must be at least 4, got 3"),
    ("sobol-mf-one-number-below-exact", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\ngroups = ["type", "span"]\nsamples = {type = 8, span = 4}\n'
     '[analysis.multifidelity.models.lo]\nsamples = 6\ndt_s = 2e-3',
     "analysis.multifidelity.models.lo.samples: must be at least 8, got 6"),
    ("mf-batched-mesh", "c", "trials = 20", "trials = 20\n[analysis.multifidelity.models.b]\n"
     'kind = "batched"\nelement_length_m = -1.2', "analysis.multifidelity.models.b."
     "element_length_m: "),
    ("mf-batched-precision", "c", "trials = 20", "trials = 20\n"
     '[analysis.multifidelity.models.b]\nkind = "batched"\nprecision = "float16"',
     "analysis.multifidelity.models.b.precision: expected one of float64, float32, "
     "float32-sums, got 'float16'"),
    # the model tables of Monte Carlo and Sobol' studies are read by one helper: both paths
    ("mf-bad-model-name", "a", "trials = 20", "trials = 20\n"
     '[analysis.multifidelity.models."lo w"]\nc = 1', "analysis.multifidelity.models.lo w: "
     "model names are letters"),
    ("mf-batched-on-analytic", "a", "trials = 20", "trials = 20\n"
     '[analysis.multifidelity.models.lo]\nkind = "batched"',
     "analysis.multifidelity.models.lo.kind: 'batched' does not apply to a 'ishigami' model"),
    ("sobol-mf-bad-model-name", "a", '"monte_carlo"\ntrials = 20', '"sobol"\nsamples = 8\n'
     '[analysis.multifidelity.models."lo/w"]\nsamples = 16', "analysis.multifidelity.models."
     "lo/w: model names are letters"),
    ("sobol-mf-coarse-on-analytic", "a", '"monte_carlo"\ntrials = 20', '"sobol"\nsamples = 8\n'
     '[analysis.multifidelity.models.lo]\nkind = "coarse"\nsamples = 16',
     "analysis.multifidelity.models.lo.kind: 'coarse' does not apply to a 'ishigami' model"),
    ("spacing-groups", "c", '"monte_carlo"\ntrials = 20',
     '"sobol"\nsamples = 8\ngroups = ["type", "cantilever"]',
     "analysis.groups: expected one of type, dropper, span"),
]


@pytest.mark.parametrize("case", BROKEN, ids=[c[0] for c in BROKEN])
def test_each_mistake_names_file_and_key_path(tmp_path, capsys, case):
    _, base, old, new, expected = case
    text = GOOD_ANALYTIC if base == "a" else GOOD_CATENARY
    assert old in text, "the test's replacement must apply"
    path = write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}: "), str(info.value)
    assert expected in str(info.value)
    # the command line: exit status 2, the same message, no traceback
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


def test_not_toml_and_missing_study(tmp_path, capsys):
    bad = write(tmp_path, "[study\nname = ")
    with pytest.raises(StudyError, match=r"s\.toml: not valid TOML"):
        load_study(bad)
    with pytest.raises(StudyError, match="file not found"):
        load_study(tmp_path / "absent.toml")


def test_broken_model_file_is_named_through_the_study(tmp_path):
    cat = Path(CATENARY).read_text().replace("n_spans = 20", "n_spans = 0")
    (tmp_path / "cat.toml").write_text(cat)
    text = GOOD_CATENARY.replace(f'catenary = "{CATENARY}"', 'catenary = "cat.toml"')
    with pytest.raises(StudyError) as info:
        load_study(write(tmp_path, text))
    msg = str(info.value)
    assert "s.toml: model.catenary: " in msg and "cat.toml: layout.n_spans" in msg


def test_a_real_process_exits_2_without_traceback(tmp_path):
    path = write(tmp_path, GOOD_ANALYTIC.replace("trials = 20", "trials = -5"))
    proc = subprocess.run([sys.executable, "-c", "import sys; from uqcat.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", "run", str(path),
                           "--out", str(tmp_path / "r")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "analysis.trials: must be at least 2" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_multifidelity_runs_and_cost(tmp_path):
    text = GOOD_CATENARY.replace("trials = 20", "trials = 20\n[analysis.multifidelity]\n"
                                 "trials = 200\nelement_length_m = 1.2\ndt_s = 2e-3")
    study = load_study(write(tmp_path, text))
    cost = estimate_cost(study, workers=1)
    assert cost.runs_by_part["mflo-coarse"] == 200
    assert cost.weights["mflo-coarse"] == pytest.approx(0.25)
    plain = estimate_cost(load_study(write(tmp_path, GOOD_CATENARY, "p.toml")), workers=1)
    assert cost.seconds == pytest.approx(plain.seconds + 200 * 0.25 * plain.seconds_per_run)
    with pytest.raises(StudyError, match=r"exceeds the 200 trials of the low-fidelity model"):
        from uqcat.study import with_trials

        with_trials(study, 300)


def test_a_batched_model_on_a_mesh_and_step_of_its_own(tmp_path):
    from uqcat.study.cost import BATCHED_COST_RATIO, REFERENCE_ENGINES
    from uqcat.study.multifidelity import build_low

    text = GOOD_CATENARY.replace("trials = 20", "trials = 20\n"
                                 "[analysis.multifidelity.models.bc]\nkind = \"batched\"\n"
                                 "trials = 200\nelement_length_m = 1.2\ndt_s = 2e-3\n"
                                 "[analysis.multifidelity.models.b]\nkind = \"batched\"")
    study = load_study(write(tmp_path, text))
    models = study.analysis.multifidelity["models"]
    assert models["bc"] == {"kind": "batched", "trials": 200, "element_length_m": 1.2,
                            "dt_s": 2e-3}
    assert models["b"] == {"kind": "batched", "trials": None}  # the study's own mesh and step
    low = build_low(study, study.points[0], "bc")
    high = study.build_model(study.points[0])
    assert low.solver == "batched" and low.dt == 2e-3 and high.dt == 1e-3
    assert low.catenary.element_length == 1.2 and high.catenary.element_length == 0.6
    assert build_low(study, study.points[0], "b").catenary == high.catenary
    cost = estimate_cost(study, workers=1)
    # measured side by side (docs/fast.md): not the element and step ratios' 0.25
    assert cost.weights["mflo-bc"] == REFERENCE_ENGINES[(2.0, 2.0)][0] != pytest.approx(
        BATCHED_COST_RATIO * 0.25)
    assert cost.weights["mflo-b"] == pytest.approx(BATCHED_COST_RATIO)
    # a mesh and step without a measurement: the ratios
    other = load_study(write(tmp_path, text.replace("dt_s = 2e-3", "dt_s = 1e-3"), "o.toml"))
    assert estimate_cost(other, workers=1).weights["mflo-bc"] == pytest.approx(
        BATCHED_COST_RATIO * 0.5)


def test_a_batched_model_in_float32(tmp_path):
    """``precision = "float32"``: the engine's state arrays in single precision,
    ``"float32-sums"`` its sums too, and the check's cost ratios the measured fractions of
    the float64 engine's."""
    from uqcat.study.cost import FLOAT32_SUMS_TIME, FLOAT32_TIME, REFERENCE_ENGINES
    from uqcat.study.multifidelity import build_low

    text = GOOD_CATENARY.replace("trials = 20", "trials = 20\n"
                                 "[analysis.multifidelity.models.bc]\nkind = \"batched\"\n"
                                 "element_length_m = 1.2\ndt_s = 2e-3\nprecision = \"float32\"\n"
                                 "[analysis.multifidelity.models.b]\nkind = \"batched\"\n"
                                 "precision = \"float64\"")
    study = load_study(write(tmp_path, text))
    models = study.analysis.multifidelity["models"]
    assert models["bc"]["precision"] == "float32" and models["b"]["precision"] == "float64"
    low = build_low(study, study.points[0], "bc")
    assert low.state_dtype == "float32" and low.engine().state_dtype == np.float32
    assert low.sum_dtype == "float64" and low.engine().sum_dtype == np.float64
    assert build_low(study, study.points[0], "b").state_dtype == "float64"
    sums = load_study(write(tmp_path, text.replace('precision = "float32"',
                                                   'precision = "float32-sums"')))
    low = build_low(sums, sums.points[0], "bc")
    assert (low.state_dtype, low.sum_dtype) == ("float32", "float32")
    assert low.engine().sum_dtype == np.float32
    assert estimate_cost(sums, workers=1).weights["mflo-bc"] == pytest.approx(
        REFERENCE_ENGINES[(2.0, 2.0)][0] * FLOAT32_SUMS_TIME[(2.0, 2.0)])
    cost = estimate_cost(study, workers=1)
    assert cost.weights["mflo-bc"] == pytest.approx(
        REFERENCE_ENGINES[(2.0, 2.0)][0] * FLOAT32_TIME[(2.0, 2.0)])
    assert cost.weights["mflo-b"] == pytest.approx(REFERENCE_ENGINES[(1.0, 1.0)][0])


def test_check_predicts_the_allocation_of_the_reference_batched_engines(tmp_path, capsys):
    from uqcat.cli import main
    from uqcat.study.cost import REFERENCE_ENGINES, WORKER_SLOWDOWN, predicted_allocation
    from uqcat.uq.multifidelity import mfmc_ratios

    text = GOOD_CATENARY.replace("trials = 20", "trials = 40\n"
                                 "[analysis.multifidelity]\npilot = 10\nmax_ratio = 25\n"
                                 "[analysis.multifidelity.models.b]\nkind = \"batched\"\n"
                                 "[analysis.multifidelity.models.bc]\nkind = \"batched\"\n"
                                 "element_length_m = 1.2\ndt_s = 2e-3\n"
                                 "[execution]\nworkers = 2")
    study = load_study(write(tmp_path, text))
    sizes = predicted_allocation(study)
    (w1, r1), (w2, r2) = REFERENCE_ENGINES[(1.0, 1.0)], REFERENCE_ENGINES[(2.0, 2.0)]
    # the coarse engine's MFMC ratio (75) is above the cap, the fine one's (5.7) between
    # the pilot's and the cap
    assert mfmc_ratios([r1, r2], [w1, w2])[1] > 25
    assert sizes["bc"] == 25 * 40 and 10 < sizes["b"] < 25 * 40
    cost = estimate_cost(study)
    assert not cost.upper_bound and cost.predicted == {"mflo-b": 1000, "mflo-bc": 1000}
    assert cost.runs_by_part["mflo-b"] == sizes["b"]
    assert cost.weights == {"mflo-b": w1, "mflo-bc": w2}
    assert cost.slowdown == WORKER_SLOWDOWN
    runs = 40 + sizes["b"] * w1 + 1000 * w2 + 1 + 3  # exact, low-fidelity, nominal, spectra
    assert cost.seconds == pytest.approx(runs * cost.seconds_per_run * WORKER_SLOWDOWN / 2)
    # the same for --trials on the command line, which scales the allocation
    assert main(["check", str(study.path), "--trials", "20"]) == 0
    out = capsys.readouterr().out
    assert "mflo-batched" not in out and "mflo-bc 500" in out and "at most 500" in out
    assert "estimated time: at most" not in out
    # a mesh without a reference: the allocation is counted at its bound
    other = load_study(write(tmp_path, text.replace("1.2", "0.9"), "o.toml"))
    assert predicted_allocation(other) is None
    assert estimate_cost(other).upper_bound


def test_check_predicts_from_the_correlations_of_the_studys_scenario(tmp_path, capsys):
    """A study of scenario (c) is predicted from the engines' correlations measured on (c),
    which allocate fewer coarse trials than (d)'s; errors of no measured scenario, from
    (d)'s, and the check says so."""
    from uqcat.cli import main
    from uqcat.study.cost import (
        REFERENCE_ENGINES,
        SCENARIO_CORRELATIONS,
        predicted_allocation,
        reference_scenario,
        scenario_of,
    )
    from uqcat.uq.multifidelity import mfmc_ratios

    mf = ("trials = 40\n[analysis.multifidelity]\npilot = 10\nmax_ratio = 50\n"
          "[analysis.multifidelity.models.b]\nkind = \"batched\"\n"
          "[analysis.multifidelity.models.bc]\nkind = \"batched\"\n"
          "element_length_m = 1.2\ndt_s = 2e-3")
    d = load_study(write(tmp_path, GOOD_CATENARY.replace("trials = 20", mf), "d.toml"))
    c = load_study(write(tmp_path, GOOD_CATENARY.replace("trials = 20", mf).replace(
        "dropper_length = 6.6e-3\n", ""), "c.toml"))
    cp = load_study(write(tmp_path, GOOD_CATENARY.replace("trials = 20", mf).replace(
        "dropper_length = 6.6e-3\n", 'support_mode = "steady_arm_only"\n'), "cp.toml"))
    a = load_study(write(tmp_path, GOOD_CATENARY.replace("trials = 20", mf).replace(
        "support_height = 0.02\n", 'support_height = 0.02\nsupport_mode = "steady_arm_only"\n'),
        "a.toml"))  # no scenario of section 6.1
    dl = load_study(write(tmp_path, GOOD_CATENARY.replace("trials = 20", mf).replace(
        "support_height = 0.02\n", ""), "dl.toml"))
    assert [scenario_of(s) for s in (d, c, cp, dl, a)] == ["d", "c", "c'", "a", None]
    assert [reference_scenario(s) for s in (d, c, cp, dl, a)] == ["d", "c", "c'", "a", "d"]
    w = [REFERENCE_ENGINES[k][0] for k in ((1.0, 1.0), (2.0, 2.0))]
    rho_c = [SCENARIO_CORRELATIONS["c"][k] for k in ((1.0, 1.0), (2.0, 2.0))]
    # (d)'s coarse ratio is above the cap, (c)'s below it
    assert mfmc_ratios([REFERENCE_ENGINES[k][1] for k in ((1.0, 1.0), (2.0, 2.0))], w)[1] > 50
    assert mfmc_ratios(rho_c, w)[1] < 50
    sd, sc = predicted_allocation(d), predicted_allocation(c)
    assert sd["bc"] == 50 * 40 > sc["bc"] > 10
    assert predicted_allocation(a) == sd
    assert main(["check", str(c.path)]) == 0
    assert "correlations of nu (scenario (c) at 300 km/h, docs" in capsys.readouterr().out
    assert main(["check", str(a.path)]) == 0
    assert "(scenario (d) at 300 km/h, none measured for these errors" in capsys.readouterr().out
    # the estimate carries both, and so does the check's JSON
    for study, pair in ((c, ("c", "c")), (a, (None, "d"))):
        cost = estimate_cost(study)
        assert (cost.scenario, cost.reference_scenario) == pair
        assert main(["check", str(study.path), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert (out["scenario"], out["reference_scenario"]) == pair
    # nothing predicted, no reference
    assert estimate_cost(load_study(write(tmp_path, GOOD_CATENARY, "n.toml"))
                         ).reference_scenario is None


def test_check_predicts_from_the_correlations_measured_at_the_study_speed(tmp_path, capsys):
    """Scenario (d) at 200 km/h: both engines follow the exact solver more closely than at
    300 km/h (its run's pilot dropped the fine engine, docs/reproduction.md), and the check
    predicts from those correlations; at a speed with none measured, from 300 km/h's."""
    from uqcat.cli import main
    from uqcat.study.cost import SPEED_CORRELATIONS, predicted_allocation, reference_speed

    mf = ("trials = 40\n[analysis.multifidelity]\npilot = 10\nmax_ratio = 50\n"
          "[analysis.multifidelity.models.b]\nkind = \"batched\"\n"
          "[analysis.multifidelity.models.bc]\nkind = \"batched\"\n"
          "element_length_m = 1.2\ndt_s = 2e-3")
    text = GOOD_CATENARY.replace("trials = 20", mf)
    studies = {v: load_study(write(tmp_path, text.replace(
        "speed_kmh = 300\nuplift_n = 168.47", f"speed_kmh = {v}\nuplift_n = 120"),
        f"d{v}.toml")) for v in (200, 300, 320)}
    assert ("d", 200.0) in SPEED_CORRELATIONS
    assert [reference_speed(s) for s in studies.values()] == [200.0, 300.0, 300.0]
    at = {v: predicted_allocation(s) for v, s in studies.items()}
    assert at[300]["b"] > 10 == at[200]["b"]  # the fine engine: kept at 300, the pilot at 200
    assert at[320] == at[300]
    assert main(["check", str(studies[200].path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["reference_speed_kmh"] == 200.0
    assert main(["check", str(studies[200].path)]) == 0
    assert "(scenario (d) at 200 km/h, docs" in capsys.readouterr().out


def test_a_catenary_runs_chunks_of_minutes_not_hours(tmp_path, monkeypatch):
    """Without a chunk_size, a catenary study's chunks stay within CHUNK_SECONDS of a
    worker's time by the cost estimate (exact and low-fidelity parts by their weights); an
    analytic study keeps the runner's default."""
    from uqcat.study import cost as cost_module
    from uqcat.study.cost import estimate_cost
    from uqcat.study.execution import CHUNK_SECONDS, max_chunk_sizes

    monkeypatch.setattr(cost_module, "machine_factor", lambda: 1.0)  # the reference machine

    text = GOOD_CATENARY.replace("trials = 20", "trials = 3000\n"
                                 "[analysis.multifidelity]\n"
                                 "[analysis.multifidelity.models.c]\nkind = \"coarse\"\n"
                                 "element_length_m = 1.2\ndt_s = 2e-3")
    study = load_study(write(tmp_path, text))
    caps = max_chunk_sizes(study, 2)
    cost = estimate_cost(study, workers=2)
    per = cost.seconds_per_run * cost.slowdown
    assert 10 < caps["mc"] < 3000 / 16  # the runner's default would be 188
    assert caps["mc"] * per <= CHUNK_SECONDS < (caps["mc"] + 1) * per
    assert caps["mflo-c"] * per * cost.weights["mflo-c"] <= CHUNK_SECONDS
    assert caps["mflo-c"] > caps["mc"]
    assert max_chunk_sizes(load_study(write(tmp_path, GOOD_ANALYTIC, "a.toml")), 2) == {}


def test_the_estimate_follows_the_machine(tmp_path, monkeypatch):
    """A catenary run's cost is scaled by the probe's time here against the reference's."""
    from uqcat.study import cost as cost_module

    study = load_study(write(tmp_path, GOOD_CATENARY))
    here = cost_module.machine_factor()
    assert here > 0 and np.isfinite(here)
    monkeypatch.setattr(cost_module, "machine_factor", lambda: 2.0)
    slow = estimate_cost(study, workers=1)
    monkeypatch.setattr(cost_module, "machine_factor", lambda: 0.5)
    fast = estimate_cost(study, workers=1)
    assert slow.seconds == pytest.approx(4.0 * fast.seconds)
    assert (slow.machine, fast.machine) == (2.0, 0.5)
    assert "by 2.00 for this machine" in slow.per_run_source
    # an analytic model is timed, not scaled
    ish = load_study(write(tmp_path, GOOD_ANALYTIC, "a.toml"))
    assert estimate_cost(ish).machine == 1.0


def test_a_trial_with_moved_droppers_costs_its_own_mesh(tmp_path, monkeypatch):
    """Dropper spacing errors add SPACING_SECONDS (scaled by spans and elements, and by the
    machine) to an exact run, whose mesh and form-finding are its own."""
    from uqcat.study import cost as cost_module

    monkeypatch.setattr(cost_module, "machine_factor", lambda: 2.0)
    base = estimate_cost(load_study(write(tmp_path, GOOD_CATENARY)), workers=1)
    moved = load_study(write(tmp_path, GOOD_CATENARY.replace(
        "dropper_length = 6.6e-3", "dropper_length = 6.6e-3\ndropper_spacing = 0.02"), "b.toml"))
    cost = estimate_cost(moved, workers=1)
    cat = moved.catenary_at(moved.points[0])
    extra = (cost_module.SPACING_SECONDS * cat.layout.n_spans / 20 * 0.6 / cat.element_length
             * 2.0)
    assert cost.seconds_per_run == pytest.approx(base.seconds_per_run + extra)
    assert "own mesh and form-finding" in cost.per_run_source
    assert "own mesh" not in base.per_run_source


def test_the_probe_times_a_banded_solve():
    from uqcat.study.cost import probe_seconds

    t = probe_seconds(repeats=2, solves=5)
    # a sweep of 23,046 rows of 23 products each: between 10 us and 0.1 s on any machine
    assert 1e-5 < t < 0.1
