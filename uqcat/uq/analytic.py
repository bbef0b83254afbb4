"""Analytic black-box models with known answers (they satisfy the model seam).

Every model here is a small frozen dataclass: picklable, cheap to ship to workers, with

* ``input_names`` (``x1..xd``) and ``output_names`` (``("y",)``),
* ``__call__(X)`` with ``X`` of shape ``(n, n_inputs)`` returning ``(n, 1)``,
* a chaospy ``distribution`` of the inputs (built on access, never pickled),
* closed-form ``mean()``, ``variance()``, ``first_order()``, ``total_order()``.

:class:`SlowModel`, :class:`ExpensiveSetupModel` and :class:`FaultyModel` wrap any model to
imitate the cost, the per-process set-up, or the failures of a real simulation.

chaospy and scipy.stats are imported only when a distribution or a quantile is asked for, so
that a worker process unpickling a model stays light.

References
----------
Ishigami T., Homma T. (1990), An importance quantification technique in uncertainty analysis
for computer models. Sobol' I.M. (1993/2001) for the G function; closed forms as in
Saltelli A. et al. (2010), Variance based sensitivity analysis of model output, Comput. Phys.
Commun. 181, 259-270. :class:`GroupedQuadratic`: a second-order Hermite expansion, whose
grouped indices follow from the orthogonality of its terms (Sudret 2008, Reliab. Eng. Syst.
Saf. 93:964).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uqcat.worker_cache import worker_cache

__all__ = [
    "ANALYTIC_MODELS",
    "ExpensiveSetupModel",
    "FaultyModel",
    "GroupedQuadratic",
    "Ishigami",
    "LinearGaussian",
    "Monomial",
    "SlowModel",
    "SobolG",
    "make_analytic",
]


def _check_x(X: Any, d: int) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != d:
        raise ValueError(f"X must have shape (n, {d}), got {X.shape}")
    return X


@dataclass(frozen=True)
class Ishigami:
    """Ishigami function ``sin x1 + a sin^2 x2 + b x3^4 sin x1``, ``x_i ~ U(-pi, pi)``.

    Closed forms: mean ``a/2``; ``V1 = (1 + b pi^4/5)^2 / 2``, ``V2 = a^2/8``,
    ``V13 = 8 b^2 pi^8 / 225``, ``V = V1 + V2 + V13``.
    """

    a: float = 7.0
    b: float = 0.1
    input_names: tuple[str, ...] = ("x1", "x2", "x3")
    output_names: tuple[str, ...] = ("y",)

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        import chaospy

        return chaospy.J(*[chaospy.Uniform(-math.pi, math.pi) for _ in range(3)])

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        X = _check_x(X, 3)
        s1 = np.sin(X[:, 0])
        y = s1 + self.a * np.sin(X[:, 1]) ** 2 + self.b * X[:, 2] ** 4 * s1
        return y[:, None]

    def _parts(self) -> tuple[float, float, float]:
        pi4 = math.pi**4
        v1 = 0.5 * (1.0 + self.b * pi4 / 5.0) ** 2
        v2 = self.a**2 / 8.0
        v13 = 8.0 * self.b**2 * pi4**2 / 225.0
        return v1, v2, v13

    def mean(self) -> float:
        """Exact mean of the output."""
        return self.a / 2.0

    def variance(self) -> float:
        """Exact variance of the output."""
        return sum(self._parts())

    def first_order(self) -> np.ndarray:
        """Exact first-order Sobol' indices, shape (n_inputs,)."""
        v1, v2, _ = self._parts()
        return np.array([v1, v2, 0.0]) / self.variance()

    def total_order(self) -> np.ndarray:
        """Exact total-order Sobol' indices, shape (n_inputs,)."""
        v1, v2, v13 = self._parts()
        return np.array([v1 + v13, v2, v13]) / self.variance()


@dataclass(frozen=True)
class SobolG:
    """Sobol' G function ``prod_i (|4 x_i - 2| + a_i) / (1 + a_i)``, ``x_i ~ U(0, 1)``.

    Closed forms: mean 1, ``V_i = 1 / (3 (1 + a_i)^2)``, ``V = prod(1 + V_i) - 1``,
    ``S_i = V_i / V``, ``ST_i = V_i prod_{j != i}(1 + V_j) / V``.
    """

    a: tuple[float, ...] = (0.0, 1.0, 4.5, 9.0, 99.0, 99.0, 99.0, 99.0)
    output_names: tuple[str, ...] = ("y",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", tuple(float(v) for v in self.a))
        if not self.a or min(self.a) < 0:
            raise ValueError("a must be a non-empty vector of non-negative numbers")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(f"x{i + 1}" for i in range(len(self.a)))

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        import chaospy

        return chaospy.J(*[chaospy.Uniform(0.0, 1.0) for _ in self.a])

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        a = np.asarray(self.a)
        X = _check_x(X, a.size)
        return np.prod((np.abs(4.0 * X - 2.0) + a) / (1.0 + a), axis=1)[:, None]

    def _vi(self) -> np.ndarray:
        return 1.0 / (3.0 * (1.0 + np.asarray(self.a)) ** 2)

    def mean(self) -> float:
        """Exact mean of the output."""
        return 1.0

    def variance(self) -> float:
        """Exact variance of the output."""
        return float(np.prod(1.0 + self._vi()) - 1.0)

    def first_order(self) -> np.ndarray:
        """Exact first-order Sobol' indices, shape (n_inputs,)."""
        return self._vi() / self.variance()

    def total_order(self) -> np.ndarray:
        """Exact total-order Sobol' indices, shape (n_inputs,)."""
        vi = self._vi()
        return vi * np.prod(1.0 + vi) / (1.0 + vi) / self.variance()


@dataclass(frozen=True)
class LinearGaussian:
    """``y = c0 + sum_i c_i x_i`` with independent ``x_i ~ N(mu_i, sigma_i)``.

    ``y`` is Gaussian: mean ``c0 + sum c_i mu_i``, variance ``sum c_i^2 sigma_i^2``, skewness
    0, Pearson kurtosis 3, ``S_i = ST_i = c_i^2 sigma_i^2 / V``.
    """

    coefficients: tuple[float, ...] = (1.0, 2.0, 0.5)
    means: tuple[float, ...] = (0.0, 1.0, -1.0)
    stds: tuple[float, ...] = (1.0, 0.5, 2.0)
    intercept: float = 0.0
    output_names: tuple[str, ...] = ("y",)

    def __post_init__(self) -> None:
        for name in ("coefficients", "means", "stds"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if not len(self.coefficients) == len(self.means) == len(self.stds) > 0:
            raise ValueError("coefficients, means and stds must have the same non-zero length")
        if min(self.stds) <= 0:
            raise ValueError("stds must be positive")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(f"x{i + 1}" for i in range(len(self.coefficients)))

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        import chaospy

        return chaospy.J(*[chaospy.Normal(m, s) for m, s in zip(self.means, self.stds,
                                                                  strict=True)])

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        X = _check_x(X, len(self.coefficients))
        return (self.intercept + X @ np.asarray(self.coefficients))[:, None]

    def mean(self) -> float:
        """Exact mean of the output."""
        return self.intercept + float(np.dot(self.coefficients, self.means))

    def variance(self) -> float:
        """Exact variance of the output."""
        return float(np.sum((np.asarray(self.coefficients) * np.asarray(self.stds)) ** 2))

    def std(self) -> float:
        """Exact standard deviation of the output."""
        return math.sqrt(self.variance())

    def quantile(self, p: Any) -> np.ndarray:
        """Exact quantiles of the (normal) output at probabilities ``p``."""
        from scipy import stats

        return stats.norm.ppf(p, loc=self.mean(), scale=self.std())

    def exceedance(self, t: Any) -> np.ndarray:
        """``P(Y > t)``."""
        from scipy import stats

        return stats.norm.sf(t, loc=self.mean(), scale=self.std())

    def first_order(self) -> np.ndarray:
        """Exact first-order Sobol' indices, shape (n_inputs,)."""
        return (np.asarray(self.coefficients) * np.asarray(self.stds)) ** 2 / self.variance()

    def total_order(self) -> np.ndarray:
        """Exact total-order Sobol' indices, shape (n_inputs,)."""
        return self.first_order()


@dataclass(frozen=True)
class Monomial:
    """``y = x^power``, ``x ~ U(0, 1)``: one member of a correlated model ensemble.

    With powers 5, 4, 3, ... the model ensemble of the examples of Gorodetsky et al., "A
    generalized approximate control variate framework for multifidelity uncertainty
    quantification", J. Comput. Phys. 408 (2020) 109257.

    Closed forms (``p = power``): ``E[y^k] = 1 / (k p + 1)``; ``Cov(x^p, x^q) =
    1 / (p + q + 1) - 1 / ((p + 1)(q + 1))``; quantile ``u^p``; ``P(y > t) = 1 - t^(1/p)``
    on [0, 1]. The correlation of ``x^5`` with ``x^4`` is 0.9950, with ``x^3`` 0.9750.
    """

    power: float = 5.0
    input_names: tuple[str, ...] = ("x1",)
    output_names: tuple[str, ...] = ("y",)

    def __post_init__(self) -> None:
        if not self.power > 0:
            raise ValueError(f"power must be positive, got {self.power!r}")

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the input, ``U(0, 1)``."""
        import chaospy

        return chaospy.J(chaospy.Uniform(0.0, 1.0))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs of the inputs.

        Parameters
        ----------
        X : ndarray, shape (n, 1)
            Values of ``x`` in [0, 1].

        Returns
        -------
        ndarray, shape (n, 1)
            ``x^power``.
        """
        X = _check_x(X, 1)
        return X**self.power

    def mean(self) -> float:
        """Exact mean of the output, ``1 / (p + 1)``."""
        return 1.0 / (self.power + 1.0)

    def variance(self) -> float:
        """Exact variance of the output, ``1 / (2 p + 1) - 1 / (p + 1)^2``."""
        return self.covariance(self)

    def std(self) -> float:
        """Exact standard deviation of the output."""
        return math.sqrt(self.variance())

    def covariance(self, other: Monomial) -> float:
        """``Cov(x^p, x^q)`` of two members of the ensemble on the same input."""
        p, q = self.power, other.power
        return 1.0 / (p + q + 1.0) - 1.0 / ((p + 1.0) * (q + 1.0))

    def correlation(self, other: Monomial) -> float:
        """Pearson correlation of ``x^p`` and ``x^q`` on the same input."""
        return self.covariance(other) / math.sqrt(self.variance() * other.variance())

    def quantile(self, u: Any) -> np.ndarray:
        """Exact quantiles of the output.

        Parameters
        ----------
        u : float or array_like
            Probabilities in [0, 1].

        Returns
        -------
        ndarray, shape of ``u``
            ``u^power`` (``x^power`` increases with ``x``).
        """
        return np.asarray(u, dtype=float) ** self.power

    def exceedance(self, t: Any) -> np.ndarray:
        """``P(Y > t)``.

        Parameters
        ----------
        t : float or array_like
            Thresholds; values outside [0, 1] are clipped to it.

        Returns
        -------
        ndarray, shape of ``t``
            ``1 - t^(1/power)``.
        """
        return 1.0 - np.clip(np.asarray(t, dtype=float), 0.0, 1.0) ** (1.0 / self.power)

    def first_order(self) -> np.ndarray:
        """Exact first-order Sobol' index, shape (1,): 1, the model has one input."""
        return np.ones(1)

    def total_order(self) -> np.ndarray:
        """Exact total-order Sobol' index, shape (1,): 1, the model has one input."""
        return np.ones(1)


@dataclass(frozen=True)
class SlowModel:
    """Wrap a model so each trial costs ``seconds_per_trial`` of wall time.

    ``mode="sleep"`` sleeps (frees the CPU: measures scheduling overhead only);
    ``mode="busy"`` busy-waits on ``time.perf_counter`` (occupies one core, as a real solver
    would).
    """

    inner: Any
    seconds_per_trial: float = 0.01
    mode: str = "busy"

    def __post_init__(self) -> None:
        if self.mode not in ("sleep", "busy"):
            raise ValueError(f"mode must be 'sleep' or 'busy', got {self.mode!r}")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(self.inner.input_names)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs (those of the wrapped model)."""
        return tuple(self.inner.output_names)

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        return self.inner.distribution

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        X = np.asarray(X, dtype=float)
        seconds = self.seconds_per_trial * X.shape[0]
        if self.mode == "sleep":
            time.sleep(seconds)
        else:
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                pass
        return self.inner(X)


def _append_pid(path: str) -> str:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(f"{os.getpid()}\n")
    return path


@dataclass(frozen=True)
class ExpensiveSetupModel:
    """Wrap a model with a per-process set-up built once through :func:`worker_cache`.

    Imitates a heavy model (mesh, factorisations, offline stage) that pickles lightly and
    builds its state lazily in each worker. ``setup_seconds`` of sleep imitate the cost; if
    ``log_path`` is given each build appends the process id to that file, so tests can count
    builds per process.
    """

    inner: Any
    key: str = "expensive-setup"
    setup_seconds: float = 0.0
    log_path: str | None = None

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(self.inner.input_names)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs (those of the wrapped model)."""
        return tuple(self.inner.output_names)

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        return self.inner.distribution

    def _build(self) -> dict[str, Any]:
        if self.setup_seconds > 0:
            time.sleep(self.setup_seconds)
        if self.log_path is not None:
            _append_pid(self.log_path)
        return {"pid": os.getpid()}

    def prepare(self) -> None:
        """Build the per-process set-up ahead of the first call (:mod:`uqcat.uq.protocol`)."""
        worker_cache((self.key, self.log_path), self._build)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        self.prepare()
        return self.inner(X)


@dataclass(frozen=True)
class FaultyModel:
    """Wrap a model so trials whose input ``input_index`` exceeds ``threshold`` fail.

    ``mode="raise"`` raises ``ValueError`` for the whole call when any row is faulty (as a
    solver that diverges would); ``mode="nan"`` returns NaN in those rows.
    """

    inner: Any
    input_index: int = 0
    threshold: float = 0.0
    mode: str = "raise"

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(self.inner.input_names)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs (those of the wrapped model)."""
        return tuple(self.inner.output_names)

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs."""
        return self.inner.distribution

    def faulty(self, X: np.ndarray) -> np.ndarray:
        """Boolean mask of the rows of ``X`` that fail."""
        return np.asarray(X, dtype=float)[:, self.input_index] > self.threshold

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        X = np.asarray(X, dtype=float)
        bad = self.faulty(X)
        if self.mode == "raise" and bad.any():
            raise ValueError(f"diverged: {self.input_names[self.input_index]} > {self.threshold}")
        Y = np.array(self.inner(X), dtype=float)
        Y[bad] = np.nan
        return Y


@dataclass(frozen=True, eq=False)
class GroupedQuadratic:
    """A sum of orthogonal Hermite terms with closed-form indices for any grouping.

    ``y = sum_i a_i x_i + sum_i c_i (x_i^2 - 1) + sum_p b_p x_{i_p} x_{j_p}``, ``x_i ~ N(0, 1)``
    independent. The terms are orthogonal with variances ``a_i^2``, ``2 c_i^2`` and ``b_p^2``
    (Hermite polynomials), so for a group ``G`` of inputs

    * closed (first-order) variance ``V_G = sum_{i in G} (a_i^2 + 2 c_i^2)
      + sum_{p: i_p, j_p in G} b_p^2``,
    * total variance ``VT_G = sum_{i in G} (a_i^2 + 2 c_i^2) + sum_{p: i_p or j_p in G} b_p^2``.

    :meth:`layered` builds the layout of a row of ``n_blocks`` repeated blocks with
    ``n_positions`` positions and ``n_kinds`` kinds of input at each position, and one
    ``boundary`` input between neighbouring blocks, with three groupings (``"kind"``,
    ``"position"``, ``"block"``) and interactions within and across their groups.

    Attributes
    ----------
    a, c : ndarray, shape (d,)
    pairs : ndarray of int, shape (n_pairs, 2)
        Distinct inputs ``(i_p, j_p)`` of the interaction terms, ``i_p != j_p``.
    b : ndarray, shape (n_pairs,)
    labels : dict of str to tuple of str
        Named groupings: one group label per input.
    unit_inputs : bool
        Take ``u ~ U(0, 1)`` and map it to ``x = Phi^-1(u)`` inside the call (scipy's
        ``ndtri``), so that designs on the unit cube skip chaospy's inverse CDFs, which cost
        seconds for a few hundred inputs.
    """

    a: np.ndarray
    c: np.ndarray
    pairs: np.ndarray
    b: np.ndarray
    labels: dict[str, tuple[str, ...]]
    unit_inputs: bool = False

    def __post_init__(self) -> None:
        d = self.a.size
        if self.c.shape != (d,) or self.b.shape != (len(self.pairs),):
            raise ValueError("a, c must have shape (d,) and b one value per pair")
        if len(self.pairs) and (np.any(self.pairs[:, 0] == self.pairs[:, 1])
                                or self.pairs.min() < 0 or self.pairs.max() >= d):
            raise ValueError("pairs must name two distinct inputs in 0..d-1")
        for name, lab in self.labels.items():
            if len(lab) != d:
                raise ValueError(f"grouping {name!r}: {len(lab)} labels for {d} inputs")

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs ``x1 .. xd``."""
        return tuple(f"x{i + 1}" for i in range(self.a.size))

    @property
    def output_names(self) -> tuple[str, ...]:
        """Name of the one output, ``("y",)``."""
        return ("y",)

    @property
    def distribution(self) -> Any:
        """Joint chaospy distribution of the inputs.

        ``N(0, 1)`` for every input, or ``U(0, 1)`` when ``unit_inputs`` is set.
        """
        import chaospy

        law = chaospy.Uniform if self.unit_inputs else chaospy.Normal
        return chaospy.J(*[law(0.0, 1.0) for _ in range(self.a.size)])

    def __call__(self, X: Any) -> np.ndarray:
        """Outputs of the inputs.

        Parameters
        ----------
        X : array_like, shape (n, d)
            Values of ``x`` (or of ``u`` in (0, 1) when ``unit_inputs`` is set, mapped to
            ``x = Phi^-1(u)`` first).

        Returns
        -------
        ndarray, shape (n, 1)
            ``y`` of every row.
        """
        X = _check_x(X, self.a.size)
        if self.unit_inputs:
            from scipy.special import ndtri

            X = ndtri(X)
        y = X @ self.a + (X**2 - 1.0) @ self.c
        if len(self.pairs):
            y = y + (X[:, self.pairs[:, 0]] * X[:, self.pairs[:, 1]]) @ self.b
        return y[:, None]

    def mean(self) -> float:
        """Exact mean of the output: 0, every Hermite term has mean 0."""
        return 0.0

    def variance(self) -> float:
        """Exact variance of the output, ``sum a_i^2 + 2 sum c_i^2 + sum b_p^2``."""
        return float(np.sum(self.a**2) + 2 * np.sum(self.c**2) + np.sum(self.b**2))

    def covariance(self, other: GroupedQuadratic) -> float:
        """``Cov(y, y_other)`` of two models on the same inputs and pairs."""
        if not np.array_equal(self.pairs, other.pairs):
            raise ValueError("the two models must have the same interaction pairs")
        return float(self.a @ other.a + 2 * self.c @ other.c + self.b @ other.b)

    def correlation(self, other: GroupedQuadratic) -> float:
        """Pearson correlation of ``y`` and ``y_other`` (same inputs and pairs)."""
        return self.covariance(other) / math.sqrt(self.variance() * other.variance())

    def groups(self, by: str) -> tuple[str, ...]:
        """The group label of every input for a named grouping (or ``"inputs"``)."""
        if by == "inputs":
            return self.input_names
        try:
            return self.labels[by]
        except KeyError:
            raise ValueError(f"unknown grouping {by!r}; choose one of "
                             f"{', '.join(self.labels)} or 'inputs'") from None

    def grouped_indices(self, by: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """Exact first-order and total indices of the groups of a grouping.

        Returns
        -------
        factors : tuple of str
            The groups in order of first appearance (as :func:`uqcat.uq.sobol_design`).
        first, total : ndarray, shape (n_groups,)
        """
        lab = np.array(self.groups(by))
        factors = tuple(dict.fromkeys(lab.tolist()))
        own = self.a**2 + 2 * self.c**2
        li, lj = (lab[self.pairs[:, 0]], lab[self.pairs[:, 1]]) if len(self.pairs) else ((), ())
        first, total = np.empty(len(factors)), np.empty(len(factors))
        for g, f in enumerate(factors):
            base = own[lab == f].sum()
            in_i, in_j = np.asarray(li) == f, np.asarray(lj) == f
            first[g] = base + np.sum(self.b[in_i & in_j] ** 2)
            total[g] = base + np.sum(self.b[in_i | in_j] ** 2)
        v = self.variance()
        return factors, first / v, total / v

    def first_order(self) -> np.ndarray:
        """Exact first-order Sobol' indices of the single inputs, shape (d,)."""
        return self.grouped_indices("inputs")[1]

    def total_order(self) -> np.ndarray:
        """Exact total-order Sobol' indices of the single inputs, shape (d,)."""
        return self.grouped_indices("inputs")[2]

    def perturbed(self, *, rel_sigma: float = 0.2, interaction_scale: float = 0.7,
                  rng: Any = 0) -> GroupedQuadratic:
        """A correlated cheaper stand-in on the same inputs, pairs and groupings.

        Every linear and quadratic coefficient is scaled by ``1 + rel_sigma * N(0, 1)``
        (independent draws), every interaction coefficient by ``interaction_scale``.

        Parameters
        ----------
        rel_sigma : float
            Relative standard deviation of the scaling of ``a`` and ``c``.
        interaction_scale : float
            Factor of every ``b_p``.
        rng : int, numpy.random.Generator or None
            Seed or generator of the draws (``numpy.random.default_rng``).

        Returns
        -------
        GroupedQuadratic
        """
        gen = np.random.default_rng(rng)
        return GroupedQuadratic(
            a=self.a * (1 + rel_sigma * gen.standard_normal(self.a.size)),
            c=self.c * (1 + rel_sigma * gen.standard_normal(self.c.size)),
            pairs=self.pairs, b=self.b * interaction_scale, labels=self.labels,
            unit_inputs=self.unit_inputs)

    @classmethod
    def layered(cls, n_blocks: int = 11, n_positions: int = 9, n_kinds: int = 2, *,
                kind_scale: tuple[float, ...] = (1.0, 0.35), boundary_scale: float = 0.8,
                boundary_quadratic: float = 0.4, pair_scale: float = 0.45,
                neighbour_scale: float = 0.25, block_scale: float = 0.3,
                window: tuple[int, int] | None = None,
                unit_inputs: bool = False) -> GroupedQuadratic:
        """A row of repeated blocks with the structure of a multi-span layout.

        Inputs, in this order: ``kind k`` at ``position p`` of ``block s`` for every kind,
        block and position (``n_kinds * n_blocks * n_positions``), then ``n_blocks - 1``
        boundary inputs (boundary ``s`` ends block ``s``). With the defaults, 11 blocks of 9
        positions and 2 kinds: 198 + 10 = 208 inputs.

        * Linear terms: ``kind_scale[k]`` (``boundary_scale`` for boundaries) times a weight
          along the row, 1 in the ``window`` of blocks (default the central half, as a
          measurement window) and ``0.3`` outside, times ``1 + 0.5 sin(pi p / (n_positions +
          1))`` across the positions.
        * Quadratic terms: ``boundary_quadratic`` times the boundary's linear weight.
        * Interactions: the kinds at one position (``pair_scale``, inside a block and a
          position group, across the kind groups); neighbouring positions of kind 0 in a
          block (``neighbour_scale``, across position groups); kind 0 at one position of
          neighbouring blocks (``block_scale``, across block groups); a boundary with the
          last position of the block it ends and the first of the next
          (``neighbour_scale``, across block, kind and position groups).

        Groupings: ``"kind"`` (``kind=k``, ``boundary``), ``"position"`` (``position=p``,
        boundaries in one group ``boundary``), ``"block"`` (``block=s``, a boundary with the
        block it ends).
        """
        if n_blocks < 2 or n_positions < 2 or n_kinds < 1 or len(kind_scale) < n_kinds:
            raise ValueError("need n_blocks >= 2, n_positions >= 2 and a scale per kind")
        lo, hi = window if window is not None else ((n_blocks - n_blocks // 2) // 2,
                                                    (n_blocks - n_blocks // 2) // 2
                                                    + n_blocks // 2)
        along = np.where((np.arange(n_blocks) >= lo) & (np.arange(n_blocks) < hi), 1.0, 0.3)
        across = 1 + 0.5 * np.sin(np.pi * np.arange(1, n_positions + 1) / (n_positions + 1))
        a, c, kind, pos, block = [], [], [], [], []
        index = {}
        for k in range(n_kinds):
            for s in range(n_blocks):
                for p in range(n_positions):
                    index[(k, s, p)] = len(a)
                    a.append(kind_scale[k] * along[s] * across[p])
                    c.append(0.0)
                    kind.append(f"kind={k + 1}")
                    pos.append(f"position={p + 1}")
                    block.append(f"block={s + 1}")
        first_boundary = len(a)
        for s in range(n_blocks - 1):
            w = boundary_scale * max(along[s], along[s + 1])
            a.append(w)
            c.append(boundary_quadratic * w)
            kind.append("boundary")
            pos.append("boundary")
            block.append(f"block={s + 1}")
        pairs, b = [], []
        for s in range(n_blocks):
            for p in range(n_positions):
                for k in range(1, n_kinds):
                    pairs.append((index[(0, s, p)], index[(k, s, p)]))
                    b.append(pair_scale * along[s])
                if p + 1 < n_positions:
                    pairs.append((index[(0, s, p)], index[(0, s, p + 1)]))
                    b.append(neighbour_scale * along[s])
        for s in range(n_blocks - 1):
            for p in range(n_positions):
                pairs.append((index[(0, s, p)], index[(0, s + 1, p)]))
                b.append(block_scale * max(along[s], along[s + 1]))
        for s in range(n_blocks - 1):
            j = first_boundary + s
            for other in (index[(0, s, n_positions - 1)], index[(0, s + 1, 0)]):
                pairs.append((j, other))
                b.append(neighbour_scale * max(along[s], along[s + 1]))
        return cls(a=np.array(a), c=np.array(c), pairs=np.array(pairs, int), b=np.array(b),
                   labels={"kind": tuple(kind), "position": tuple(pos), "block": tuple(block)},
                   unit_inputs=unit_inputs)


#: Analytic model kinds by name (as a study file names them).
ANALYTIC_MODELS: dict[str, Callable[..., Any]] = {
    "ishigami": Ishigami,
    "sobol_g": SobolG,
    "linear_gaussian": LinearGaussian,
    "monomial": Monomial,
}


def make_analytic(kind: str, **params: Any) -> Any:
    """Build an analytic model by kind, as a study file names it.

    Parameters
    ----------
    kind : {"ishigami", "sobol_g", "linear_gaussian", "monomial"}
        A key of :data:`ANALYTIC_MODELS`.
    **params
        Fields of the model's dataclass (e.g. ``a``, ``b`` of :class:`Ishigami`).

    Returns
    -------
    Ishigami, SobolG, LinearGaussian or Monomial

    Raises
    ------
    ValueError
        If ``kind`` is unknown, or a parameter is out of range.
    TypeError
        If a parameter is not a field of the model.
    """
    try:
        cls = ANALYTIC_MODELS[kind]
    except KeyError:
        raise ValueError(f"unknown analytic model {kind!r}; choose one of "
                         f"{sorted(ANALYTIC_MODELS)}") from None
    return cls(**params)


