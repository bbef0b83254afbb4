"""Uncertainty quantification, for any black-box model.

Designs, Monte Carlo statistics, sizing, bootstrap, Sobol', PCE, multifidelity estimates and
calibration.

This layer knows nothing about catenaries; every estimator is tested on analytic functions with
known answers (:mod:`uqcat.uq.analytic`, where the wrappers that slow a model down or make it
fail, for tests and benchmarks of the runner, live too; they are not part of this namespace).
Arrays of samples are ``(n_trials, n_inputs)``.

Names are loaded lazily (PEP 562): ``import uqcat.uq`` is cheap, so a worker process that
unpickles a model does not import SALib, scipy.stats or chaospy until they are needed.
"""

from __future__ import annotations

import importlib
from typing import Any

_SUBMODULES = {
    "ANALYTIC_MODELS": "analytic",
    "BlackBoxModel": "protocol",
    "BootstrapResult": "bootstrap",
    "CalibrationResult": "calibration",
    "CoverageInterval": "coverage",
    "ExceedanceEstimate": "montecarlo",
    "FeasibleRegion": "calibration",
    "GroupedQuadratic": "analytic",
    "Ishigami": "analytic",
    "LinearGaussian": "analytic",
    "MSetsResult": "montecarlo",
    "Monomial": "analytic",
    "MultifidelityResult": "multifidelity",
    "MeanEstimate": "montecarlo",
    "PCEResult": "pce",
    "PdfEstimate": "montecarlo",
    "RunningStatistics": "montecarlo",
    "SampleSummary": "montecarlo",
    "SequentialResult": "sequential",
    "SizingTable": "sizing",
    "SobolG": "analytic",
    "SobolPlan": "sobol",
    "SobolResult": "sobol",
    "VarianceEstimate": "montecarlo",
    "batch_evaluator": "sequential",
    "bootstrap": "bootstrap",
    "calibrate": "calibration",
    "coverage_interval": "coverage",
    "describe": "montecarlo",
    "design": "sampling",
    "exceedance": "montecarlo",
    "feasible_region": "calibration",
    "fit_pce": "pce",
    "from_chaospy": "sampling",
    "kurtosis": "montecarlo",
    "lambda_spread": "coverage",
    "m_sets": "montecarlo",
    "m_sets_model": "montecarlo",
    "make_analytic": "analytic",
    "mean_ci": "montecarlo",
    "mean_error_for_trials": "sizing",
    "mf_estimate": "multifidelity",
    "mf_quantiles": "multifidelity",
    "pdf_estimate": "montecarlo",
    "running_statistics": "montecarlo",
    "sequential_mc": "sequential",
    "skewness": "montecarlo",
    "sobol_analyze": "sobol",
    "sobol_analyze_mf": "sobol",
    "sobol_convergence": "sobol",
    "sobol_design": "sobol",
    "spawn": "sampling",
    "to_chaospy": "sampling",
    "trials_for_mean": "sizing",
    "trials_for_variance": "sizing",
    "unit_design": "sampling",
    "variance_ci": "montecarlo",
    "variance_error_for_trials": "sizing",
    "variance_trials_table": "sizing",
}

__all__ = [
    "ANALYTIC_MODELS",
    "BlackBoxModel",
    "BootstrapResult",
    "CalibrationResult",
    "CoverageInterval",
    "ExceedanceEstimate",
    "FeasibleRegion",
    "GroupedQuadratic",
    "Ishigami",
    "LinearGaussian",
    "MSetsResult",
    "MeanEstimate",
    "Monomial",
    "MultifidelityResult",
    "PCEResult",
    "PdfEstimate",
    "RunningStatistics",
    "SampleSummary",
    "SequentialResult",
    "SizingTable",
    "SobolG",
    "SobolPlan",
    "SobolResult",
    "VarianceEstimate",
    "batch_evaluator",
    "bootstrap",
    "calibrate",
    "coverage_interval",
    "describe",
    "design",
    "exceedance",
    "feasible_region",
    "fit_pce",
    "from_chaospy",
    "kurtosis",
    "lambda_spread",
    "m_sets",
    "m_sets_model",
    "make_analytic",
    "mean_ci",
    "mean_error_for_trials",
    "mf_estimate",
    "mf_quantiles",
    "pdf_estimate",
    "running_statistics",
    "sequential_mc",
    "skewness",
    "sobol_analyze",
    "sobol_analyze_mf",
    "sobol_convergence",
    "sobol_design",
    "spawn",
    "to_chaospy",
    "trials_for_mean",
    "trials_for_variance",
    "unit_design",
    "variance_ci",
    "variance_error_for_trials",
    "variance_trials_table",
]


def __getattr__(name: str) -> Any:
    try:
        module = _SUBMODULES[name]
    except KeyError:
        raise AttributeError(f"module 'uqcat.uq' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"uqcat.uq.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
