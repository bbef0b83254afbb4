"""Multifidelity Monte Carlo: one high-fidelity model and one or more cheaper ones.

Sampling. Every model ``k`` is evaluated on the first ``n_k`` inputs of one random design
(``n_0`` for the high-fidelity model, ``n_k >= n_0`` for a low-fidelity one), so the first
``n_0`` rows are paired runs of every model. The estimator of a statistic ``s`` (mean,
unbiased variance, probability, quantile) of the high-fidelity model is the approximate
control variate (ACV; Gorodetsky, Geraci, Eldred & Jakeman, "A generalized approximate
control variate framework for multifidelity uncertainty quantification", J. Comput. Phys.
408 (2020) 109257, Eq. 9)

    s_MF = s_0(n_0) + sum_k alpha_k (s_k(n_k) - s_k(n_p(k))),

where ``s_k(m)`` is model ``k``'s statistic on the first ``m`` rows and ``p(k)`` the model
whose sample size is subtracted:

* ``"mfmc"`` (multifidelity Monte Carlo; Peherstorfer, Willcox & Gunzburger, "Optimal model
  management for multifidelity Monte Carlo estimation", SIAM J. Sci. Comput. 38 (2016)
  A3163, Eq. 3.2): the low-fidelity models sorted by ``n_k``, ``p(k)`` the one before
  (the high-fidelity model for the first); with two models it is the classical control
  variate;
* ``"acvmf"`` (Gorodetsky et al. 2020, Sec. 4.2, ACV-MF): ``p(k) = 0`` for every ``k``.

Whatever ``alpha``, the estimator is unbiased for the high-fidelity mean, variance or
probability. The weights are those that minimise its variance, ``alpha = -C^-1 c`` with
``C = Cov(Delta)``, ``c = Cov(Delta, s_0(n_0))`` (Gorodetsky et al. 2020, Eq. 11); then
``Var(s_MF) = V_0(n_0) - c^T C^-1 c``. On nested samples the covariance of model ``i``'s
statistic on ``a`` rows and model ``j``'s on ``b`` rows is ``G_ij(max(a, b))`` with

    mean, probability: G_ij(n) = sigma_ij / n,
    variance:          G_ij(n) = (mu22_ij - sigma_i^2 sigma_j^2) / n + 2 sigma_ij^2 / (n (n-1))

(``mu22_ij = E[(y_i - mu_i)^2 (y_j - mu_j)^2]``: the covariance of two U-statistics; Qian,
Peherstorfer, O'Malley, Vesselinov & Willcox, "Multifidelity Monte Carlo estimation of
variance and sensitivity indices", SIAM/ASA J. Uncertainty Quantification 6 (2018) 683,
Thm. 3.4), which gives ``C`` and ``c`` in closed form. The moments are plug-in estimates
from the ``n_0`` paired rows, so the weights and the standard error are estimates too; the
interval is ``estimate -/+ t_{n_0-1} std_error``. For the MFMC structure the optimal weights
are MFMC's ``rho_k sigma_0 / sigma_k`` (Peherstorfer et al., Thm. 2.4) up to estimation.

Quantiles (the ends of a coverage interval) and Lambda (Eq. 10 of the paper) are not means,
so their weights and standard errors come from a bootstrap that keeps the nesting: the rows
are split into blocks ``[n_(b-1), n_b)`` between consecutive sample sizes, and each block is
resampled with replacement within itself (every replicate has the same models on the same
rows as the data). The weights are ``-C^-1 c`` from the replicates' covariances, the
standard error the replicates' spread, the interval their percentiles.

Allocation. With the outputs of a pilot of paired runs and each model's cost relative to a
high-fidelity run (``w_k``), :func:`allocate` chooses the ratios ``r_k = n_k / n_0`` that
minimise the variance of the estimator against plain Monte Carlo of the same cost,
``Var_MF(n_0, r) (1 + sum w_k r_k) / V_0(n_0)``, over every subset of the low-fidelity
models (L-BFGS-B on ``log r``); :func:`mfmc_ratios` is Peherstorfer et al.'s closed form
(Thm. 3.4) for the mean, which the optimiser reproduces.

Calibration (``tests/uq/test_multifidelity.py``, repeated seeded draws from models with
known answers) is reported in ``docs/uq.md``.

This module knows nothing of catenaries: any models whose outputs are paired by input.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from uqcat.uq._results import ResultMixin
from uqcat.uq.sizing import z_value

__all__ = [
    "ESTIMATORS",
    "Allocation",
    "ControlVariateResult",
    "MultifidelityResult",
    "allocate",
    "control_variate",
    "mf_estimate",
    "mf_quantiles",
    "mfmc_ratios",
    "optimal_ratio",
    "variance_ratio",
]

STATISTICS = ("mean", "variance", "std")
ESTIMATORS = ("mfmc", "acvmf")
_LINEAR = ("mean", "variance", "std", "probability")


# --- sample structure ------------------------------------------------------------------------
def _parents(n: np.ndarray, estimator: str) -> np.ndarray:
    """``p(k)`` for every model (``p(0) = 0``): see the module docstring."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    par = np.zeros(n.size, dtype=int)
    if estimator == "mfmc":
        order = sorted(range(1, n.size), key=lambda k: (n[k], k))
        prev = 0
        for k in order:
            par[k] = prev
            prev = k
    return par


def _moment_terms(P: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """``A, B`` (each (K+1, K+1)) of ``G(n) = A / n + B / (n (n - 1))``.

    From the paired rows ``P`` (n_pairs, K+1), for ``kind`` "mean" (``A`` the sample
    covariance, ``B = 0``) or "variance" (the U-statistic terms of the module docstring).
    """
    n = P.shape[0]
    D = P - P.mean(axis=0)
    S = D.T @ D / (n - 1)
    if kind == "mean":
        return S, np.zeros_like(S)
    D2 = D**2
    var = np.diag(S)
    return D2.T @ D2 / n - np.outer(var, var), 2.0 * S**2


def _system(A: np.ndarray, B: np.ndarray, n: np.ndarray, par: np.ndarray,
            used: Sequence[int]) -> tuple[float, np.ndarray, np.ndarray]:
    """``V_0(n_0)``, ``c`` and ``C`` of the models ``used`` (float ``n`` allowed)."""

    def g(i: int, j: int, m: float) -> float:
        return A[i, j] / m + (B[i, j] / (m * (m - 1.0)) if B[i, j] else 0.0)

    u = list(used)
    c = np.array([g(0, k, n[k]) - g(0, k, n[par[k]]) for k in u])
    C = np.empty((len(u), len(u)))
    for a, k in enumerate(u):
        for b, m in enumerate(u):
            C[a, b] = (g(k, m, max(n[k], n[m])) - g(k, m, max(n[k], n[par[m]]))
                       - g(k, m, max(n[par[k]], n[m])) + g(k, m, max(n[par[k]], n[par[m]])))
    return g(0, 0, n[0]), c, C


def _solve(C: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``C^-1 c`` (least squares if ``C`` is singular)."""
    try:
        return np.linalg.solve(C, c)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(C, c, rcond=None)[0]


def _as_models(ys: Sequence[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """The models' outputs as flat float arrays and their sizes ``n`` (checked)."""
    arrays = [np.asarray(y, dtype=float).ravel() for y in ys]
    if len(arrays) < 2:
        raise ValueError("give the high-fidelity outputs and at least one low-fidelity model's")
    n = np.array([a.size for a in arrays])
    if n[0] < 4:
        raise ValueError(f"need at least 4 high-fidelity outputs, got {n[0]}")
    for k, a in enumerate(arrays[1:], start=1):
        if a.size < n[0]:
            raise ValueError(f"low-fidelity model {k} must hold at least the {n[0]} paired "
                             f"outputs, got {a.size}")
    if not all(np.isfinite(a).all() for a in arrays):
        raise ValueError("outputs must be finite (drop the failed trials of every model)")
    return arrays, n


# --- results ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MultifidelityResult(ResultMixin):
    """A multifidelity estimate of one statistic of the high-fidelity model.

    Attributes
    ----------
    statistic : str
        ``"mean"``, ``"variance"``, ``"std"``, ``"probability"`` or ``"quantile"``.
    estimator : {"mfmc", "acvmf"}
    estimate, std_error : float
    interval : (float, float)
        At ``level``: ``estimate -/+ t_(n_0-1) std_error`` (``"jackknife"``, ``"analytic"``;
        clipped to [0, 1] for a probability), the percentile interval of the replicates
        (``"bootstrap"``), or the Wilson interval of the exact trials alone (``"exact-only"``,
        a probability whose exact trials are all 0 or all 1).
    level : float
    hi_only, hi_only_std_error : float
        The statistic from the ``n[0]`` high-fidelity outputs alone, and its standard error
        by the same ``method`` (the delete-one jackknife of those outputs, or the plug-in
        formula).
    weights : tuple of float
        ``alpha_k`` of every low-fidelity model (0 for a model not used).
    n : tuple of int
        Sample size of every model (high-fidelity first).
    rho : tuple of float
        Correlation of each low-fidelity model's output with the high-fidelity one over the
        ``n[0]`` pairs.
    equivalent_hi_trials : float
        High-fidelity trials whose plain estimate has the same standard error,
        ``n[0] (reference_std_error / std_error)^2``.
    method : {"jackknife", "analytic", "bootstrap", "exact-only"}
        How ``std_error`` was obtained.
    parameter : float
        The quantile's probability or the probability's threshold (NaN otherwise).
    reference_std_error : float
        The standard error of the plain estimate from ``n[0]`` high-fidelity outputs, the
        yardstick of ``equivalent_hi_trials``. For a mean, variance, standard deviation or
        probability, from the multifidelity estimates of the output's moments (its variance
        and, for a variance or standard deviation, its fourth central moment; every model's
        trials inform them): ``hi_only_std_error`` estimates the same error from the ``n[0]``
        outputs alone, whose fourth moment 30 trials give poorly (``docs/uq.md``). For a
        quantile, ``hi_only_std_error``, the bootstrap's.
    """

    statistic: str
    estimator: str
    estimate: float
    std_error: float
    interval: tuple[float, float]
    level: float
    hi_only: float
    hi_only_std_error: float
    weights: tuple[float, ...]
    n: tuple[int, ...]
    rho: tuple[float, ...]
    equivalent_hi_trials: float
    method: str
    parameter: float = math.nan
    reference_std_error: float = math.nan


def _rho(arrays: list[np.ndarray], n0: int) -> tuple[float, ...]:
    """Correlation of each low-fidelity output with the high-fidelity one on ``n0`` pairs."""
    D = np.column_stack([a[:n0] for a in arrays])
    D = D - D.mean(axis=0)
    s = np.sqrt(np.einsum("ij,ij->j", D, D))
    if s[0] == 0:
        return tuple(0.0 for _ in arrays[1:])
    return tuple(float(D[:, 0] @ D[:, k] / (s[0] * s[k])) if s[k] > 0 else 0.0
                 for k in range(1, len(arrays)))


@functools.lru_cache(maxsize=256)
def _t(level: float, dof: int) -> float:
    """Student's ``t`` quantile of a two-sided interval at ``level`` (``dof`` at least 1)."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + level / 2.0, max(dof, 1)))


def _plain(a: np.ndarray, kind: str) -> float:
    """The plain estimate of one model's outputs: mean (``kind`` "mean") or unbiased variance."""
    return float(a.mean()) if kind == "mean" else float(np.var(a, ddof=1))


def _linear_core(arrays: list[np.ndarray], estimator: str, kind: str
                 ) -> tuple[float, float, float, np.ndarray]:
    """Estimate, its analytic variance, ``V_0(n_0)`` and the weights.

    For ``kind`` "mean" or "variance", the arrays nested as in :func:`mf_estimate`.
    """
    n = np.array([a.size for a in arrays])
    n0 = int(n[0])
    par = _parents(n, estimator)
    P = np.column_stack([a[:n0] for a in arrays])
    A, B = _moment_terms(P, kind)
    used = [k for k in range(1, n.size) if n[k] > n[par[k]] and A[k, k] > 0]
    v0, c, C = _system(A, B, n.astype(float), par, used)

    weights = np.zeros(n.size - 1)
    var = v0
    if used and v0 > 0:
        alpha = -_solve(C, c)
        var = max(v0 + float(c @ alpha), 0.0)
        weights[np.array(used) - 1] = alpha
    est = _plain(arrays[0], kind) + sum(
        weights[k - 1] * (_plain(arrays[k], kind) - _plain(arrays[k][:n[par[k]]], kind))
        for k in used)
    return float(est), float(var), float(v0), weights


def _jackknife(arrays: list[np.ndarray], fn: Callable[[list[np.ndarray]], float]) -> float:
    """Standard error of ``fn`` by the grouped delete-a-group jackknife.

    ``n_0`` groups, each one paired row and an equal share of every block of further rows
    (groups are i.i.d., so by the Efron-Stein inequality the variance estimate errs on the
    large side).
    """
    n = np.array([a.size for a in arrays])
    n0 = int(n[0])
    group = np.empty(int(n.max()), dtype=int)
    for a, b in _blocks(n):
        group[a:b] = np.arange(b - a) % n0
    theta = np.empty(n0)
    for g in range(n0):
        keep = group != g
        theta[g] = fn([y[keep[:y.size]] for y in arrays])
    return float(math.sqrt((n0 - 1) / n0 * np.sum((theta - theta.mean()) ** 2)))


def _reference_error(arrays: list[np.ndarray], estimator: str, kind: str, variance: float,
                     fallback: float) -> float:
    """Standard error of the plain estimate of ``n_0`` high-fidelity outputs, from moments.

    ``variance`` is the multifidelity estimate of the output's variance; for ``kind``
    ``"mean"`` the error is ``sqrt(variance / n_0)``. For ``"variance"`` it is that of the
    unbiased sample variance, ``sqrt(mu4 / n_0 - sigma^4 (n_0 - 3) / (n_0 (n_0 - 1)))``, with
    ``mu4`` the multifidelity estimate of the mean of ``(y - c)^4``: the high-fidelity
    outputs centred on the multifidelity estimate of their mean, each low-fidelity model's on
    the mean of all its outputs (centred on the mean of 30 outputs, the fourth moment comes
    out about 4 / n_0 short). ``fallback`` (the exact trials' own error) where the moments
    are not positive or not consistent (a kurtosis below 1).
    """
    n0 = arrays[0].size
    if not variance > 0:
        return fallback
    if kind == "mean":
        return math.sqrt(variance / n0)
    centre = [_linear_core(arrays, estimator, "mean")[0]] + [a.mean() for a in arrays[1:]]
    fourth = [(a - c) ** 4 for a, c in zip(arrays, centre, strict=True)]
    mu4 = _linear_core(fourth, estimator, "mean")[0]
    if not mu4 > variance**2:
        return fallback
    return math.sqrt(mu4 / n0 - variance**2 * (n0 - 3) / (n0 * (n0 - 1)))


def mf_estimate(
    ys: Sequence[np.ndarray],
    *,
    statistic: str = "mean",
    estimator: str = "mfmc",
    threshold: float = 0.0,
    level: float = 0.95,
    error: str = "jackknife",
) -> MultifidelityResult:
    """Multifidelity estimate of the high-fidelity mean, variance, std or ``P(Y > t)``.

    Parameters
    ----------
    ys : sequence of array_like
        ``ys[0]`` shape (n_0,): the high-fidelity outputs on the first ``n_0`` rows of a
        random design; ``ys[k]`` shape (n_k,), ``n_k >= n_0``: low-fidelity model ``k`` on
        the first ``n_k`` rows of the same design.
    statistic : {"mean", "variance", "std", "probability"}
        ``"probability"``: ``P(Y > threshold)``, each model's indicator of its own output
        above ``threshold`` as its control variate.
    estimator : {"mfmc", "acvmf"}
    threshold : float
        For ``"probability"``.
    level : float
        Level of the interval.
    error : {"jackknife", "analytic"}
        Standard error from the grouped jackknife of the whole estimator (the weights
        re-estimated in every replicate; default) or the plug-in formula of the module
        docstring (optimistic at small ``n_0``: it ignores the weights' own error).

    Returns
    -------
    MultifidelityResult

    Raises
    ------
    ValueError
        Fewer than 4 pairs, a low-fidelity model with fewer outputs than the pairs,
        non-finite values, an unknown statistic, estimator or error, a level outside
        (0, 1).
    """
    if statistic not in _LINEAR:
        raise ValueError(f"statistic must be one of {', '.join(_LINEAR)}, got {statistic!r}")
    if error not in ("jackknife", "analytic"):
        raise ValueError(f"error must be 'jackknife' or 'analytic', got {error!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
    arrays, n = _as_models(ys)
    _parents(n, estimator)
    if statistic == "probability":
        arrays = [(a > threshold).astype(float) for a in arrays]
    n0 = int(n[0])
    kind = "variance" if statistic in ("variance", "std") else "mean"
    est, var, v0, weights = _linear_core(arrays, estimator, kind)
    hi_only = _plain(arrays[0], kind)
    se, se_hi = math.sqrt(var), math.sqrt(max(v0, 0.0))
    rho = _rho(arrays, n0)
    if statistic == "probability":
        if v0 == 0.0:  # every exact trial on one side: no covariance to estimate
            from uqcat.uq.montecarlo import exceedance

            e = exceedance(arrays[0], 0.5, confidence=level)
            se = (e.high - e.low) / (2.0 * z_value(1.0 - level))
            return MultifidelityResult(
                statistic=statistic, estimator=estimator, estimate=e.probability,
                std_error=se, reference_std_error=se,
                interval=(e.low, e.high), level=level, hi_only=e.probability,
                hi_only_std_error=0.0, weights=tuple(0.0 for _ in weights),
                n=tuple(int(m) for m in n), rho=rho, equivalent_hi_trials=float(n0),
                method="exact-only", parameter=float(threshold))
        est = min(max(est, 0.0), 1.0)
    variance = est if kind == "variance" else _linear_core(arrays, estimator, "variance")[0]
    se_ref = _reference_error(arrays, estimator, kind, variance, se_hi)
    if statistic == "std":
        est, hi_only = math.sqrt(max(est, 0.0)), math.sqrt(hi_only)
        se = se / (2.0 * est) if est > 0 else math.inf
        se_hi = se_hi / (2.0 * hi_only) if hi_only > 0 else math.inf
        se_ref = se_ref / (2.0 * est) if est > 0 else math.inf
    if error == "jackknife":
        def fn(reduced: list[np.ndarray]) -> float:
            e = _linear_core(reduced, estimator, kind)[0]
            return math.sqrt(max(e, 0.0)) if statistic == "std" else e

        def fn_hi(reduced: list[np.ndarray]) -> float:
            e = _plain(reduced[0], kind)
            return math.sqrt(max(e, 0.0)) if statistic == "std" else e

        se = _jackknife(arrays, fn)
        if kind == "variance":
            # the exact trials' own error by the same jackknife, so that the worth compares
            # like with like (the plug-in error of a standard deviation from 30 trials is
            # about 20 % short of its spread, docs/uq.md; for a mean it is the jackknife's)
            se_hi = _jackknife(arrays[:1], fn_hi)
    half = _t(level, n0 - 1) * se
    low, high = est - half, est + half
    if statistic == "probability":
        low, high = max(low, 0.0), min(high, 1.0)
    equivalent = n0 * (se_ref / se) ** 2 if se > 0 else math.inf
    return MultifidelityResult(
        statistic=statistic, estimator=estimator, estimate=float(est), std_error=float(se),
        interval=(float(low), float(high)), level=level, hi_only=float(hi_only),
        hi_only_std_error=float(se_hi), weights=tuple(float(w) for w in weights),
        n=tuple(int(m) for m in n), rho=rho, equivalent_hi_trials=float(equivalent),
        method=error, parameter=float(threshold) if statistic == "probability" else math.nan,
        reference_std_error=float(se_ref))


def _blocks(n: np.ndarray) -> list[tuple[int, int]]:
    """Row ranges ``[a, b)`` between consecutive distinct sample sizes (from 0)."""
    edges = [0, *sorted(set(int(m) for m in n))]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def mf_quantiles(
    ys: Sequence[np.ndarray],
    probs: Sequence[float],
    *,
    estimator: str = "mfmc",
    level: float = 0.95,
    n_resamples: int = 1000,
    rng: np.random.Generator | int | None = None,
) -> tuple[list[MultifidelityResult], np.ndarray]:
    """Multifidelity quantiles of the high-fidelity output, from a nested bootstrap.

    Parameters
    ----------
    ys : sequence of array_like
        As for :func:`mf_estimate`.
    probs : sequence of float in (0, 1)
        Quantile levels (``numpy.quantile``, linear interpolation).
    estimator, level : as for :func:`mf_estimate`
    n_resamples : int
        Bootstrap replicates (at least 50).
    rng : numpy Generator or seed

    Returns
    -------
    results : list of MultifidelityResult
        One per entry of ``probs`` (``method="bootstrap"``).
    replicates : ndarray, shape (n_resamples, len(probs))
        The estimator on every replicate, with the weights of the data; for functions of
        several quantiles (Lambda: :func:`uqcat.uq.coverage.lambda_spread`).
    """
    if n_resamples < 50:
        raise ValueError(f"n_resamples must be at least 50, got {n_resamples}")
    p = np.asarray(probs, dtype=float).ravel()
    if p.size == 0 or not ((p > 0) & (p < 1)).all():
        raise ValueError(f"quantile levels must lie in (0, 1), got {list(p)}")
    arrays, n = _as_models(ys)
    par = _parents(n, estimator)
    gen = np.random.default_rng(rng)
    blocks = _blocks(n)
    n0 = int(n[0])
    K = n.size - 1
    # statistic of model k on its own n_k rows and on its parent's n_p(k) rows
    sizes = {k: (int(n[k]), int(n[par[k]])) for k in range(1, K + 1)}

    def stats_of(idx: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``q0`` shape (P, R) and ``Delta`` (P, R, K) on replicate rows ``idx`` (R, n_max)."""
        def q(k: int, m: int) -> np.ndarray:
            a = arrays[k]
            x = a[:m][None, :] if idx is None else a[idx[:, :m]]
            return np.quantile(x, p, axis=1)  # (P, R)

        q0 = q(0, n0)
        delta = np.stack([q(k, sizes[k][0]) - q(k, sizes[k][1]) for k in range(1, K + 1)],
                         axis=-1)
        return q0, delta

    q0_d, delta_d = stats_of(None)
    q0_r, delta_r = [], []
    batch = max(1, 2_000_000 // max(1, int(n.max())))
    done = 0
    while done < n_resamples:
        r = min(batch, n_resamples - done)
        idx = np.concatenate([a + gen.integers(0, b - a, size=(r, b - a)) for a, b in blocks],
                             axis=1)
        q0, dl = stats_of(idx)
        q0_r.append(q0)
        delta_r.append(dl)
        done += r
    q0_all = np.concatenate(q0_r, axis=1)  # (P, R)
    dl_all = np.concatenate(delta_r, axis=1)  # (P, R, K)
    rho = _rho(arrays, n0)
    results, reps = [], []
    for i, pi in enumerate(p):
        used = [k for k in range(1, K + 1) if sizes[k][0] > sizes[k][1]
                and np.ptp(dl_all[i, :, k - 1]) > 0]
        weights = np.zeros(K)
        if used:
            cols = np.array(used) - 1
            M = np.cov(np.column_stack([q0_all[i], dl_all[i][:, cols]]), rowvar=False)
            weights[cols] = -_solve(M[1:, 1:], M[1:, 0])
        est = float(q0_d[i, 0] + delta_d[i, 0] @ weights)
        rep = q0_all[i] + dl_all[i] @ weights
        se, se_hi = float(rep.std(ddof=1)), float(q0_all[i].std(ddof=1))
        lo_q, hi_q = np.quantile(rep, [0.5 - level / 2.0, 0.5 + level / 2.0])
        results.append(MultifidelityResult(
            statistic="quantile", estimator=estimator, estimate=est, std_error=se,
            interval=(float(lo_q), float(hi_q)), level=level, hi_only=float(q0_d[i, 0]),
            hi_only_std_error=se_hi, weights=tuple(float(w) for w in weights),
            n=tuple(int(m) for m in n), rho=rho,
            equivalent_hi_trials=float(n0 * (se_hi / se) ** 2) if se > 0 else math.inf,
            method="bootstrap", parameter=float(pi), reference_std_error=se_hi))
        reps.append(rep)
    return results, np.column_stack(reps)


# --- allocation ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Allocation(ResultMixin):
    """Sample sizes chosen from a pilot.

    Attributes
    ----------
    estimator : {"mfmc", "acvmf"}
    n : tuple of int
        Sample size of every model for the given ``n_0`` (high-fidelity first; a
        low-fidelity model left out has ``n_0`` here and is not worth running beyond the
        pilot).
    used : tuple of bool
        Which low-fidelity models the allocation keeps.
    ratios : tuple of float
        ``n_k / n_0`` before rounding (1 for a model left out).
    cost_ratios : tuple of float
        ``w_k``, the low-fidelity costs per run against a high-fidelity run.
    variance_ratio : float
        Predicted variance against plain Monte Carlo of the same cost (averaged over the
        statistics the allocation was made for); below 1 the low-fidelity models pay.
    """

    estimator: str
    n: tuple[int, ...]
    used: tuple[bool, ...]
    ratios: tuple[float, ...]
    cost_ratios: tuple[float, ...]
    variance_ratio: float


def _work_ratio(terms: list[tuple[np.ndarray, np.ndarray]], n0: float, r: np.ndarray,
                w: np.ndarray, subset: Sequence[int], estimator: str) -> float:
    """Mean over ``terms`` of ``Var_MF (1 + w.r) / V_0(n_0)``.

    The models outside ``subset`` are not run.
    """
    K = w.size
    rr = np.ones(K)
    rr[np.array(subset, dtype=int) - 1] = r
    n = n0 * np.concatenate([[1.0], rr])
    par = _parents(n, estimator)
    cost = 1.0 + float(w[np.array(subset, dtype=int) - 1] @ r) if subset else 1.0
    out = 0.0
    for A, B in terms:
        v0, c, C = _system(A, B, n, par, subset)
        var = v0 + float(c @ -_solve(C, c)) if subset else v0
        out += max(var, 0.0) * cost / v0
    return out / len(terms)


def _starts(A: np.ndarray, w: np.ndarray, subset: Sequence[int], max_ratio: float
            ) -> list[np.ndarray]:
    """Starting points of the optimiser (``log r``).

    Ratios growing as the correlation falls, and the MFMC closed form where its conditions
    hold.
    """
    sd = np.sqrt(np.diag(A))
    rho = np.array([abs(A[0, k]) / (sd[0] * sd[k]) for k in subset])
    rank = np.argsort(np.argsort(-rho))
    out = [np.log(np.minimum(base ** (rank + 1.0), max_ratio)) for base in (2.0, 10.0)]
    order = np.argsort(-rho)
    try:
        r = mfmc_ratios(np.minimum(rho[order], 1.0 - 1e-12), w[np.array(subset) - 1][order])
    except ValueError:
        return out
    x = np.empty(len(subset))
    x[order] = np.log(np.clip(r, 1.0 + 1e-9, max_ratio))
    return [x, *out]


def allocate(
    pilot: np.ndarray | Sequence[np.ndarray],
    cost_ratios: Sequence[float],
    *,
    n_hi: int,
    estimator: str = "mfmc",
    statistics: Sequence[str] = ("mean", "variance"),
    max_ratio: float = 1000.0,
) -> Allocation:
    """Sample sizes of the low-fidelity models for ``n_hi`` high-fidelity runs.

    Parameters
    ----------
    pilot : ndarray, shape (n_pilot, K+1), or a sequence of such arrays
        Paired outputs of every model (high-fidelity first) on the same inputs; several
        arrays (one per output) make the allocation minimise the mean of their variance
        ratios.
    cost_ratios : sequence of float, length K
        Cost of one run of each low-fidelity model against a high-fidelity run.
    n_hi : int
        High-fidelity runs, ``n_0``.
    estimator : {"mfmc", "acvmf"}
    statistics : sequence of {"mean", "variance"}
        The statistics whose variance ratios are averaged.
    max_ratio : float
        Upper bound of ``n_k / n_0``.

    Returns
    -------
    Allocation
    """
    from scipy.optimize import minimize

    pilots = [np.asarray(pilot, float)] if np.ndim(pilot) == 2 else [
        np.asarray(a, float) for a in pilot]
    w = np.asarray(cost_ratios, dtype=float).ravel()
    K = w.size
    for P in pilots:
        if P.ndim != 2 or P.shape[1] != K + 1:
            raise ValueError(f"pilot must have shape (n_pilot, {K + 1}), got {P.shape}")
        if P.shape[0] < 4 or not np.isfinite(P).all():
            raise ValueError("the pilot needs at least 4 finite paired rows")
    if not (w > 0).all():
        raise ValueError(f"cost ratios must be positive, got {list(w)}")
    if n_hi < 2 or max_ratio < 1:
        raise ValueError("n_hi must be at least 2 and max_ratio at least 1")
    terms = []
    for P in pilots:
        if np.ptp(P[:, 0]) == 0:
            continue  # a constant output: nothing to reduce
        for s in statistics:
            A, B = _moment_terms(P, "variance" if s in ("variance", "std") else s)
            terms.append((A, B))
    best = (1.0, (), np.zeros(0))
    if terms:
        lo_ok = [k for k in range(1, K + 1) if all(A[k, k] > 0 for A, _ in terms)]
        for size in range(1, len(lo_ok) + 1):
            for subset in itertools.combinations(lo_ok, size):
                def f(x: np.ndarray, subset: tuple[int, ...] = subset) -> float:
                    return _work_ratio(terms, float(n_hi), np.exp(x), w, subset, estimator)

                bounds = [(math.log(1.0 + 1e-9), math.log(max_ratio))] * size
                starts = _starts(terms[0][0], w, subset, max_ratio)
                for x0 in starts:
                    res = minimize(f, x0, method="L-BFGS-B", bounds=bounds)
                    if res.fun < best[0]:
                        best = (float(res.fun), subset, np.exp(res.x))
    value, subset, r = best
    ratios = np.ones(K)
    if subset:
        ratios[np.array(subset) - 1] = r
    n = [int(n_hi)] + [round(n_hi * x) for x in ratios]
    used = tuple(k in subset for k in range(1, K + 1))
    return Allocation(estimator=estimator, n=tuple(n), used=used,
                      ratios=tuple(float(x) for x in ratios),
                      cost_ratios=tuple(float(x) for x in w), variance_ratio=float(value))


def mfmc_ratios(rho: Sequence[float], cost_ratios: Sequence[float]) -> np.ndarray:
    """MFMC's optimal sample-size ratios for the mean (Peherstorfer et al. 2016, Thm. 3.4).

    ``r_k = sqrt(w_0 (rho_k^2 - rho_(k+1)^2) / (w_k (1 - rho_1^2)))`` with ``w_0 = 1`` and
    ``rho_(K+1) = 0``, for models ordered by decreasing ``|rho|`` that satisfy the
    theorem's conditions.

    Parameters
    ----------
    rho : sequence of float, length K
        Correlation of each low-fidelity model with the high-fidelity one, ``|rho|``
        strictly decreasing and below 1.
    cost_ratios : sequence of float, length K
        ``w_k``, the cost of a run of each low-fidelity model against a high-fidelity run.

    Returns
    -------
    ndarray, shape (K,)
        ``r_k = n_k / n_0`` before rounding.

    Raises
    ------
    ValueError
        If the lengths differ or are zero, the ``|rho|`` do not decrease strictly below 1,
        or the theorem's cost condition fails for a model.
    """
    rh = np.abs(np.asarray(rho, dtype=float).ravel())
    w = np.asarray(cost_ratios, dtype=float).ravel()
    if rh.size != w.size or rh.size == 0:
        raise ValueError("give one correlation and one cost ratio per low-fidelity model")
    if not (np.diff(rh) < 0).all() or rh[0] >= 1:
        raise ValueError("the correlations must decrease strictly, below 1")
    r2 = np.concatenate([[1.0], rh**2, [0.0]])
    c = np.concatenate([[1.0], w])
    for k in range(1, rh.size + 1):
        if not c[k - 1] / c[k] > (r2[k - 1] - r2[k]) / (r2[k] - r2[k + 1]):
            raise ValueError(f"the cost condition of Thm. 3.4 fails for model {k}")
    return np.sqrt((r2[1:-1] - r2[2:]) / (w * (1.0 - r2[1])))


# --- two models ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControlVariateResult(ResultMixin):
    """A two-model control-variate estimate (:func:`control_variate`).

    Attributes
    ----------
    statistic : {"mean", "variance", "std"}
    estimate, std_error : float
    interval : (float, float)
        ``estimate -/+ t std_error`` at ``level``.
    level : float
    hi_only, hi_only_std_error : float
    alpha : float
        Control-variate weight.
    rho : float
        Correlation of the two models' outputs over the pairs.
    rho_statistic : float
        Correlation of the two models' statistics on the pairs.
    n_hi, n_lo : int
    equivalent_hi_trials : float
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


def control_variate(
    y_hi: np.ndarray,
    y_lo: np.ndarray,
    *,
    statistic: str = "mean",
    level: float = 0.95,
) -> ControlVariateResult:
    """Two-model estimate ``s_hi(N) + alpha (s_lo(M) - s_lo(N))``.

    :func:`mf_estimate` with one low-fidelity model and the analytic standard error.

    Parameters
    ----------
    y_hi : array_like, shape (N,)
    y_lo : array_like, shape (M,), M >= N (its first ``N`` paired with ``y_hi``)
    statistic : {"mean", "variance", "std"}
    level : float
        Level of the interval.

    Returns
    -------
    ControlVariateResult

    Raises
    ------
    ValueError
        As :func:`mf_estimate`, and for a constant low-fidelity output over the pairs.
    """
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {', '.join(STATISTICS)}, got {statistic!r}")
    r = mf_estimate([y_hi, y_lo], statistic=statistic, level=level, error="analytic")
    hi = np.asarray(y_hi, float).ravel()
    lo = np.asarray(y_lo, float).ravel()[:hi.size]
    A, B = _moment_terms(np.column_stack([hi, lo]),
                         "mean" if statistic == "mean" else "variance")
    if not A[1, 1] > 0:
        raise ValueError("the low-fidelity output is constant over the pairs")
    n = hi.size
    G = A / n + B / (n * (n - 1))
    rho_stat = float(G[0, 1] / math.sqrt(G[0, 0] * G[1, 1])) if G[0, 0] > 0 else 0.0
    return ControlVariateResult(
        statistic=statistic, estimate=r.estimate, std_error=r.std_error, interval=r.interval,
        level=level, hi_only=r.hi_only, hi_only_std_error=r.hi_only_std_error,
        alpha=r.weights[0], rho=r.rho[0], rho_statistic=rho_stat, n_hi=r.n[0], n_lo=r.n[1],
        equivalent_hi_trials=r.equivalent_hi_trials)


def optimal_ratio(rho: float, cost_ratio: float) -> float:
    """``M / N`` minimising the mean estimator's variance for a budget (at least 1).

    ``sqrt(rho^2 / (w (1 - rho^2)))`` with ``w = cost_ratio``, the two-model case of
    :func:`mfmc_ratios`, raised to 1 when smaller.

    Parameters
    ----------
    rho : float
        Correlation of the two models' outputs, in [-1, 1].
    cost_ratio : float
        ``c_lo / c_hi``, positive.

    Returns
    -------
    float
        ``M / N`` before rounding; ``inf`` for ``|rho| = 1``.

    Raises
    ------
    ValueError
        For ``rho`` outside [-1, 1] or a cost ratio that is not positive.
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

    Parameters
    ----------
    rho : float
        Correlation of the two models' outputs.
    cost_ratio : float
        ``c_lo / c_hi``, positive.
    ratio : float
        ``M / N``, at least 1.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        For a ratio below 1 or a cost ratio that is not positive.
    """
    if not ratio >= 1.0:
        raise ValueError(f"ratio M / N must be at least 1, got {ratio!r}")
    if not cost_ratio > 0.0:
        raise ValueError(f"cost_ratio must be positive, got {cost_ratio!r}")
    return (1.0 + cost_ratio * ratio) * (1.0 - (1.0 - 1.0 / ratio) * rho**2)
