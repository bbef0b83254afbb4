"""Variance-based sensitivity indices through SALib (Saltelli design, two steps).

Step 1, :func:`sobol_design`: the Saltelli design of :func:`SALib.sample.sobol.sample` on
the unit cube (the same rows, built with array operations; scrambled Sobol' points,
``N (k + 2)`` rows without second order, ``N (2k + 2)`` with, ``k`` the number of inputs or
groups), mapped through the inverse CDFs of the chaospy marginals (``dist.inv``), so that any
chaospy marginal works. The rows of
base sample ``i`` are ``i*step .. (i+1)*step - 1``: a prefix of the design is a smaller design,
which :func:`sobol_convergence` uses.

Step 2, after the expensive evaluations (through :func:`uqcat.uq.runner.run_trials`),
:func:`sobol_analyze`: :func:`SALib.analyze.sobol.analyze` per output, i.e. the first-order
estimator of Saltelli et al. (2010), Comput. Phys. Commun. 181:259-270, Table 2 (b), and the
total-effect estimator of Jansen (1999), Comput. Phys. Commun. 117:35-43 (Saltelli 2010,
Table 2 (f)), with bootstrap confidence intervals (normal approximation from
``num_resamples`` bootstrap replicates, as SALib computes them).

The indices assume independent inputs; a joint distribution with dependencies is refused.
Failed trials (NaN rows) cannot enter the Saltelli estimators: :func:`sobol_analyze` refuses
them with a clear message. An output that is constant over the design has no variance to
share out: its indices are NaN (not SALib's division by zero) and ``constant`` says so.

Multifidelity, :func:`sobol_analyze_mf`: the expensive model on the first ``N`` base samples
of a design and a cheap one on the first ``M >= N`` (Qian, Peherstorfer, O'Malley, Vesselinov
and Willcox, "Multifidelity Monte Carlo estimation of variance and sensitivity indices",
SIAM/ASA J. Uncertainty Quantification 6 (2018) 683-706). Every quantity the Saltelli/Jansen
indices are made of is a mean over base samples ``n`` of the centred outputs ``f``:

    p_n = (f(A_n) + f(B_n)) / 2,   q_n = (f(A_n)^2 + f(B_n)^2) / 2      (V = E q - (E p)^2)
    phi_n,g = f(B_n) (f(A_B^g_n) - f(A_n))          (Saltelli 2010, Table 2 (b): E = V_g)
    psi_n,g = (f(A_n) - f(A_B^g_n))^2 / 2           (Jansen 1999: E = VT_g)

so that with ``M = N`` the indices ``phi / V`` and ``psi / V`` are exactly SALib's (tested);
and, for Janon et al.'s (2014) first order, the means of ``f(B_n) f(A_B^g_n)``,
``(f(B_n) + f(A_B^g_n)) / 2`` and ``(f(B_n)^2 + f(A_B^g_n)^2) / 2``. By default the first
order is Saltelli's and Janon's combined with the weight of least bootstrap variance, index
by index: Saltelli's is the better for a small index, Janon's for a large one.
Each mean ``t`` gets the two-model control variate of multifidelity Monte Carlo (Peherstorfer,
Willcox and Gunzburger, SIAM J. Sci. Comput. 38 (2016) A3163; Qian et al. 2018, section 3)

    t_MF = t_hi(N) + alpha_t (t_lo(M) - t_lo(N)),   alpha_t = Cov(t_hi, t_lo) / Var(t_lo),

unbiased for ``E t_hi`` whatever the cheap model, with variance
``Var(t_hi) / N (1 - (1 - N / M) rho_t^2)``, ``rho_t`` the correlation of the two models'
terms over the ``N`` pairs (the weight ``alpha_t`` is estimated from them). The indices are
the ratios ``phi_MF / V_MF`` and ``psi_MF / V_MF`` (and Janon's of its means). Intervals: a
bootstrap over base samples, the pairs and the cheap-only samples resampled separately and
every weight re-estimated in each replicate (multinomial counts, so each replicate costs a
matrix product), normal approximation ``z std`` as SALib's.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from SALib.analyze import sobol as salib_analyze

from uqcat.uq._results import ResultMixin
from uqcat.uq.sampling import SeedLike, as_generator, names_of, unit_to_distribution

__all__ = ["SobolPlan", "SobolResult", "sobol_analyze", "sobol_analyze_mf", "sobol_convergence",
           "sobol_design"]

#: Names of the estimators, as summaries record them.
SALTELLI_JANSEN = ("saltelli2010-jansen1999 (SALib): first order Saltelli et al. 2010 Table 2 (b), "
                   "total Jansen 1999; bootstrap normal intervals")
MULTIFIDELITY = ("multifidelity control variate (Qian et al. 2018) of the Saltelli 2010 and "
                 "Jansen 1999 terms; bootstrap normal intervals")
#: The multifidelity estimator with the combined first order (``first_order="combined"``).
MULTIFIDELITY_COMBINED = ("multifidelity control variate (Qian et al. 2018) of the Saltelli "
                          "2010, Janon 2014 and Jansen 1999 terms, first order Saltelli's and "
                          "Janon's combined with the weight of least variance; bootstrap "
                          "normal intervals")
#: First-order estimators of :func:`sobol_analyze_mf`.
FIRST_ORDER = ("combined", "saltelli2010")


@dataclass
class SobolPlan(ResultMixin):
    """What :func:`sobol_analyze` needs to know about a Saltelli design.

    ``groups`` has one group name per input (SALib's ``problem["groups"]``) or is ``None``;
    ``factors`` are the names the indices refer to (groups, or inputs).
    """

    input_names: tuple[str, ...]
    n_base: int
    calc_second_order: bool
    groups: tuple[str, ...] | None = None
    factors: tuple[str, ...] = ()
    n_rows: int = 0

    @property
    def step(self) -> int:
        """Rows of the design per base sample: k + 2, or 2k + 2 with second order."""
        k = len(self.factors)
        return 2 * k + 2 if self.calc_second_order else k + 2

    def problem(self) -> dict[str, Any]:
        """The SALib problem dictionary on the unit cube."""
        prob: dict[str, Any] = {"num_vars": len(self.input_names),
                                "names": list(self.input_names),
                                "bounds": [[0.0, 1.0]] * len(self.input_names)}
        if self.groups is not None:
            prob["groups"] = list(self.groups)
        return prob


@dataclass
class SobolResult(ResultMixin):
    """Sobol' indices: arrays of shape ``(n_outputs, n_factors)``.

    ``S1_conf`` and ``ST_conf`` are half-widths of the ``conf_level`` intervals; ``S2`` and
    ``S2_conf`` are ``(n_outputs, k, k)`` when second order was computed, else empty.
    """

    factors: tuple[str, ...]
    output_names: tuple[str, ...]
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    conf_level: float
    n_base: int
    n_evaluations: int
    S2: np.ndarray = field(default_factory=lambda: np.empty(0))
    S2_conf: np.ndarray = field(default_factory=lambda: np.empty(0))
    estimator: str = SALTELLI_JANSEN
    #: per output: the outputs were constant over the design (indices NaN)
    constant: tuple[bool, ...] = ()
    #: multifidelity only: the cheap model's base samples and runs, the indices of the
    #: expensive runs alone (``*_hi``, same shapes as ``S1``) and the correlation of the two
    #: models' outputs over the paired runs, per output
    n_base_lo: int = 0
    n_evaluations_lo: int = 0
    S1_hi: np.ndarray = field(default_factory=lambda: np.empty(0))
    S1_hi_conf: np.ndarray = field(default_factory=lambda: np.empty(0))
    ST_hi: np.ndarray = field(default_factory=lambda: np.empty(0))
    ST_hi_conf: np.ndarray = field(default_factory=lambda: np.empty(0))
    rho: np.ndarray = field(default_factory=lambda: np.empty(0))


def _groups_per_input(groups: Mapping[str, Sequence[str]] | Sequence[str] | None,
                      names: tuple[str, ...]) -> tuple[str, ...] | None:
    if groups is None:
        return None
    if isinstance(groups, Mapping):
        owner: dict[str, str] = {}
        for g, members in groups.items():
            for m in members:
                if m not in names:
                    raise ValueError(f"group {g!r} names unknown input {m!r}")
                if m in owner:
                    raise ValueError(f"input {m!r} is in groups {owner[m]!r} and {g!r}")
                owner[m] = g
        missing = [n for n in names if n not in owner]
        if missing:
            raise ValueError(f"inputs {missing} belong to no group")
        return tuple(owner[n] for n in names)
    out = tuple(str(g) for g in groups)
    if len(out) != len(names):
        raise ValueError(f"{len(out)} group labels for {len(names)} inputs")
    return out


def _saltelli_unit(plan: SobolPlan, n_base: int, gen: np.random.Generator) -> np.ndarray:
    """The rows of :func:`SALib.sample.sobol.sample`, built with array operations.

    Scrambled, no skipped points. SALib's sampler loops over rows, groups and inputs in
    Python, which costs seconds for a few hundred inputs. Bit-identical to SALib's for the
    same generator (tested).
    """
    from scipy.stats import qmc

    if n_base & (n_base - 1):
        warnings.warn(f"the balance properties of Sobol' points need a power of 2 base "
                      f"samples, not {n_base}", stacklevel=3)
    d = len(plan.input_names)
    base = qmc.Sobol(d=2 * d, scramble=True, seed=gen).random(n_base)
    A, B = base[:, None, :d], base[:, None, d:]
    labels = np.array(plan.groups if plan.groups is not None else plan.input_names)
    swap = labels[None, :] == np.array(plan.factors)[:, None]  # (k, d): factor k's inputs
    blocks = [A, np.where(swap[None], B, A)]
    if plan.calc_second_order:
        blocks.append(np.where(swap[None], A, B))
    blocks.append(B)
    return np.concatenate(blocks, axis=1).reshape(-1, d)


def sobol_design(
    dist: Any,
    n_base: int,
    *,
    groups: Mapping[str, Sequence[str]] | Sequence[str] | None = None,
    names: Sequence[str] | None = None,
    calc_second_order: bool = False,
    rng: SeedLike = None,
) -> tuple[np.ndarray, SobolPlan]:
    """A Saltelli design for Sobol' indices.

    Parameters
    ----------
    dist : chaospy.Distribution or None
        Joint distribution of independent inputs; ``None``: uniform inputs on the open unit
        cube (for models that map them through their own inverse CDFs; ``names`` required).
    n_base : int
        Base sample size ``N`` (a power of two keeps the Sobol' balance properties).
    groups : mapping or sequence, optional
        ``{"group": ["x1", "x3"], ...}`` or one group label per input.
    names : sequence of str, optional
        Input names (default ``x1..xd``).
    calc_second_order : bool
        Also design for second-order indices.
    rng : Generator or int
        Seeds the scrambling (e.g. ``spawn(seed, "sobol/design")``).

    Returns
    -------
    X : ndarray, shape (n_rows, n_inputs)
        Design in the units of ``dist``.
    plan : SobolPlan
    """
    if getattr(dist, "stochastic_dependent", False):
        raise ValueError("Sobol' indices need independent inputs; the distribution has "
                         "dependencies")
    if dist is None and names is None:
        raise ValueError("a design on the unit cube (dist=None) needs the input names")
    input_names = names_of(dist, names) if dist is not None else tuple(names)  # type: ignore[arg-type]
    group_labels = _groups_per_input(groups, input_names)
    factors = (tuple(dict.fromkeys(group_labels)) if group_labels is not None else input_names)
    plan = SobolPlan(input_names=input_names, n_base=int(n_base),
                     calc_second_order=calc_second_order, groups=group_labels, factors=factors)
    U = _saltelli_unit(plan, int(n_base), as_generator(rng))
    lo, hi = np.nextafter(0.0, 1.0), np.nextafter(1.0, 0.0)
    U = np.clip(U, lo, hi)
    X = unit_to_distribution(dist, U) if dist is not None else U
    plan.n_rows = int(X.shape[0])
    return X, plan


def sobol_analyze(
    plan: SobolPlan,
    Y: Any,
    *,
    conf_level: float = 0.95,
    n_resamples: int = 1000,
    rng: SeedLike = None,
    output_names: Sequence[str] | None = None,
) -> SobolResult:
    """Sobol' indices from the outputs of a :func:`sobol_design` design.

    Parameters
    ----------
    plan : SobolPlan
    Y : array_like, shape (n_rows,) or (n_rows, n_outputs)
        Outputs in the design's row order (any prefix of whole base samples also works).
    conf_level : float
        Confidence level of the bootstrap intervals.
    n_resamples : int
        Bootstrap replicates.
    rng : Generator or int
        Seeds SALib's bootstrap (e.g. ``spawn(seed, "sobol/analyze")``).
    output_names : sequence of str, optional
        Default ``y1..ym``.
    """
    Y = np.asarray(Y, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.shape[0] % plan.step or Y.shape[0] == 0:
        raise ValueError(f"Y has {Y.shape[0]} rows, not a multiple of the design step "
                         f"{plan.step}")
    bad = ~np.isfinite(Y).all(axis=1)
    if bad.any():
        raise ValueError(f"{int(bad.sum())} trials failed (NaN/inf outputs); the Saltelli "
                         "estimators need every row: re-run or replace them first")
    names = (tuple(output_names) if output_names is not None
             else tuple(f"y{j + 1}" for j in range(Y.shape[1])))
    gen = as_generator(rng)
    k = len(plan.factors)
    m = Y.shape[1]
    S1, S1c, ST, STc = (np.empty((m, k)) for _ in range(4))
    S2 = np.empty((m, k, k)) if plan.calc_second_order else np.empty(0)
    S2c = np.empty((m, k, k)) if plan.calc_second_order else np.empty(0)
    constant = tuple(bool(np.ptp(Y[:, j]) == 0.0) for j in range(m))
    for j in range(m):
        seed = int(gen.integers(1, 2**31 - 1))  # SALib treats seed=0 as "no seed"
        if constant[j]:  # no variance to share out (SALib would divide by zero)
            S1[j] = S1c[j] = ST[j] = STc[j] = np.nan
            if plan.calc_second_order:
                S2[j] = S2c[j] = np.nan
            continue
        res = salib_analyze.analyze(plan.problem(), Y[:, j],
                                    calc_second_order=plan.calc_second_order,
                                    num_resamples=n_resamples, conf_level=conf_level,
                                    print_to_console=False, seed=seed)
        S1[j], S1c[j], ST[j], STc[j] = res["S1"], res["S1_conf"], res["ST"], res["ST_conf"]
        if plan.calc_second_order:
            S2[j], S2c[j] = res["S2"], res["S2_conf"]
    return SobolResult(factors=plan.factors, output_names=names, S1=S1, S1_conf=S1c, ST=ST,
                       ST_conf=STc, conf_level=float(conf_level),
                       n_base=Y.shape[0] // plan.step, n_evaluations=int(Y.shape[0]), S2=S2,
                       S2_conf=S2c, constant=constant)


def sobol_convergence(
    plan: SobolPlan,
    Y: Any,
    n_base_values: Sequence[int],
    *,
    conf_level: float = 0.95,
    n_resamples: int = 500,
    rng: SeedLike = None,
) -> list[SobolResult]:
    """Indices against the base sample size: :func:`sobol_analyze` on design prefixes.

    ``n_base_values`` must not exceed ``plan.n_base`` (powers of two keep the balance).
    """
    Y = np.asarray(Y, dtype=float)
    gen = as_generator(rng)
    out = []
    for nb in n_base_values:
        if not 1 <= nb <= plan.n_base:
            raise ValueError(f"n_base {nb} outside [1, {plan.n_base}]")
        out.append(sobol_analyze(plan, Y[: nb * plan.step], conf_level=conf_level,
                                 n_resamples=n_resamples, rng=gen))
    return out


def _outputs_2d(Y: Any, step: int, what: str) -> np.ndarray:
    Y = np.asarray(Y, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.shape[0] % step or Y.shape[0] == 0:
        raise ValueError(f"{what} has {Y.shape[0]} rows, not a multiple of the design step "
                         f"{step}")
    bad = ~np.isfinite(Y).all(axis=1)
    if bad.any():
        raise ValueError(f"{what}: {int(bad.sum())} trials failed (NaN/inf outputs); the "
                         "Saltelli estimators need every row: re-run or replace them first")
    return Y


def _terms(y: np.ndarray, step: int, k: int) -> np.ndarray:
    """Per base sample, the terms whose means make the indices: ``(n_base, 2 + 5 k)``.

    ``p, q, phi_1..k, psi_1..k`` (module docstring), then Janon's ``f(B) f(A_B^g)``,
    ``(f(B) + f(A_B^g)) / 2`` and ``(f(B)^2 + f(A_B^g)^2) / 2`` for each group ``g``; ``y``
    centred and scaled as SALib does (by its mean and std over every row).
    """
    sd = y.std()
    f = (y - y.mean()) / (sd if sd > 0 else 1.0)
    R = f.reshape(-1, step)
    A, B, AB = R[:, :1], R[:, step - 1:step], R[:, 1:k + 1]
    return np.hstack([(A + B) / 2, (A**2 + B**2) / 2, B * (AB - A), 0.5 * (A - AB) ** 2,
                      B * AB, (B + AB) / 2, (B**2 + AB**2) / 2])


def _indices(t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """First-order (Saltelli 2010) and total (Jansen 1999) indices from the means ``t``.

    ``t (..., 2 + 5 k)`` the (replicated) means of :func:`_terms`.
    """
    v = t[..., 1:2] - t[..., :1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return t[..., 2:2 + k] / v, t[..., 2 + k:2 + 2 * k] / v


def _janon(t: np.ndarray, k: int) -> np.ndarray:
    """First-order indices of Janon et al. (2014) from the means ``t (..., 2 + 5 k)``.

    ``(E[f(B) f(A_B^g)] - m_g^2) / (E[(f(B)^2 + f(A_B^g)^2) / 2] - m_g^2)`` with ``m_g`` the
    mean of ``(f(B) + f(A_B^g)) / 2``: the two runs that share the group's inputs, their own
    mean and variance. Asymptotically efficient among such estimators, its variance is
    small for a large index where Saltelli's is large (Janon, Klein, Lagnoux, Nodet and
    Prieur, ESAIM: Probab. Stat. 18 (2014) 342-364).
    """
    prod, mid, sq = (t[..., 2 + (2 + i) * k:2 + (3 + i) * k] for i in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        return (prod - mid**2) / (sq - mid**2)


def _combined(point: tuple[np.ndarray, np.ndarray], reps: tuple[np.ndarray, np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray]:
    """Two estimates of the same indices combined with the weight of least variance.

    ``point`` the two estimates ``(k,)``, ``reps`` their bootstrap replicates ``(r, k)``
    (from the same resamples). The weight ``w`` of the first, clipped to ``[0, 1]``,
    minimises the replicates' variance of ``w e1 + (1 - w) e2``; returns the combined point
    estimates and replicates.
    """
    (e1, e2), (b1, b2) = point, reps
    ok = np.isfinite(b1) & np.isfinite(b2)
    w = np.ones(e1.shape)
    for g in range(e1.size):
        if ok[:, g].sum() < 3:
            continue
        c = np.cov(b1[ok[:, g], g], b2[ok[:, g], g])
        den = c[0, 0] + c[1, 1] - 2 * c[0, 1]
        w[g] = np.clip((c[1, 1] - c[0, 1]) / den, 0.0, 1.0) if den > 0 else 1.0
    return w * e1 + (1 - w) * e2, w * b1 + (1 - w) * b2


def _control_variate(w_pair: np.ndarray, w_extra: np.ndarray | None, hi: np.ndarray,
                     lo: np.ndarray, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Multifidelity and high-fidelity-only means of every term.

    For weights of the pairs ``w_pair (r, n)`` and of the cheap-only samples
    ``w_extra (r, m - n)`` (counts of a resample, or ones): ``(r, n_terms)`` each.
    """
    lo_n = lo[:n]
    mh = w_pair @ hi / n
    ml_n = w_pair @ lo_n / n
    cov = w_pair @ (hi * lo_n) / n - mh * ml_n
    var = w_pair @ (lo_n * lo_n) / n - ml_n**2
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(var > 0, cov / var, 0.0)
    ml_m = ml_n * n if w_extra is None else w_pair @ lo_n + w_extra @ lo[n:]
    ml_m = ml_m / m
    return mh + alpha * (ml_m - ml_n), mh


def sobol_analyze_mf(
    plan: SobolPlan,
    Y_hi: Any,
    Y_lo: Any,
    *,
    conf_level: float = 0.95,
    n_resamples: int = 1000,
    rng: SeedLike = None,
    output_names: Sequence[str] | None = None,
    first_order: str = "combined",
) -> SobolResult:
    """Multifidelity Sobol' indices (first order and total).

    An expensive model on ``N`` base samples of a design, a cheap correlated one on
    ``M >= N`` (the first ``N`` the same).

    Parameters
    ----------
    plan : SobolPlan
        The design's plan (without second order).
    Y_hi : array_like, shape (N * step,) or (N * step, n_outputs)
        The expensive model's outputs on the first ``N`` base samples, in row order.
    Y_lo : array_like, shape (M * step,) or (M * step, n_outputs)
        The cheap model's outputs (same outputs, same order) on the first ``M`` base samples.
    conf_level : float
        Level of the bootstrap intervals.
    n_resamples : int
        Bootstrap replicates.
    rng : Generator or int
        Seeds the bootstrap (e.g. ``spawn(seed, "sobol/analyze")``).
    output_names : sequence of str, optional
    first_order : {"combined", "saltelli2010"}
        The first-order estimator: Saltelli's (2010, SALib's), or that combined with
        Janon's (2014) with the weight of least bootstrap variance for each index (the
        default). Saltelli's has a small variance for a small index and a large one for a
        large index (about ``S^2 + 2 S`` a base sample for an additive Gaussian model, ``S``
        the index), Janon's the reverse (``(1 - S^2)^2``); the combination does about as
        well as the better of them (docs/uq.md: a third of Saltelli's standard deviation on
        an index of 0.78, the same on small ones), which matters where one group carries
        most of the variance (the dropper lengths of nu).

    Returns
    -------
    SobolResult
        ``S1``, ``ST`` (and their half-widths) from the multifidelity estimator,
        ``S1_hi``, ``ST_hi`` from the expensive runs alone (the same estimators and
        bootstrap; with ``first_order = "saltelli2010"``, SALib's point estimates), ``rho``
        the correlation of the outputs over the pairs, ``n_base`` = ``N``, ``n_base_lo`` =
        ``M``.
    """
    from scipy.stats import norm

    if plan.calc_second_order:
        raise ValueError("the multifidelity estimator gives first-order and total indices "
                         "only: design without second order")
    if first_order not in FIRST_ORDER:
        raise ValueError(f"first_order: expected one of {', '.join(FIRST_ORDER)}, got "
                         f"{first_order!r}")
    step, k = plan.step, len(plan.factors)
    Yh = _outputs_2d(Y_hi, step, "Y_hi")
    Yl = _outputs_2d(Y_lo, step, "Y_lo")
    n, m_base = Yh.shape[0] // step, Yl.shape[0] // step
    if Yl.shape[1] != Yh.shape[1]:
        raise ValueError(f"Y_hi has {Yh.shape[1]} outputs, Y_lo {Yl.shape[1]}")
    if m_base < n:
        raise ValueError(f"the cheap model has {m_base} base samples, fewer than the "
                         f"expensive one's {n}")
    if n < 3:
        raise ValueError(f"{n} expensive base samples are too few to estimate the weights")
    n_out = Yh.shape[1]
    names = (tuple(output_names) if output_names is not None
             else tuple(f"y{j + 1}" for j in range(n_out)))
    gen = as_generator(rng)
    z = float(norm.ppf(0.5 + conf_level / 2))
    shape = (n_out, k)
    S1, S1c, ST, STc, S1h, S1hc, STh, SThc = (np.full(shape, np.nan) for _ in range(8))
    rho = np.full(n_out, np.nan)
    constant = tuple(bool(np.ptp(Yh[:, j]) == 0.0) for j in range(n_out))
    ones_pair, ones_extra = np.ones((1, n)), np.ones((1, m_base - n))
    # one set of resamples for every output (as SALib's one index matrix)
    w_pair = gen.multinomial(n, np.full(n, 1.0 / n), size=n_resamples).astype(float)
    w_extra = (gen.multinomial(m_base - n, np.full(m_base - n, 1.0 / (m_base - n)),
                               size=n_resamples).astype(float) if m_base > n
               else np.zeros((n_resamples, 0)))
    for j in range(n_out):
        if constant[j]:
            continue
        hi = _terms(Yh[:, j], step, k)
        lo = _terms(Yl[:, j], step, k)
        yh = Yh[:, j].reshape(-1, step)
        yl = Yl[: n * step, j].reshape(-1, step)
        if np.ptp(yl) > 0:
            rho[j] = float(np.corrcoef(yh.ravel(), yl.ravel())[0, 1])
        t_mf, t_hi = _control_variate(ones_pair, ones_extra, hi, lo, n, m_base)
        b_mf, b_hi = _control_variate(w_pair, w_extra, hi, lo, n, m_base)
        for t, b, (s1, s1c, st, stc) in ((t_mf, b_mf, (S1, S1c, ST, STc)),
                                         (t_hi, b_hi, (S1h, S1hc, STh, SThc))):
            (first, total), (b_first, b_total) = _indices(t[0], k), _indices(b, k)
            if first_order == "combined":
                first, b_first = _combined((first, _janon(t[0], k)),
                                           (b_first, _janon(b, k)))
            s1[j], st[j] = first, total
            s1c[j] = z * np.nanstd(b_first, axis=0, ddof=1)
            stc[j] = z * np.nanstd(b_total, axis=0, ddof=1)
    return SobolResult(factors=plan.factors, output_names=names, S1=S1, S1_conf=S1c, ST=ST,
                       ST_conf=STc, conf_level=float(conf_level), n_base=n,
                       n_evaluations=int(Yh.shape[0]),
                       estimator=MULTIFIDELITY_COMBINED if first_order == "combined"
                       else MULTIFIDELITY,
                       constant=constant, n_base_lo=m_base, n_evaluations_lo=int(Yl.shape[0]),
                       S1_hi=S1h, S1_hi_conf=S1hc, ST_hi=STh, ST_hi_conf=SThc, rho=rho)
