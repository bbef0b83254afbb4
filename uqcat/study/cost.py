"""What a study will cost: model runs per sweep point and part, and the time they take."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .definition import SOLVER_REFERENCE, SOLVER_SECONDS, Study, runs_per_point

__all__ = ["BATCHED_COST_RATIO", "CostEstimate", "estimate_cost", "low_cost_ratio",
           "runs_per_point"]

#: Cost of a batched-engine trial against an exact one, everything included: 7.14 s against
#: 21.2 s wall on 100 trials of scenario (d) on the 20-span benchmark, the whole catenary
#: computed, side by side in one run of ``benchmarks/lowfi_vs_exact.py`` (docs/fast.md; the
#: exact solver with ``K_eff``'s factor read by blocks)
BATCHED_COST_RATIO = 0.337


@dataclass
class CostEstimate:
    """Model runs a study implies and the time they take."""

    runs: int
    runs_by_part: dict[str, int]
    seconds_per_run: float
    per_run_source: str
    workers: int
    upper_bound: bool = False
    #: cost of a run of a part relative to ``seconds_per_run`` (1 when absent)
    weights: dict[str, float] = field(default_factory=dict)

    @property
    def seconds(self) -> float:
        """Estimated wall time of the whole study [s]."""
        runs = sum(n * self.weights.get(part, 1.0) for part, n in self.runs_by_part.items())
        return runs * self.seconds_per_run / max(1, self.workers)


def estimate_cost(study: Study, *, measure: bool = False, workers: int | None = None
                  ) -> CostEstimate:
    """Number of model runs and an estimate of the wall time.

    The per-run cost is :data:`SOLVER_SECONDS` scaled by the model size
    (``(n_spans / 20)^1.5 * (300 km/h / speed) * (1 ms / dt)``, the measured growth with the
    model length) for
    catenary studies, or measured with one run (``measure=True``; always for analytic models,
    which cost microseconds).
    """
    per_point = runs_per_point(study)
    points = study.points
    runs_by_part = {k: v * len(points) for k, v in per_point.items()}
    runs = sum(runs_by_part.values())
    workers = workers or study.execution["workers"]
    if study.is_catenary and not measure:
        n_spans = study.catenary_at(points[0]).layout.n_spans
        speed = float(np.mean(study.speeds))
        ref = SOLVER_REFERENCE
        scale = ((n_spans / ref["n_spans"]) ** 1.5 * (ref["speed_kmh"] / speed)
                 * (ref["dt_s"] / study.model.dt_s))
        per = SOLVER_SECONDS[study.model.solver] * scale
        source = (f"{SOLVER_SECONDS[study.model.solver]:g} s per run of the 20-span benchmark "
                  f"with the {study.model.solver} solver, scaled to {n_spans} spans and "
                  f"{speed:g} km/h")
    else:
        model = study.build_model(points[0])
        from ..uq.sampling import design

        x = design(model.distribution, 1, rng=0)
        reps = 1 if study.is_catenary else 200
        t0 = time.perf_counter()
        for _ in range(reps):
            model(x)
        per = (time.perf_counter() - t0) / reps
        source = "measured with one run" if study.is_catenary else f"measured ({reps} runs)"
    weights = {}
    mf = study.analysis.multifidelity
    sobol = study.analysis.method == "sobol"
    if mf is not None and sobol:
        for part in runs_by_part:
            if part.startswith("sobollo-"):
                weights[part] = low_cost_ratio(study, next(iter(mf["models"])))
    elif mf is not None:
        from .multifidelity import part_name

        for name in mf["models"]:
            weights[part_name(name)] = low_cost_ratio(study, name)
    upper = study.analysis.method == "sequential" or (
        mf is not None and not sobol
        and any(m["trials"] is None for m in mf["models"].values()))
    return CostEstimate(runs=runs, runs_by_part=runs_by_part, seconds_per_run=per,
                        per_run_source=source, workers=workers, upper_bound=upper,
                        weights=weights)


def low_cost_ratio(study: Study, name: str) -> float:
    """Cost of a run of a low-fidelity model against an exact one, before it is measured.

    For the model ``name`` of ``[analysis.multifidelity]``: a coarse catenary in proportion to the
    number of elements and of time steps (measured on the benchmark: 0.30 for 1.2 m and 2 ms
    against 0.6 m and 1 ms, where this gives 0.25); the batched engine by
    :data:`BATCHED_COST_RATIO`, times the same proportion on a mesh or step of its own; an
    analytic model by its ``sleep_s``
    against the study model's (1 when neither sleeps).
    """
    spec = study.analysis.multifidelity["models"][name]  # type: ignore[index]
    ratio = BATCHED_COST_RATIO if spec["kind"] == "batched" else 1.0
    if spec["kind"] in ("coarse", "batched"):
        if spec.get("element_length_m") is not None:
            ratio *= study.catenary_at(study.points[0]).element_length / spec["element_length_m"]
        if spec.get("dt_s") is not None:
            ratio *= study.model.dt_s / spec["dt_s"]
    elif spec["kind"] == "analytic" and study.model.sleep_s > 0:
        ratio = max(spec["sleep_s"], 1e-6) / study.model.sleep_s
    return ratio
