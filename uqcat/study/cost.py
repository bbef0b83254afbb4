"""What a study will cost: model runs per sweep point and part, and the time they take."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .definition import (
    BATCHED_COST_RATIO,
    SOLVER_REFERENCE,
    SOLVER_SECONDS,
    Study,
    runs_per_point,
)

__all__ = ["BATCHED_COST_RATIO", "FLOAT32_SUMS_TIME", "FLOAT32_TIME", "PRECISION_TIME",
           "PROBE_REFERENCE_S", "REFERENCE_ENGINES", "SCENARIO_CORRELATIONS", "SPACING_SECONDS",
           "SPEED_CORRELATIONS", "WORKER_SLOWDOWN",
           "CostEstimate", "estimate_cost", "low_cost_ratio", "machine_factor",
           "predicted_allocation", "reference_scenario", "reference_speed", "runs_per_point",
           "scenario_of"]

#: The batched engines measured side by side with the exact solver on the same 100 installed
#: catenaries of scenario (d) (``benchmarks/lowfi_vs_exact.py``, docs/fast.md), keyed by the
#: engine's element length and time step as multiples of the study's: the cost of a trial
#: against an exact one (wall, everything included) and the correlation of nu with the exact
#: solver's. ``uqcat check`` predicts an allocation from them; the run's pilot decides it.
REFERENCE_ENGINES = {(1.0, 1.0): (BATCHED_COST_RATIO, 0.99906),
                     (2.0, 2.0): (0.106, 0.98859)}

#: A batched trial with ``precision = "float32"`` against one in float64, the same engines'
#: keys: ``benchmarks/batched_float32.py`` (64 trials of scenario (d), 20 spans, one batch,
#: the two alternated in one process; docs/fast.md, "The state in float32"). The engine on
#: the study's mesh with two exact trials running beside it; on 1.2 m and 2 ms alone on the
#: idle machine (0.726; 0.92 in one round with three processes on the two cores). Another
#: mesh takes the larger of the two.
FLOAT32_TIME = {(1.0, 1.0): 0.790, (2.0, 2.0): 0.726}

#: The same with ``precision = "float32-sums"`` (the catenary sweeps summing in float32 too):
#: ``benchmarks/batched_float32.py`` again, the three variants alternated in one process,
#: alone on the machine (docs/fast.md, "The sums in float32"; best of 3 on 1.2 m and 2 ms,
#: where the same run put float32 at 0.695; one round on the study's mesh, float32 0.763).
FLOAT32_SUMS_TIME = {(1.0, 1.0): 0.628, (2.0, 2.0): 0.521}

#: a batched model's ``precision`` -> its time against float64's, by engine key
PRECISION_TIME = {"float32": FLOAT32_TIME, "float32-sums": FLOAT32_SUMS_TIME}

#: The correlation of nu of the same two engines on 100 installed catenaries of the other
#: scenarios of section 6.1 measured side by side (``benchmarks/lowfi_vs_exact.py
#: --scenario``, docs/fast.md, "On the other scenarios"; docs/runs/lowfi_vs_exact-a-*.txt,
#: -c-*.txt, -cp-*.txt), keyed by the scenario's letter (:func:`scenario_of`). A study of one
#: of them predicts its allocation from these and the cost ratios of
#: :data:`REFERENCE_ENGINES` (measured there with the most care; the other scenarios' runs
#: gave 0.306 to 0.351 and 0.075 to 0.108); any other study from scenario (d)'s.
SCENARIO_CORRELATIONS = {"a": {(1.0, 1.0): 0.99936, (2.0, 2.0): 0.98838},
                         "c": {(1.0, 1.0): 0.99442, (2.0, 2.0): 0.94897},
                         "c'": {(1.0, 1.0): 0.99882, (2.0, 2.0): 0.97224}}

#: The correlation of nu of the two engines with the exact solver in scenario (d) at the
#: paper's other speeds and F_up (section 6.3), from the runs of ``studies/combined-eq8-200``
#: and ``-250.toml`` (docs/reproduction.md; docs/runs/combined-eq8-200/, -250/summary.json):
#: at 250 km/h over their 100 exact trials each; at 200 km/h the coarse engine's over 100
#: and the fine engine's over the pilot's 64 pairs (its only trials: the pilot dropped it).
#: Keyed by (scenario, speed [km/h]); a study at another speed predicts from 300 km/h's.
SPEED_CORRELATIONS = {("d", 200.0): {(1.0, 1.0): 0.9998, (2.0, 2.0): 0.99838},
                      ("d", 250.0): {(1.0, 1.0): 0.99983, (2.0, 2.0): 0.99433}}

#: Extra time of an exact trial with dropper spacing errors on the 20-span benchmark with 0.6
#: m elements, at the speed of :data:`PROBE_REFERENCE_S` [s]: its own mesh and form-finding
#: (the other errors start from the nominal catenary's). 24 exact trials of scenario (b) took
#: 9.15 s each on two workers where the estimate without it was 7.18 s (7.04 s times
#: :data:`WORKER_SLOWDOWN`) at a machine factor of 1.03 (docs/fast.md, the exact solver on
#: coarser meshes in scenario (b)). Scaled with the number of spans and of elements.
SPACING_SECONDS = 1.91

#: Time of a catenary trial on each of several workers against one worker alone: two workers
#: on the 2-core machine of :data:`PROBE_REFERENCE_S` each ran 1.02 times slower
#: (``benchmarks/study_throughput.py``, docs/runs/study_throughput.txt; 1.19 on the
#: project's earlier machine, where the memory bandwidth the two share was the limit)
WORKER_SLOWDOWN = 1.02

#: :func:`probe_seconds` on the machine and in the hour where :data:`SOLVER_SECONDS` was
#: measured [s]: one banded back-substitution of the benchmark's size (measured beside
#: ``benchmarks/study_throughput.py``, docs/runs/study_throughput.txt)
PROBE_REFERENCE_S = 0.363e-3


def probe_seconds(repeats: int = 3, solves: int = 100) -> float:
    """Time of one banded back-substitution of the 20-span benchmark's size [s].

    The exact solver's Online loop is a sequence of such sweeps over a band factor (half
    bandwidth 23, 23,046 rows, six rows to an ANCF node: :class:`uqcat.dynamics.kernels.
    BlockFactor`); the best of ``repeats`` batches of ``solves`` solves with its kernels, on
    a fixed diagonally dominant matrix of that pattern, measures how fast this machine runs
    them now (about 0.4 s in all, the set-up included).
    """
    import scipy.sparse as sp

    from ..dynamics.banded import BandedCholesky
    from ..dynamics.kernels import BLOCK, BlockFactor, block_solve

    nodes, reach = 3841, 3  # nodes coupled to 3 neighbours: half bandwidth 23
    rng = np.random.default_rng(0)
    n = nodes * BLOCK
    A = sp.csr_matrix((n, n))
    for d in range(reach + 1):
        pattern = sp.kron(sp.eye(nodes, nodes, d), np.ones((BLOCK, BLOCK))).tocoo()
        A = A + sp.csr_matrix((rng.standard_normal(pattern.nnz), (pattern.row, pattern.col)),
                              shape=(n, n))
    A = A + A.T
    A = A + sp.identity(n) * (float(abs(A).sum(axis=1).max()) + 1.0)
    factor = BlockFactor.from_band(BandedCholesky(A.tocsr()).ab)
    b = np.ones(n)
    block_solve(factor, b)  # compiled (cached) and warm
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(solves):
            block_solve(factor, b)
        best = min(best, (time.perf_counter() - t0) / solves)
    return float(best)


@functools.cache
def machine_factor() -> float:
    """Time of a catenary trial on the machine at hand against the reference machine's.

    :func:`probe_seconds` over :data:`PROBE_REFERENCE_S`, measured once per process: above 1
    a slower machine (or a busier hour) than the one :data:`SOLVER_SECONDS` were measured on.
    """
    return probe_seconds() / PROBE_REFERENCE_S


@dataclass
class CostEstimate:
    """Model runs a study implies and the time they take."""

    runs: int
    runs_by_part: dict[str, int]
    seconds_per_run: float
    per_run_source: str
    workers: int
    upper_bound: bool = False
    #: this machine's time for a catenary run against the reference machine's
    #: (:func:`machine_factor`; 1 where the cost was measured or the model is analytic)
    machine: float = 1.0
    #: cost of a run of a part relative to ``seconds_per_run`` (1 when absent)
    weights: dict[str, float] = field(default_factory=dict)
    #: time of a run on each of ``workers`` workers against one worker alone
    slowdown: float = 1.0
    #: the low-fidelity parts whose runs are a predicted allocation, with their upper bounds
    predicted: dict[str, int] = field(default_factory=dict)
    #: the study's scenario of section 6.1 (:func:`scenario_of`), None for other errors
    scenario: str | None = None
    #: the scenario whose measured correlations predict the allocation
    #: (:func:`reference_scenario`), None when nothing is predicted
    reference_scenario: str | None = None
    #: the speed of those correlations [km/h] (:func:`reference_speed`), None likewise
    reference_speed_kmh: float | None = None

    @property
    def seconds(self) -> float:
        """Estimated wall time of the whole study [s]."""
        runs = sum(n * self.weights.get(part, 1.0) for part, n in self.runs_by_part.items())
        return runs * self.seconds_per_run * self.slowdown / max(1, self.workers)


def estimate_cost(study: Study, *, measure: bool = False, workers: int | None = None
                  ) -> CostEstimate:
    """Number of model runs and an estimate of the wall time.

    The per-run cost is :data:`SOLVER_SECONDS` scaled by the model size
    (``(n_spans / 20)^1.5 * (300 km/h / speed) * (1 ms / dt) * (0.6 m / element length)``,
    the measured growth with the model length; a study on the batched engine on a mesh and
    step of :data:`REFERENCE_ENGINES` by its measured cost) and by this machine's speed
    against the one they were measured on (:func:`machine_factor`) for
    catenary studies, or measured with one run (``measure=True``; always for analytic models,
    which cost microseconds). Several workers each run a catenary trial
    :data:`WORKER_SLOWDOWN` times slower than one alone. The low-fidelity trials of a
    Monte Carlo study that its pilot allocates are predicted by :func:`predicted_allocation`
    where every model is a batched engine of :data:`REFERENCE_ENGINES`, and counted at their
    upper bound (``max_ratio`` times the exact trials) otherwise.
    """
    per_point = runs_per_point(study)
    machine = 1.0
    points = study.points
    runs_by_part = {k: v * len(points) for k, v in per_point.items()}
    runs = sum(runs_by_part.values())
    workers = workers or study.execution["workers"]
    if study.is_catenary and not measure:
        n_spans = study.catenary_at(points[0]).layout.n_spans
        speed = float(np.mean(study.speeds))
        ref = SOLVER_REFERENCE
        h = study.catenary_at(points[0]).element_length
        engine = _engine(h / ref["element_length_m"], study.model.dt_s / ref["dt_s"])
        scale = (n_spans / ref["n_spans"]) ** 1.5 * (ref["speed_kmh"] / speed)
        mesh = (ref["dt_s"] / study.model.dt_s) * (ref["element_length_m"] / h)
        # a trial's own mesh and form-finding (the batched engines refuse moved droppers)
        spacing = (SPACING_SECONDS * n_spans / ref["n_spans"] * ref["element_length_m"] / h
                   if "dropper_spacing" in study.errors.distributions else 0.0)
        exact = SOLVER_SECONDS["offline-online"] * scale * mesh + spacing  # an exact run
        if study.model.solver == "batched" and engine is not None:
            base = SOLVER_SECONDS["offline-online"] * engine[0]  # measured on this mesh
            per = base * scale
        else:
            base = SOLVER_SECONDS[study.model.solver]
            per = base * scale * mesh + spacing
        machine = machine_factor()
        per, exact = per * machine, exact * machine
        source = (f"{base:.3g} s per run of the 20-span benchmark with the "
                  f"{study.model.solver} solver on {h:g} m elements and a "
                  f"{study.model.dt_s * 1e3:g} ms step where it was measured, scaled to "
                  f"{n_spans} spans and {speed:g} km/h"
                  + (f", plus {spacing:.3g} s for the trial's own mesh and form-finding (dropper "
                     "spacing errors)" if spacing else "")
                  + f", and by {machine:.2f} for this machine "
                  f"(a banded solve of the benchmark's size takes "
                  f"{machine * PROBE_REFERENCE_S * 1e3:.3g} ms here, "
                  f"{PROBE_REFERENCE_S * 1e3:.3g} ms there)")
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
    if study.is_catenary and not measure and study.model.solver == "batched":
        # its nominal run and spectra are the exact solver's on the same mesh and step
        weights.update({part: exact / per for part in ("nominal", "spectra")})
    predicted: dict[str, int] = {}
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
        sizes = predicted_allocation(study)
        if sizes is not None:
            for name, n in sizes.items():
                if mf["models"][name]["trials"] is None:
                    part = part_name(name)
                    predicted[part] = runs_by_part[part]
                    runs_by_part[part] = n * len(points)
            runs = sum(runs_by_part.values())
    upper = study.analysis.method == "sequential" or (
        mf is not None and not sobol and not predicted
        and any(m["trials"] is None for m in mf["models"].values()))
    slowdown = WORKER_SLOWDOWN if study.is_catenary and min(workers, runs) > 1 else 1.0
    return CostEstimate(runs=runs, runs_by_part=runs_by_part, seconds_per_run=per,
                        per_run_source=source, workers=workers, upper_bound=upper,
                        weights=weights, slowdown=slowdown, predicted=predicted,
                        machine=machine, scenario=scenario_of(study),
                        reference_scenario=reference_scenario(study) if predicted else None,
                        reference_speed_kmh=reference_speed(study) if predicted else None)


def _engine_key(element_ratio: float, dt_ratio: float) -> tuple[float, float]:
    """The key of :data:`REFERENCE_ENGINES` for these multiples of the study's mesh and step."""
    return round(element_ratio, 6), round(dt_ratio, 6)


def _engine(element_ratio: float, dt_ratio: float) -> tuple[float, float] | None:
    """The entry of :data:`REFERENCE_ENGINES` for these multiples of the study's mesh and step."""
    return REFERENCE_ENGINES.get(_engine_key(element_ratio, dt_ratio))


def scenario_of(study: Study) -> str | None:
    """The scenario of section 6.1 whose errors a catenary study has, or None.

    ``"a"`` dropper length, ``"b"`` dropper spacing, ``"c"`` support height (messenger
    support and steady arm together), ``"c'"`` support height on the steady arms alone,
    ``"d"`` dropper length and support height together; by the random errors alone (their
    standard deviations may differ from the paper's).
    """
    if not study.is_catenary:
        return None
    kinds = frozenset(study.errors.distributions)
    common = study.errors.support_mode == "common"
    arms = study.errors.support_mode == "steady_arm_only"
    return {frozenset({"dropper_length"}): "a", frozenset({"dropper_spacing"}): "b",
            frozenset({"support_height"}): "c" if common else "c'" if arms else None,
            frozenset({"dropper_length", "support_height"}): "d" if common else None,
            }.get(kinds)


def reference_scenario(study: Study) -> str:
    """The scenario whose measured correlations predict the study's allocation.

    Its own where :data:`SCENARIO_CORRELATIONS` has it, else ``"d"`` (:data:`REFERENCE_ENGINES`).
    """
    own = scenario_of(study)
    return own if own in SCENARIO_CORRELATIONS else "d"


def _reference(study: Study, name: str) -> tuple[float, float] | None:
    """(cost ratio, correlation of nu) of a batched model of :data:`REFERENCE_ENGINES`.

    The correlation is that of the study's scenario (:func:`reference_scenario`) and speed
    (:func:`reference_speed`).
    """
    spec = study.analysis.multifidelity["models"][name]  # type: ignore[index]
    if spec["kind"] != "batched":
        return None
    h = study.catenary_at(study.points[0]).element_length
    key = _engine_key((spec.get("element_length_m") or h) / h,
                      (spec.get("dt_s") or study.model.dt_s) / study.model.dt_s)
    ref = REFERENCE_ENGINES.get(key)
    if ref is None:
        return None
    scenario = reference_scenario(study)
    own = (SPEED_CORRELATIONS.get((scenario, reference_speed(study)))
           or SCENARIO_CORRELATIONS.get(scenario, {}))
    return ref[0] * _precision_factor(spec, key), own.get(key, ref[1])


def _precision_factor(spec: Mapping[str, object], key: tuple[float, float] | None = None
                      ) -> float:
    """A batched model's time against the float64 engine's on the mesh ``key``.

    :data:`PRECISION_TIME`'s for its ``precision`` (1 for float64), the largest of them on a
    mesh it does not have.
    """
    table = PRECISION_TIME.get(str(spec.get("precision", "float64")))
    if table is None:
        return 1.0
    return table.get(key, max(table.values()))


def reference_speed(study: Study) -> float:
    """The speed [km/h] whose measured correlations predict the study's allocation.

    The study's own where :data:`SPEED_CORRELATIONS` has it for its scenario (one speed for
    every sweep point), else 300 km/h, where the others were measured.
    """
    speeds = {float(v) for v in study.speeds}
    if len(speeds) == 1:
        speed = speeds.pop()
        if (reference_scenario(study), speed) in SPEED_CORRELATIONS:
            return speed
    return 300.0


def predicted_allocation(study: Study) -> dict[str, int] | None:
    """Trials of each low-fidelity model that the pilot of a Monte Carlo study would choose.

    The allocation of :func:`uqcat.uq.multifidelity.allocate`, with the study's estimator,
    exact trials and ``max_ratio``, computed on a Gaussian pilot whose correlations are those
    of :data:`REFERENCE_ENGINES`, or of :data:`SCENARIO_CORRELATIONS` for a study of one of
    its scenarios (the low-fidelity models among themselves as if each were the one above it
    plus independent noise, ``rho_jk = rho_k / rho_j``: 0.98952 for the two batched engines
    in scenario (d), 0.98896 measured; 0.95429 in (c), 0.968 measured) and at their
    reference cost ratios, at the study's speed where :data:`SPEED_CORRELATIONS` has it. It
    is a prediction for a study of those scenarios at those speeds with nu among
    ``allocate_for``; the run allocates from its own pilot.

    Returns
    -------
    dict or None
        Trials by model name (fixed trials as given), or None when a model has no reference
        (not a batched engine of :data:`REFERENCE_ENGINES`).
    """
    from ..model.batched_engine import DEFAULT_BATCH_SIZE
    from ..uq.multifidelity import allocate
    from .multifidelity import model_names, trials_of_models

    mf = study.analysis.multifidelity
    if mf is None or study.analysis.method != "monte_carlo":
        return None
    names = model_names(mf)
    refs = [_reference(study, name) for name in names]
    if any(r is None for r in refs):
        return None
    w = [low_cost_ratio(study, name) for name in names]
    rho = np.array([1.0] + [r[1] for r in refs])  # type: ignore[index]
    C = np.minimum.outer(rho, rho) / np.maximum.outer(rho, rho)
    Z = np.random.default_rng(0).standard_normal((4000, rho.size))
    Z -= Z.mean(axis=0)
    Z = Z @ np.linalg.inv(np.linalg.cholesky(np.cov(Z.T)).T)  # sample covariance exactly I
    P = Z @ np.linalg.cholesky(C).T
    n0 = int(study.analysis.trials)  # type: ignore[arg-type]
    alloc = allocate(P, w, n_hi=n0, estimator=mf["estimator"], max_ratio=mf["max_ratio"])
    return trials_of_models(alloc, {n: mf["models"][n]["trials"] for n in names},
                            min(int(mf["pilot"]), n0), dict.fromkeys(names, DEFAULT_BATCH_SIZE),
                            math.ceil(mf["max_ratio"] * n0))


def low_cost_ratio(study: Study, name: str) -> float:
    """Cost of a run of a low-fidelity model against an exact one, before it is measured.

    For the model ``name`` of ``[analysis.multifidelity]``: its ``cost_ratio`` if given; a
    coarse catenary in proportion to the
    number of elements and of time steps (measured on the benchmark: 0.30 for 1.2 m and 2 ms
    against 0.6 m and 1 ms, where this gives 0.25); the batched engine by its measured cost
    in :data:`REFERENCE_ENGINES`, else by :data:`BATCHED_COST_RATIO` times the same
    proportion on a mesh or step of its own; an analytic model by its ``sleep_s``
    against the study model's (1 when neither sleeps).
    """
    spec = study.analysis.multifidelity["models"][name]  # type: ignore[index]
    if spec.get("cost_ratio") is not None:
        return float(spec["cost_ratio"])
    ref = _reference(study, name)
    if ref is not None:
        return ref[0]
    ratio = BATCHED_COST_RATIO * _precision_factor(spec) if spec["kind"] == "batched" else 1.0
    if spec["kind"] in ("coarse", "batched"):
        if spec.get("element_length_m") is not None:
            ratio *= study.catenary_at(study.points[0]).element_length / spec["element_length_m"]
        if spec.get("dt_s") is not None:
            ratio *= study.model.dt_s / spec["dt_s"]
    elif spec["kind"] == "analytic" and study.model.sleep_s > 0:
        ratio = max(spec["sleep_s"], 1e-6) / study.model.sleep_s
    return ratio
