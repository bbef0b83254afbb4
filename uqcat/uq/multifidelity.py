"""Two-model control-variate (multifidelity) Monte Carlo estimates of a mean or a variance.

A high-fidelity model is evaluated on ``N`` inputs and a cheaper, correlated low-fidelity
model on the same ``N`` inputs and on ``M - N`` more from the same distribution. The
estimator

    s_MF = s_hi(N) + alpha (s_lo(M) - s_lo(N)),

with ``s`` the sample mean or the unbiased sample variance, is unbiased for the high-fidelity
statistic whatever ``alpha``; the ``alpha`` that minimises its variance and that variance are

    alpha* = (C(N) - C(M)) / (V_lo(N) - V_lo(M)),
    Var(s_MF) = V_hi(N) - (C(N) - C(M))^2 / (V_lo(N) - V_lo(M)),

where ``V(n)`` is the variance of the statistic on ``n`` samples and ``C(n)`` the covariance
of the two models' statistics on the same ``n`` samples (the nested samples make
``Cov(s(N), s(M)) = V(M)``). For the mean ``V(n) = sigma^2 / n`` and ``C(n) = sigma_hl / n``
(Peherstorfer, Willcox & Gunzburger, "Optimal model management for multifidelity Monte Carlo
estimation", SIAM J. Sci. Comput. 38 (2016) A3163); for the variance, with the central
moments ``mu4`` and ``mu22 = E[(y_hi - mu_hi)^2 (y_lo - mu_lo)^2]``,

    V(n) = (mu4 - sigma^4) / n + 2 sigma^4 / (n (n - 1)),
    C(n) = (mu22 - sigma_hi^2 sigma_lo^2) / n + 2 sigma_hl^2 / (n (n - 1))

(the covariance of two U-statistics; Qian et al., "Multifidelity Monte Carlo estimation of
variance and sensitivity indices", SIAM/ASA J. Uncertainty Quantification 6 (2018) 683).
The moments are plug-in estimates from the ``N`` pairs, so ``alpha`` and the standard error
are estimated too. The standard error is then somewhat optimistic: on normal outputs with
``rho = 0.95`` and ``M = 10 N`` (``tests/uq/test_multifidelity.py``), its square averages
0.76-0.83 of the estimator's true variance at ``N = 40`` and 0.90-0.97 at ``N = 200`` for
the variance, and within 15 % of it for the mean.

With correlation ``rho`` between the models and cost ratio ``w = c_lo / c_hi``, the ratio
``r = M / N`` that minimises the mean estimator's variance for a given budget is
``sqrt(rho^2 / (w (1 - rho^2)))`` and the variance against plain Monte Carlo of the same cost
is ``(1 + w r) (1 - (1 - 1 / r) rho^2)`` (Peherstorfer et al., Thm. 3.4 and Cor. 3.5 for two
models): :func:`optimal_ratio`, :func:`variance_ratio`.

This module knows nothing of catenaries: any two models whose outputs are paired by input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uqcat.uq._results import ResultMixin
from uqcat.uq.sizing import z_value

__all__ = ["ControlVariateResult", "control_variate", "optimal_ratio", "variance_ratio"]

STATISTICS = ("mean", "variance", "std")


@dataclass(frozen=True)
class ControlVariateResult(ResultMixin):
    """A control-variate estimate and what it gained.

    Attributes
    ----------
    statistic : {"mean", "variance", "std"}
    estimate, std_error : float
        The multifidelity estimate and its standard error (for ``"std"``, the square root of
        the variance estimate and the delta-method error).
    interval : (float, float)
        Normal interval ``estimate -/+ z std_error`` at ``level``.
    level : float
    hi_only, hi_only_std_error : float
        The same statistic from the ``n_hi`` high-fidelity outputs alone, and its standard
        error.
    alpha : float
        Control-variate weight used.
    rho : float
        Correlation of the two models' outputs over the pairs.
    rho_statistic : float
        Correlation of the two models' statistics (``rho`` for the mean; for the variance,
        that of the sample variances).
    n_hi, n_lo : int
        ``N`` pairs and ``M`` low-fidelity outputs in all.
    equivalent_hi_trials : float
        Number of high-fidelity trials whose plain estimate would have the same standard
        error, ``n_hi (hi_only_std_error / std_error)^2``.
    """

    statistic: str
    estimate: float
    std_error: float
    interval: tuple[float, float]
    level: float
    hi_only: float
    hi_only_std_error: float
    alpha: float
    rho: float
    rho_statistic: float
    n_hi: int
    n_lo: int
    equivalent_hi_trials: float


def _terms(y_hi: np.ndarray, y_lo: np.ndarray, statistic: str) -> np.ndarray:
    """Coefficients ``(a, b)`` of ``V_hi, V_lo, C`` as ``a / n + b / (n (n - 1))``, shape (3, 2)."""
    dh = y_hi - y_hi.mean()
    dl = y_lo - y_lo.mean()
    n = y_hi.size
    s_hh = float(dh @ dh) / (n - 1)
    s_ll = float(dl @ dl) / (n - 1)
    s_hl = float(dh @ dl) / (n - 1)
    if statistic == "mean":
        return np.array([[s_hh, 0.0], [s_ll, 0.0], [s_hl, 0.0]])
    m4h = float(np.mean(dh**4))
    m4l = float(np.mean(dl**4))
    m22 = float(np.mean(dh**2 * dl**2))
    return np.array([
        [m4h - s_hh**2, 2.0 * s_hh**2],
        [m4l - s_ll**2, 2.0 * s_ll**2],
        [m22 - s_hh * s_ll, 2.0 * s_hl**2],
    ])


def _at(terms: np.ndarray, n: int) -> np.ndarray:
    """``V_hi(n), V_lo(n), C(n)`` from :func:`_terms`."""
    return terms[:, 0] / n + terms[:, 1] / (n * (n - 1))


def control_variate(
    y_hi: np.ndarray,
    y_lo: np.ndarray,
    *,
    statistic: str = "mean",
    level: float = 0.95,
) -> ControlVariateResult:
    """Multifidelity estimate of the high-fidelity mean, variance or standard deviation.

    Parameters
    ----------
    y_hi : array_like, shape (N,)
        High-fidelity outputs on the first ``N`` inputs of a random design.
    y_lo : array_like, shape (M,), M >= N
        Low-fidelity outputs on the first ``M`` inputs of the same design (its first ``N``
        paired with ``y_hi``).
    statistic : {"mean", "variance", "std"}
    level : float
        Level of the normal interval.

    Returns
    -------
    ControlVariateResult

    Raises
    ------
    ValueError
        Fewer than 4 pairs, more pairs than low-fidelity outputs, non-finite values, a
        constant low-fidelity output or an unknown statistic.
    """
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {', '.join(STATISTICS)}, got {statistic!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
    hi = np.asarray(y_hi, dtype=float).ravel()
    lo_all = np.asarray(y_lo, dtype=float).ravel()
    n, m = hi.size, lo_all.size
    if n < 4:
        raise ValueError(f"need at least 4 high-fidelity outputs, got {n}")
    if m < n:
        raise ValueError(f"y_lo must hold at least the {n} paired outputs, got {m}")
    if not (np.isfinite(hi).all() and np.isfinite(lo_all).all()):
        raise ValueError("outputs must be finite (drop the failed trials of both models)")
    lo = lo_all[:n]
    kind = "mean" if statistic == "mean" else "variance"
    terms = _terms(hi, lo, kind)
    v_hi_n, v_lo_n, c_n = _at(terms, n)
    if not v_lo_n > 0.0:
        raise ValueError("the low-fidelity output is constant over the pairs")
    rho = float(np.corrcoef(hi, lo)[0, 1]) if np.ptp(hi) > 0 else 0.0
    rho_stat = float(c_n / math.sqrt(v_hi_n * v_lo_n)) if v_hi_n > 0 else 0.0

    def stat(y: np.ndarray) -> float:
        return float(y.mean()) if kind == "mean" else float(np.var(y, ddof=1))

    if m > n:
        _, v_lo_m, c_m = _at(terms, m)
        dv, dc = v_lo_n - v_lo_m, c_n - c_m
        alpha = dc / dv
        var = max(v_hi_n - dc**2 / dv, 0.0)
    else:
        alpha, var = 0.0, v_hi_n
    hi_only = stat(hi)
    est = hi_only + alpha * (stat(lo_all) - stat(lo))
    se, se_hi = math.sqrt(var), math.sqrt(v_hi_n)
    if statistic == "std":
        est, hi_only = math.sqrt(max(est, 0.0)), math.sqrt(hi_only)
        se = se / (2.0 * est) if est > 0 else math.inf
        se_hi = se_hi / (2.0 * hi_only) if hi_only > 0 else math.inf
    z = z_value(1.0 - level, "two")
    equivalent = n * (se_hi / se) ** 2 if se > 0 else math.inf
    return ControlVariateResult(
        statistic=statistic, estimate=est, std_error=se, interval=(est - z * se, est + z * se),
        level=level, hi_only=hi_only, hi_only_std_error=se_hi, alpha=float(alpha), rho=rho,
        rho_statistic=rho_stat, n_hi=n, n_lo=m, equivalent_hi_trials=float(equivalent))


def optimal_ratio(rho: float, cost_ratio: float) -> float:
    """``M / N`` minimising the mean estimator's variance for a budget (at least 1).

    ``rho`` the correlation of the two models, ``cost_ratio = c_lo / c_hi``.
    """
    if not -1.0 <= rho <= 1.0:
        raise ValueError(f"rho must lie in [-1, 1], got {rho!r}")
    if not cost_ratio > 0.0:
        raise ValueError(f"cost_ratio must be positive, got {cost_ratio!r}")
    if abs(rho) == 1.0:
        return math.inf
    return max(1.0, math.sqrt(rho**2 / (cost_ratio * (1.0 - rho**2))))


def variance_ratio(rho: float, cost_ratio: float, ratio: float) -> float:
    """Variance of the multifidelity mean against plain Monte Carlo of the same cost.

    ``(1 + w r) (1 - (1 - 1 / r) rho^2)`` with ``w = cost_ratio`` and ``r = ratio = M / N``;
    below 1 the low-fidelity model pays for itself.
    """
    if not ratio >= 1.0:
        raise ValueError(f"ratio M / N must be at least 1, got {ratio!r}")
    if not cost_ratio > 0.0:
        raise ValueError(f"cost_ratio must be positive, got {cost_ratio!r}")
    return (1.0 + cost_ratio * ratio) * (1.0 - (1.0 - 1.0 / ratio) * rho**2)
