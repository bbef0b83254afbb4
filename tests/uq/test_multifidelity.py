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
