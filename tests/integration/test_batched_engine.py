"""The batched low-fidelity engine against the exact solver (``uqcat.model.batched_engine``).

With no deviation the shared nominal operator *is* the trial's own, so a batch of one must
reproduce the exact Offline/Online solver to rounding; batching must not change a trial;
what cannot be represented on the shared mesh is refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uqcat.catenary.installation import Deviations
from uqcat.catenary.spec import vary
from uqcat.model.batched_engine import BatchedEngine
from uqcat.model.error_space import OUTPUTS, error_space
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.installed_catenary import InstalledCatenaryModel

ROOT = Path(__file__).resolve().parents[2]
ERRORS = {"dropper_length": 6.6e-3, "support_height": 0.02}
OPERATION = {"speed_kmh": 300.0, "uplift_n": 168.47}


@pytest.fixture(scope="module")
def small():
    cat = vary(load_catenary(ROOT / "models/catenary/benchmark.toml"), n_spans=2,
               element_length=1.2)
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    return cat, panto


def _deviations(cat, n: int, seed: int) -> list[Deviations]:
    space = error_space(cat, ERRORS)
    X = space.from_unit(np.random.default_rng(seed).random((n, space.n_inputs)))
    return [space.deviations(x) for x in X]


def test_a_nominal_batch_of_one_is_the_exact_solver(small):
    cat, panto = small
    # with the exact solver's responses, uncut
    engine = BatchedEngine.build(cat, panto, **OPERATION, response_rtol=1e-20)
    batched = engine.run([Deviations.zeros(cat)])
    exact = InstalledCatenaryModel(cat, panto, ERRORS, **OPERATION).nominal_outputs()
    for name in OUTPUTS:
        np.testing.assert_allclose(batched[name][0], exact[name], rtol=1e-9, atol=1e-9,
                                   err_msg=name)


def test_cut_responses_move_the_outputs_by_far_less_than_the_engine_errs(small):
    """The default cut of the unit responses (DEFAULT_RESPONSE_RTOL) shortens them and
    leaves every output within 1e-6 of its value with the exact solver's responses (the
    engine's own error on nu is of order 1e-4, docs/fast.md)."""
    from uqcat.model.batched_engine import DEFAULT_RESPONSE_RTOL

    cat, panto = small
    devs = _deviations(cat, 4, seed=5)
    full = BatchedEngine.build(cat, panto, **OPERATION, response_rtol=1e-20)
    cut = BatchedEngine.build(cat, panto, **OPERATION)
    assert cut.response_rtol == DEFAULT_RESPONSE_RTOL > 1e-20
    rows = [np.mean(e.offline.bank.hi - e.offline.bank.lo) for e in (full, cut)]
    assert rows[1] < 0.6 * rows[0]
    a, b = full.run(devs), cut.run(devs)
    for name in OUTPUTS:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-6, atol=1e-6, err_msg=name)
    assert not all(np.array_equal(a[name], b[name]) for name in OUTPUTS)  # it does cut
    with pytest.raises(ValueError, match="response_rtol"):
        BatchedEngine(cat, panto, **OPERATION, response_rtol=1.5)


def test_a_batch_is_its_trials_one_by_one(small):
    cat, panto = small
    engine = BatchedEngine.build(cat, panto, **OPERATION)
    devs = _deviations(cat, 3, seed=2)
    together = engine.run(devs, batch_size=3)
    assert engine.last_run.n_batches == 1
    alone = engine.run(devs, batch_size=1)
    assert engine.last_run.n_batches == 3
    for name in OUTPUTS:
        np.testing.assert_allclose(together[name], alone[name], rtol=1e-10, atol=1e-12,
                                   err_msg=name)
    assert np.all(engine.last_run.n_dropper_slack_steps > 0)  # the unilateral law is at work


def test_a_trial_that_left_the_physical_range_is_flagged():
    from uqcat.model.batched_engine import DIVERGED_M, diverged

    force = np.full((5, 5), 150.0)
    arm = np.full((3, 5), 0.05)
    state = np.full((10, 5), 0.01)
    force[2, 1] = np.inf  # a non-finite force
    state[7, 2] = 3.0 * DIVERGED_M  # the catenary far from its static state
    arm[1, 3] = 6.2  # a steady arm lifted 6 m (a diverged trial of scenario (c'))
    state[0, 4] = -0.9 * DIVERGED_M  # large, but within the range
    assert diverged(force, arm, state).tolist() == [False, True, True, True, False]


def test_the_arm_margin_is_the_stiffness_change_against_the_mass_term():
    """One dof: dk against 4 m / dt^2, the limit of the explicit correction's stability;
    a block's largest generalised eigenvalue, a stiffer change in any direction counts."""
    from uqcat.model.batched_engine import arm_margin

    dt, m = 2e-3, 1.5
    mass = np.array([np.diag([m, m, 2.0 * m]), np.eye(3) * m])
    dk = np.zeros((2, 3, 3, 3))
    dk[0, 2, 2, 0] = 4.0 * m / dt**2  # at the limit on the first arm's heavier dof ...
    dk[1, 0, 0, 1] = -1e9  # ... softer: no limit ...
    dk[1, 0, 1, 2] = dk[1, 1, 0, 2] = 0.5 * 4.0 * m / dt**2  # a coupling: +- its value
    np.testing.assert_allclose(arm_margin(dk, mass, dt), [0.5, 0.0, 0.5], atol=1e-12)


def _exact_on_the_mesh(cat, panto, dev):
    from uqcat.model.simulation import simulate

    return simulate(cat, panto, **OPERATION, deviations=dev).metrics


def test_a_trial_with_unstable_arm_corrections_is_run_by_the_exact_solver(small, monkeypatch):
    """Flagged before its loop is trusted (ARM_MARGIN_LIMIT): the exact solver on the
    engine's mesh and step gives its outputs, close to what the engine would have given,
    the others unchanged; the small model's trials have margins well below the limit."""
    import uqcat.model.batched_engine as be

    cat, panto = small
    engine = BatchedEngine.build(cat, panto, **OPERATION)
    devs = _deviations(cat, 3, seed=4)
    good = engine.run(devs)
    margins = engine.margins(engine.static_states(devs)[0])
    assert engine.last_run.n_unstable == 0 and np.all(margins < 0.5 * be.ARM_MARGIN_LIMIT)
    monkeypatch.setattr(be, "ARM_MARGIN_LIMIT", float(np.median(margins)) * (1 + 1e-9))
    out = engine.run(devs)
    high = margins >= be.ARM_MARGIN_LIMIT
    assert engine.last_run.n_unstable == high.sum() == engine.last_run.n_exact == 1
    assert engine.last_run.exact_s > 0
    (j,) = np.flatnonzero(high)
    exact = _exact_on_the_mesh(cat, panto, devs[j])
    for name in OUTPUTS:
        assert out[name][j] == exact[name], name
        np.testing.assert_array_equal(out[name][~high], good[name][~high], err_msg=name)
    assert out["nu"][j] != good["nu"][j]
    assert abs(out["nu"][j] - good["nu"][j]) < 2e-3  # the engine's own scatter: 2e-4
    assert engine.last_run.n_dropper_slack_steps[j] > 0


@pytest.mark.parametrize("exact_fails", [False, True], ids=["exact-runs", "exact-fails"])
def test_a_diverged_trial_is_run_by_the_exact_solver(small, monkeypatch, exact_fails):
    """The exact solver on the engine's mesh gives a diverged trial its outputs; if that run
    fails too, they are NaN (a failed trial to the runner). The others are unchanged."""
    import uqcat.model.batched_engine as be
    import uqcat.model.simulation as sim

    cat, panto = small
    engine = BatchedEngine.build(cat, panto, **OPERATION)
    devs = _deviations(cat, 3, seed=4)
    good = engine.run(devs)
    exact = _exact_on_the_mesh(cat, panto, devs[1])
    monkeypatch.setattr(be, "diverged", lambda force, arm, state: np.arange(
        force.shape[1]) == 1)
    if exact_fails:
        def fails(*args, **kwargs):
            raise RuntimeError("step 12: active set not found")

        monkeypatch.setattr(sim, "simulate", fails)
    out = engine.run(devs)
    assert engine.last_run.n_diverged == 1
    assert engine.last_run.n_exact == (0 if exact_fails else 1)
    for name in OUTPUTS:
        if exact_fails:
            assert np.isnan(out[name][1]), name
        else:
            assert out[name][1] == exact[name], name
        np.testing.assert_array_equal(out[name][[0, 2]], good[name][[0, 2]], err_msg=name)


def test_newton_statics_reach_the_installed_equilibrium(small):
    cat, panto = small
    devs = _deviations(cat, 2, seed=3)
    exact = BatchedEngine.build(cat, panto, **OPERATION, statics="exact").static_states(devs)[0]
    newton, n_fallback = BatchedEngine.build(cat, panto, **OPERATION).static_states(devs)
    linear = BatchedEngine.build(cat, panto, **OPERATION, statics="linear").static_states(devs)[0]
    assert n_fallback == 0
    np.testing.assert_allclose(newton.gap, exact.gap, atol=1e-10)
    np.testing.assert_allclose(newton.n0, exact.n0, atol=1e-6)
    np.testing.assert_allclose(newton.arm_dk, exact.arm_dk, atol=1e-3)
    # the first-order state alone is off by far more at the steady arms
    assert np.max(np.abs(linear.arm_dk - exact.arm_dk)) > 1e3 * np.max(
        np.abs(newton.arm_dk - exact.arm_dk))


def test_trials_follow_the_exact_solver(small):
    """Measured on this model: |d nu| about 2e-4 with the corrections, 8e-4 without."""
    cat, panto = small
    space = error_space(cat, ERRORS)
    exact_model = InstalledCatenaryModel(cat, panto, ERRORS, **OPERATION)
    model = InstalledCatenaryModel(cat, panto, ERRORS, **OPERATION, solver="batched")
    Xs = space.from_unit(np.random.default_rng(5).random((2, space.n_inputs)))
    exact = exact_model(Xs)
    batched = model(Xs)
    plain = BatchedEngine.build(cat, panto, **OPERATION, corrections=False).run(
        [space.deviations(x) for x in Xs])
    nu = OUTPUTS.index("nu")
    err = np.abs(batched[:, nu] - exact[:, nu])
    err_plain = np.abs(plain["nu"] - exact[:, nu])
    assert np.max(err) < 4e-4
    assert np.max(err) < np.max(err_plain)  # the arm and dropper corrections pay
    static = [OUTPUTS.index(n) for n in ("cw_height_std_mm", "cw_height_maxdev_mm",
                                         "ss_max_permille", "dss_max_permille")]
    np.testing.assert_allclose(batched[:, static], exact[:, static], rtol=1e-8, atol=1e-9)


def test_dropper_spacing_is_refused_naming_the_exact_solver(small):
    cat, panto = small
    engine = BatchedEngine.build(cat, panto, **OPERATION)
    d = Deviations.zeros(cat)
    d.dropper_spacing[0] = 0.01
    with pytest.raises(ValueError, match="offline-online"):
        engine.run([d])
    with pytest.raises(ValueError, match="offline-online"):
        InstalledCatenaryModel(cat, panto, {"dropper_spacing": 0.02}, **OPERATION,
                               solver="batched")


STUDY_ON_THE_ENGINE = f"""
[study]
name = "on-the-engine"
seed = 4
[model]
catenary = "{(ROOT / 'models/catenary/benchmark.toml').as_posix()}"
pantograph = "{(ROOT / 'models/pantograph/benchmark.toml').as_posix()}"
n_spans = 3
element_length_m = 1.2
dt_s = 2e-3
solver = "batched"
[operation]
speed_kmh = 300
uplift_n = 168.47
[errors]
dropper_length = 6.6e-3
support_height = 0.02
[analysis]
method = "monte_carlo"
trials = 5
[report]
spectra_trials = 1
figures = false
[execution]
workers = 2
"""


def test_a_study_on_the_engine_runs_its_trials_on_it(tmp_path):
    """A whole study on the batched engine: its trials are the engine's outputs, its
    nominal run the exact solver's on the same mesh and step; spacing errors are refused
    naming the key."""
    import json

    from uqcat.cli import main
    from uqcat.model.simulation import simulate
    from uqcat.study import StudyError, load_study
    from uqcat.uq.ledger import read_ledger

    path = tmp_path / "s.toml"
    path.write_text(STUDY_ON_THE_ENGINE)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    study = load_study(path)
    model = study.build_model(study.points[0])
    assert model.solver == "batched" and model.dt == 2e-3
    data = read_ledger(out / "ledger-p000-mc.sqlite")
    assert data.n_trials == 5
    assert np.allclose(data.Y, model(data.X), rtol=1e-12, atol=1e-12, equal_nan=True)
    s = json.loads((out / "summary.json").read_text())
    assert s["definition"]["model"]["solver"] == "batched"
    nominal = simulate(study.catenary_at(study.points[0]), study._pantograph,
                       speed_kmh=300.0, uplift_n=168.47, solver="offline-online", dt=2e-3)
    assert s["points"][0]["nominal"]["nu"] == pytest.approx(nominal.metrics["nu"], rel=1e-12)
    path.write_text(STUDY_ON_THE_ENGINE.replace("support_height = 0.02",
                                                "dropper_spacing = 0.02"))
    with pytest.raises(StudyError, match=r"model\.solver: 'batched' keeps the nominal mesh.*"
                                         r"offline-online"):
        load_study(path)


def test_a_float32_state_moves_the_outputs_by_far_less_than_the_engine_errs(small):
    """``state_dtype=float32``: the loop's state arrays in single precision, the kernels
    accumulating in float64; nu within a quarter of the engine's scatter from the exact
    solver (2e-4, docs/fast.md) of the float64 engine's, and it does change them (2.3e-5 at
    most on these three trials, 2.2e-5 over 64 of the 20-span benchmark)."""
    cat, panto = small
    devs = _deviations(cat, 3, seed=6)
    a = BatchedEngine.build(cat, panto, **OPERATION).run(devs)
    b = BatchedEngine.build(cat, panto, **OPERATION, state_dtype=np.float32).run(devs)
    np.testing.assert_allclose(b["nu"], a["nu"], rtol=0, atol=5e-5)
    np.testing.assert_allclose(b["f_max_n"], a["f_max_n"], rtol=0, atol=0.05)
    assert not np.array_equal(a["nu"], b["nu"])
    with pytest.raises(ValueError, match="state_dtype"):
        BatchedEngine(cat, panto, **OPERATION, state_dtype=np.float16)


def test_sums_in_float32_move_the_outputs_by_less_than_the_engine_errs(small):
    """``sum_dtype=float32``: the catenary's sweeps sum in single precision too; nu within
    the engine's scatter from the exact solver (2e-4, docs/fast.md) of the float64 engine's
    and of the float32 state's, and it changes them. Refused with a float64 state."""
    cat, panto = small
    devs = _deviations(cat, 3, seed=6)
    a = BatchedEngine.build(cat, panto, **OPERATION).run(devs)
    engine = BatchedEngine.build(cat, panto, **OPERATION, state_dtype=np.float32)
    b = engine.run(devs)
    engine.sum_dtype = np.dtype(np.float32)
    c = engine.run(devs)
    for ref in (a, b):
        np.testing.assert_allclose(c["nu"], ref["nu"], rtol=0, atol=2e-4)
        assert not np.array_equal(c["nu"], ref["nu"])
    with pytest.raises(ValueError, match="sum_dtype: expected float64, or float32 with a "
                                         "float32 state"):
        BatchedEngine(cat, panto, **OPERATION, sum_dtype=np.float32)
