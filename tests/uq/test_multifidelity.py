"""Control-variate multifidelity estimates: unbiased, with the variance the theory predicts."""

import math

import numpy as np
import pytest

from uqcat.uq.multifidelity import control_variate, optimal_ratio, variance_ratio

N, M, REPS = 40, 400, 1500


def _pairs(rng, n, rho, scale_lo=2.0, shift_lo=1.0):
    """Bivariate normal (hi: mean 1, std 1; lo: correlated with ``rho``, other scale)."""
    a, b = rng.standard_normal((2, n))
    hi = 1.0 + a
    lo = shift_lo + scale_lo * (rho * a + math.sqrt(1.0 - rho**2) * b)
    return hi, lo


def _repeat(statistic, rho, seed=11, n=N, m=M):
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(REPS):
        hi, lo = _pairs(rng, m, rho)
        r = control_variate(hi[:n], lo, statistic=statistic)
        rows.append((r.estimate, r.std_error, r.hi_only, r.alpha))
    return np.array(rows)


def test_mean_is_unbiased_with_the_predicted_variance():
    rho = 0.95
    est, se, hi_only, alpha = _repeat("mean", rho).T
    predicted = (1.0 - (1.0 - N / M) * rho**2) / N  # sigma_hi = 1
    assert abs(est.mean() - 1.0) < 4.0 * math.sqrt(predicted / REPS)
    # the spread of the estimates is the theory's (chi-square: about 4 % relative here)
    assert est.var(ddof=1) == pytest.approx(predicted, rel=0.15)
    assert hi_only.var(ddof=1) == pytest.approx(1.0 / N, rel=0.15)
    # the reported standard error is right on average, the weight near rho sigma_hi / sigma_lo
    assert np.mean(se**2) == pytest.approx(predicted, rel=0.15)
    assert np.median(alpha) == pytest.approx(rho / 2.0, rel=0.05)


@pytest.mark.parametrize("n", [40, 200])
def test_variance_is_unbiased_and_reduced(n):
    rho, m = 0.95, 10 * n
    est, se, hi_only, _ = _repeat("variance", rho, seed=12, n=n, m=m).T
    # normal outputs: Var(S^2) = 2 sigma^4 / (n - 1) for the high-fidelity sample alone
    assert hi_only.var(ddof=1) == pytest.approx(2.0 / (n - 1), rel=0.15)
    assert abs(est.mean() - 1.0) < 4.0 * est.std(ddof=1) / math.sqrt(REPS)
    # the sample variances correlate with about rho^2: the reduction follows
    predicted = 2.0 / (n - 1) * (1.0 - (1.0 - n / m) * rho**4)
    assert est.var(ddof=1) == pytest.approx(predicted, rel=0.2)
    assert est.var(ddof=1) / hi_only.var(ddof=1) == pytest.approx(
        1.0 - (1.0 - n / m) * rho**4, rel=0.2)  # 0.27: a fourfold gain
    # the standard error from plug-in fourth moments is optimistic, as the docstring says
    # (the moments are estimated low and alpha's own error is not counted): over seeds, the
    # mean squared error estimate is 0.76-0.83 of the true variance at 40 pairs and
    # 0.90-0.97 at 200
    calibration = np.mean(se**2) / est.var(ddof=1)
    assert (0.85 if n >= 200 else 0.7) < calibration < 1.0


def test_an_uncorrelated_low_fidelity_model_changes_almost_nothing():
    est, _, hi_only, alpha = _repeat("mean", 0.0, seed=13).T
    assert np.median(np.abs(alpha)) < 0.1
    assert est.var(ddof=1) == pytest.approx(hi_only.var(ddof=1), rel=0.1)


def test_std_and_the_result_fields():
    rng = np.random.default_rng(5)
    hi, lo = _pairs(rng, 2000, 0.99)
    v = control_variate(hi[:100], lo, statistic="variance")
    s = control_variate(hi[:100], lo, statistic="std")
    assert s.estimate == pytest.approx(math.sqrt(v.estimate))
    assert s.std_error == pytest.approx(v.std_error / (2.0 * s.estimate))
    assert s.n_hi == 100 and s.n_lo == 2000 and s.rho == pytest.approx(0.99, abs=0.01)
    assert s.interval[0] < s.estimate < s.interval[1]
    assert s.equivalent_hi_trials > 10 * s.n_hi  # rho = 0.99, M = 20 N
    assert control_variate(hi[:100], lo[:100]).alpha == 0.0  # no extra sample, no change
    assert control_variate(hi[:100], lo[:100]).estimate == pytest.approx(hi[:100].mean())
    assert type(s).from_dict(s.to_dict()) == s


@pytest.mark.parametrize("args, kwargs, match", [
    ((np.ones(3), np.ones(10)), {}, "at least 4"),
    ((np.arange(10.0), np.arange(5.0)), {}, "at least the 10 paired"),
    ((np.r_[np.arange(9.0), np.nan], np.arange(20.0)), {}, "finite"),
    ((np.arange(10.0), np.ones(20)), {}, "constant"),
    ((np.arange(10.0), np.arange(20.0)), {"statistic": "median"}, "statistic"),
])
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        control_variate(*args, **kwargs)


def test_allocation_formulas():
    # Peherstorfer et al. 2016, two models: r* = sqrt(rho^2 / (w (1 - rho^2)))
    assert optimal_ratio(0.995, 0.2) == pytest.approx(math.sqrt(0.995**2 / (0.2 * (1 - 0.995**2))))
    assert optimal_ratio(0.1, 0.5) == 1.0  # a poor low-fidelity model is not worth running
    assert variance_ratio(0.9, 0.1, 1.0) == pytest.approx(1.1)  # M = N: cost without gain
    r = optimal_ratio(0.995, 0.2)
    best = variance_ratio(0.995, 0.2, r)
    assert best < 0.35
    for other in (0.5 * r, 2.0 * r):
        assert variance_ratio(0.995, 0.2, other) > best
    with pytest.raises(ValueError, match="rho"):
        optimal_ratio(1.5, 0.2)
    with pytest.raises(ValueError, match="ratio"):
        variance_ratio(0.9, 0.2, 0.5)


# --- several low-fidelity models ------------------------------------------------------------
from uqcat.uq.analytic import Monomial  # noqa: E402
from uqcat.uq.multifidelity import (  # noqa: E402
    allocate,
    mf_estimate,
    mf_quantiles,
    mfmc_ratios,
)

ENSEMBLE = (Monomial(5), Monomial(4), Monomial(3))  # rho 0.9950 and 0.9750 with x^5
COSTS = (0.1, 0.01)


def _ensemble(rng, n):
    x = rng.random((max(n), 1))
    return [m(x[:k])[:, 0] for m, k in zip(ENSEMBLE, n, strict=True)]


def _big_pilot():
    return np.column_stack(_ensemble(np.random.default_rng(0), (100_000,) * 3))


def test_the_allocation_optimiser_reproduces_mfmc_in_closed_form():
    rho = [ENSEMBLE[0].correlation(m) for m in ENSEMBLE[1:]]
    assert rho == pytest.approx([0.99499, 0.97500], abs=1e-5)
    r = mfmc_ratios(rho, COSTS)
    a = allocate(_big_pilot(), COSTS, n_hi=30, estimator="mfmc", statistics=("mean",))
    assert a.used == (True, True)
    assert a.ratios == pytest.approx(r, rel=0.03)
    # Peherstorfer et al. (2016), Cor. 3.5: variance against MC of the same cost
    r2 = np.r_[1.0, np.square(rho), 0.0]
    c = np.r_[1.0, COSTS]
    theory = sum(math.sqrt(c[k] * (r2[k] - r2[k + 1])) for k in range(3)) ** 2
    assert a.variance_ratio == pytest.approx(theory, rel=0.02)  # 0.068: 15-fold
    # ACV-MF shares one parent and is worse here; a bad model is left out
    acv = allocate(_big_pilot(), COSTS, n_hi=30, estimator="acvmf", statistics=("mean",))
    assert a.variance_ratio < acv.variance_ratio < 0.2
    noise = np.random.default_rng(1).standard_normal(100_000)
    poor = allocate(np.column_stack([_big_pilot()[:, :2], noise]), (0.1, 0.01), n_hi=30)
    assert poor.used == (True, False) and poor.n[2] == 30
    with pytest.raises(ValueError, match="cost condition"):
        mfmc_ratios([0.99, 0.989], [0.2, 0.001])  # the first adds too little for its cost


@pytest.mark.parametrize("estimator", ["mfmc", "acvmf"])
def test_three_models_at_thirty_exact_trials_cover_the_truth(estimator):
    """Over repeated draws, the 95 % intervals of the mean and std (jackknife standard error,
    t with n_0 - 1 degrees of freedom) cover the closed forms; the variance falls as the
    allocation predicts."""
    n = allocate(_big_pilot(), COSTS, n_hi=30, estimator=estimator).n
    rng = np.random.default_rng(21)
    reps = 150
    truth = {"mean": ENSEMBLE[0].mean(), "std": ENSEMBLE[0].std()}
    rows = {s: [] for s in truth}
    for _ in range(reps):
        ys = _ensemble(rng, n)
        for s in truth:
            r = mf_estimate(ys, statistic=s, estimator=estimator)
            rows[s].append((r.estimate, r.hi_only, r.interval[0] <= truth[s] <= r.interval[1]))
    for s, exact in truth.items():
        est, hi_only, hit = np.array(rows[s]).T
        assert abs(est.mean() - exact) < 4 * est.std() / math.sqrt(reps)
        # measured at these 150 draws (binomial spread about 0.02): MFMC mean and std 0.933;
        # ACV-MF mean 0.933, std 0.887, short of the nominal level (docs/uq.md)
        floor = 0.85 if (estimator, s) == ("acvmf", "std") else 0.9
        assert floor <= hit.mean() <= 1.0, (s, hit.mean())
        assert est.var() / hi_only.var() < 0.1  # at 30 exact trials, a tenfold gain at least


def test_the_jackknife_is_honest_where_the_plug_in_error_is_not():
    rng = np.random.default_rng(22)
    n = (30, 191, 3045)
    hits = {"jackknife": [], "analytic": []}
    for _ in range(150):
        ys = _ensemble(rng, n)
        for error in hits:
            r = mf_estimate(ys, statistic="std", error=error)
            hits[error].append(r.interval[0] <= ENSEMBLE[0].std() <= r.interval[1])
    assert np.mean(hits["jackknife"]) >= 0.9
    assert np.mean(hits["analytic"]) < np.mean(hits["jackknife"])  # measured 0.87 against 0.955


def test_the_worth_compares_like_with_like():
    """With the jackknife, the exact trials' own error is the delete-one jackknife of their
    statistic, which measures the spread of a sample std of 30 where the plug-in formula
    falls short (so a worth from plug-in over jackknife errors was too small)."""
    rng = np.random.default_rng(23)
    y = rng.standard_normal(30)
    ys = [y, np.concatenate([y + 0.1 * rng.standard_normal(30), rng.standard_normal(300)])]
    r = mf_estimate(ys, statistic="std")
    theta = np.array([np.std(np.delete(y, i), ddof=1) for i in range(30)])
    jack = math.sqrt(29 / 30 * np.sum((theta - theta.mean()) ** 2))
    assert r.hi_only_std_error == pytest.approx(jack, rel=1e-12)
    # the worth's yardstick is the error of 30 exact trials from all trials' moments
    assert r.equivalent_hi_trials == pytest.approx(
        30 * (r.reference_std_error / r.std_error) ** 2, rel=1e-12)
    # the variance of the std of 30 standard normal draws, 1 - c4(30)^2
    n = 30
    c4 = math.sqrt(2 / (n - 1)) * math.exp(math.lgamma(n / 2) - math.lgamma((n - 1) / 2))
    truth = 1.0 - c4**2
    se2 = {"jackknife": [], "analytic": []}
    for _ in range(400):
        y = rng.standard_normal(n)
        ys = [y, np.concatenate([y + 0.3 * rng.standard_normal(n), rng.standard_normal(60)])]
        for error in se2:
            se2[error].append(mf_estimate(ys, statistic="std", error=error).hi_only_std_error**2)
    # measured: 1.04 and 0.82 of the truth
    assert abs(np.mean(se2["jackknife"]) / truth - 1.0) < 0.1
    assert np.mean(se2["analytic"]) / truth < 0.9
    # for a mean the two are the same
    m = {e: mf_estimate(ys, error=e).hi_only_std_error for e in se2}
    assert m["jackknife"] == pytest.approx(m["analytic"], rel=1e-12)


@pytest.mark.parametrize("population", ["normal", "heavy"])
def test_the_worth_is_measured_against_all_trials_moments(population):
    """The error of the plain estimate of 30 exact trials, which a worth divides by, from
    the multifidelity estimates of the variance and the fourth moment: as large on average
    as the spread of the 30 trials' own std (normal: 1 - c4^2; heavy-tailed, Student's t
    with 10 degrees of freedom, kurtosis 4 as nu's over 100 catenaries of scenario (d):
    measured over the draws) and far steadier from draw to draw than their own jackknife,
    whose fourth moment rests on 30 values. (With 6 degrees of freedom, an infinite eighth
    moment, the delta method's error of a std of 30 comes out a fifth to a third large,
    benchmarks/mf_reference_error.py.)"""
    rng = np.random.default_rng(5)
    n, draws = 30, 400

    def draw(size):
        return (rng.standard_normal(size) if population == "normal"
                else rng.standard_t(10, size) / math.sqrt(1.25))

    ref, jack, hi = [], [], []
    for _ in range(draws):
        y = draw(n)
        lo = np.concatenate([y + 0.2 * draw(n), draw(600)])
        r = mf_estimate([y, lo], statistic="std")
        ref.append(r.reference_std_error)
        jack.append(r.hi_only_std_error)
        hi.append(r.hi_only)
    ref, jack = np.array(ref), np.array(jack)
    if population == "normal":
        c4 = math.sqrt(2 / (n - 1)) * math.exp(math.lgamma(n / 2) - math.lgamma((n - 1) / 2))
        truth = 1.0 - c4**2
    else:
        truth = np.var(hi, ddof=1)
    assert abs(np.mean(ref**2) / truth - 1.0) < 0.1
    # measured: 0.95 and 0.97 of the truth; coefficients of variation 0.21 against 0.48
    # (normal), 0.34 against 0.94 (heavy)
    assert np.std(ref**2) / np.mean(ref**2) < 0.6 * np.std(jack**2) / np.mean(jack**2)


def test_probability_and_quantiles():
    rng = np.random.default_rng(23)
    n = (100, 640, 10_000)
    p_true = float(ENSEMBLE[0].exceedance(0.5))
    q_true = float(ENSEMBLE[0].quantile(0.9))
    hits, est, hi_only = [], [], []
    for _ in range(100):
        ys = _ensemble(rng, n)
        r = mf_estimate(ys, statistic="probability", threshold=0.5)
        hits.append(r.interval[0] <= p_true <= r.interval[1])
        est.append(r.estimate)
        hi_only.append(r.hi_only)
    assert abs(np.mean(est) - p_true) < 4 * np.std(est) / 10
    assert np.mean(hits) >= 0.85  # measured 0.925 over 200 draws
    assert np.var(est) < 0.4 * np.var(hi_only)
    res, rep = mf_quantiles(_ensemble(rng, n), [0.1, 0.9], n_resamples=300, rng=rng)
    assert rep.shape == (300, 2)
    assert res[1].method == "bootstrap" and res[1].parameter == 0.9
    assert abs(res[1].estimate - q_true) < 4 * res[1].std_error
    assert res[1].std_error < 0.5 * res[1].hi_only_std_error
    assert type(res[1]).from_dict(res[1].to_dict()) == res[1]


def test_an_exact_sample_without_events_falls_back_to_its_own_interval():
    rng = np.random.default_rng(24)
    ys = _ensemble(rng, (30, 300, 3000))
    r = mf_estimate(ys, statistic="probability", threshold=2.0)  # never exceeded
    assert r.method == "exact-only" and r.estimate == 0.0 and r.interval[1] > 0.05
    with pytest.raises(ValueError, match="at least the 30 paired"):
        mf_estimate([ys[0], ys[1][:20]])
    with pytest.raises(ValueError, match="estimator"):
        mf_estimate(ys, estimator="mlmc")
