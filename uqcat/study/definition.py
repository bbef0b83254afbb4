"""The study file: its parsed form (:class:`Study`) and the parser (:func:`load_study`).

The schema, every key with its type, default and unit, is in ``docs/studies.md``. Every
problem in a study file is a :class:`StudyError` (a ``ValueError``) naming the file, the key
path and what was expected.
"""

from __future__ import annotations

import itertools
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from hashlib import sha256
from pathlib import Path
from typing import Any

from ..model.error_space import DEFAULT_SIGMA, ERROR_TYPES, GROUPINGS, OUTPUTS, SUPPORT_MODES
from ..model.files import (
    MAX_ERROR_SIGMA_M,
    MIN_SPANS,
    ModelFileError,
    Section,
    dt_problem,
    load_catenary,
    load_pantograph,
    read_toml,
    sigma_problem,
    size_problem,
    speed_problem,
)
from .sobol_samples import parse_sobol_samples, sobol_samples

ANALYTIC_KINDS = ("ishigami", "sobol_g", "linear_gaussian", "monomial")
MODEL_KINDS = ("catenary", *ANALYTIC_KINDS)
SOLVERS = ("offline-online", "direct", "batched")
ANALYSIS_METHODS = ("monte_carlo", "sequential", "sobol", "pce")
DESIGN_RULES = ("random", "lhs", "sobol", "halton")
NESTED_RULES = ("random", "sobol", "halton")  # the first N rows of M are the N-row design
DISTRIBUTIONS = ("normal", "truncnormal", "uniform")
BACKENDS = ("loky", "dask", "ray")
SWEEP_KEYS = {  # study key -> argument of uqcat.catenary.spec.vary
    "presag_m": "presag",
    "contact_tension_n": "contact_tension",
    "messenger_tension_n": "messenger_tension",
    "steady_arm_mass_kg": "steady_arm_mass",
}
DEFAULT_CATENARY_OUTPUTS = ("nu", "t_cl_percent", "dz_max_mm", "f_max_n", "ss_max_permille",
                            "dss_max_permille")

#: Wall time of one trial [s] on one core of the 20-span benchmark at 300 km/h, dt = 1 ms,
#: 0.6 m elements (the run stops one span after the measurement window, 10,560 steps), on
#: the machine of :data:`uqcat.study.cost.PROBE_REFERENCE_S` (``uqcat check`` scales them by
#: the speed of the machine at hand, :func:`uqcat.study.cost.machine_factor`):
#: offline-online 6.85 s an installed trial of scenario (d) with one worker,
#: ``benchmarks/study_throughput.py`` (docs/runs/study_throughput.txt; 21.7 s on the
#: project's earlier 2-core machine, 3.2 times slower); direct 85 s from
#: ``benchmarks/simulate.py`` on that earlier machine in a fast period, scaled by the factor
#: 2.8 between that period and a slow one and by the 3.2 between the machines; batched, the
#: batched low-fidelity engine, by its cost against the exact solver measured side by side
#: (``uqcat.study.cost.REFERENCE_ENGINES``, docs/fast.md).
#: ``uqcat check --measure`` times one run instead.
#: Cost of a batched-engine trial against an exact one, everything included: 2.58 s against
#: 6.80 s wall on 100 trials of scenario (d) on the 20-span benchmark, the whole catenary
#: computed, side by side in one run of ``benchmarks/lowfi_vs_exact.py`` (docs/fast.md;
#: 0.337 on the earlier machine)
BATCHED_COST_RATIO = 0.379
SOLVER_SECONDS = {"offline-online": 6.85, "direct": 240.0 / 3.2,
                  "batched": 6.85 * BATCHED_COST_RATIO}
SOLVER_REFERENCE = {"n_spans": 20, "speed_kmh": 300.0, "dt_s": 1e-3, "element_length_m": 0.6}


class StudyError(ModelFileError):
    """A study file that cannot be used.

    The message names the file, the key path and what was expected.
    """


# --- the parsed study --------------------------------------------------------------------

@dataclass(frozen=True)
class ModelConfig:
    """``[model]``: what is evaluated."""

    kind: str
    catenary: str | None = None
    pantograph: str | None = None
    n_spans: int | None = None
    element_length_m: float | None = None
    solver: str = "offline-online"
    dt_s: float = 1e-3
    params: dict[str, Any] = field(default_factory=dict)
    sleep_s: float = 0.0


@dataclass(frozen=True)
class ErrorsConfig:
    """``[errors]``: installation errors, each a normalised distribution table."""

    distributions: dict[str, dict[str, Any]] = field(default_factory=dict)
    support_mode: str = "common"
    fixed: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class AnalysisConfig:
    """``[analysis]`` and its sub-tables (``sizing``, ``bootstrap``, ``msets``)."""

    method: str
    trials: int | None = None
    rule: str = "random"
    samples: int | dict[str, int] | None = None  # Sobol': every grouping, or by grouping
    groups: tuple[str, ...] = ()
    group_table: dict[str, list[str]] | None = None
    second_order: bool = False
    resamples: int = 1000
    conf_level: float = 0.95
    order: int | None = None
    cross_truncation: float = 1.0
    target: str | None = None
    d: float | None = None
    rel_error: float | None = None
    alpha: float = 0.05
    sided: str = "two"
    pilot: int = 200
    batch: int = 50
    max_trials: int = 100_000
    sizing: dict[str, Any] | None = None
    bootstrap: dict[str, Any] | None = None
    msets: dict[str, Any] | None = None
    multifidelity: dict[str, Any] | None = None


@dataclass(frozen=True)
class Point:
    """One sweep point: the operation and the catenary changes (``vary`` arguments)."""

    index: int
    speed_kmh: float | None
    uplift_n: float | None
    changes: dict[str, float] = field(default_factory=dict)

    def label(self) -> str:
        """A short label of the point for tables and figures, e.g. ``300 km/h``."""
        parts = []
        if self.speed_kmh is not None:
            parts.append(f"{self.speed_kmh:g} km/h")
        for key, value in self.changes.items():
            if key == "presag_m":
                parts.append(f"pre-sag {value * 1e3:g} mm")
            else:
                parts.append(f"{key} = {value:g}")
        return ", ".join(parts) or "study"

    def values(self) -> dict[str, float]:
        """The point's operation and swept values, by study key (SI or the unit in the key)."""
        out: dict[str, float] = {}
        if self.speed_kmh is not None:
            out["speed_kmh"] = self.speed_kmh
            out["uplift_n"] = float(self.uplift_n)  # type: ignore[arg-type]
        out.update(self.changes)
        return out


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study (build it with :func:`load_study`).

    ``resolved()`` is the study with every default filled in (what ``uqcat check`` prints);
    ``definition()`` is what identifies its results: the resolved study without the execution
    settings, with the SHA-256 of the model files.
    """

    path: str
    name: str
    seed: int
    description: str
    model: ModelConfig
    uplift_rule: str
    speeds: tuple[float, ...]
    uplifts: tuple[float, ...]
    sweep: dict[str, tuple[float, ...]]
    errors: ErrorsConfig
    analysis: AnalysisConfig
    outputs: tuple[str, ...]
    coverage: tuple[float, ...]
    coverage_kind: str
    report: dict[str, Any]
    execution: dict[str, Any]
    files: dict[str, str] = field(default_factory=dict)
    _catenary: Any = field(default=None, repr=False)
    _pantograph: Any = field(default=None, repr=False)

    @property
    def is_catenary(self) -> bool:
        """Whether the study's model is a catenary (not an analytic function)."""
        return self.model.kind == "catenary"

    @property
    def points(self) -> list[Point]:
        """The sweep points: every speed times every combination of swept values."""
        speeds: list[tuple[float | None, float | None]] = (
            list(zip(self.speeds, self.uplifts, strict=True)) if self.is_catenary
            else [(None, None)])
        keys = list(self.sweep)
        combos = list(itertools.product(*(self.sweep[k] for k in keys))) if keys else [()]
        out = []
        for (v, f), combo in itertools.product(speeds, combos):
            out.append(Point(index=len(out), speed_kmh=v, uplift_n=f,
                             changes=dict(zip(keys, combo, strict=True))))
        return out

    def resolved(self) -> dict[str, Any]:
        """The study with every default, as plain JSON types."""
        model = {k: v for k, v in asdict(self.model).items()
                 if k != "params" and v is not None}
        if self.is_catenary:
            for key in ("params", "sleep_s"):
                model.pop(key, None)
        else:
            for key in ("catenary", "pantograph", "n_spans", "element_length_m", "solver",
                        "dt_s"):
                model.pop(key, None)
            model.update(self.model.params)
        keys = _ANALYSIS_KEYS[self.analysis.method]
        analysis = {k: v for k, v in asdict(self.analysis).items()
                    if k in keys and (v is not None or k in ("d", "rel_error"))}
        if "groups" in analysis:
            analysis["groups"] = list(analysis["groups"])
            if analysis["groups"] != ["table"]:
                analysis.pop("group_table", None)
        for sub in ("sizing", "bootstrap", "msets"):
            if getattr(self.analysis, sub) is not None:
                analysis[sub] = {k: v for k, v in getattr(self.analysis, sub).items()
                                 if v is not None}
        if self.analysis.multifidelity is not None:
            from .multifidelity import resolved

            analysis["multifidelity"] = resolved(self.analysis.multifidelity)
        out: dict[str, Any] = {
            "study": {"name": self.name, "seed": self.seed, "description": self.description},
            "model": model,
        }
        if self.is_catenary:
            out["operation"] = {"speed_kmh": list(self.speeds), "uplift_n": list(self.uplifts),
                                "uplift_rule": self.uplift_rule}
            out["sweep"] = {k: list(v) for k, v in self.sweep.items()}
            out["errors"] = {**{k: dict(v) for k, v in self.errors.distributions.items()},
                             "support_mode": self.errors.support_mode,
                             "fixed": dict(self.errors.fixed)}
        out["analysis"] = analysis
        out["outputs"] = {"names": list(self.outputs), "coverage": list(self.coverage),
                          "kind": self.coverage_kind}
        out["report"] = dict(self.report)
        out["execution"] = {k: v for k, v in self.execution.items() if v is not None}
        return out

    def definition(self) -> dict[str, Any]:
        """What the results depend on (execution settings left out; model files hashed)."""
        d = self.resolved()
        d.pop("execution")
        d["files_sha256"] = dict(self.files)
        return d

    # --- models --------------------------------------------------------------------------
    def catenary_at(self, point: Point) -> Any:
        """The nominal catenary of a sweep point (``vary`` of the model file's)."""
        from ..catenary.spec import vary

        cat = self._catenary
        changes: dict[str, Any] = {}
        if self.model.n_spans is not None:
            changes["n_spans"] = self.model.n_spans
        if self.model.element_length_m is not None:
            changes["element_length"] = self.model.element_length_m
        changes.update({SWEEP_KEYS[k]: v for k, v in point.changes.items()})
        return vary(cat, **changes) if changes else cat

    def build_model(self, point: Point, *, fidelity: str = "high") -> Any:
        """The black-box model of a sweep point (picklable).

        ``fidelity``: ``"high"``, or the name of a low-fidelity model of
        ``[analysis.multifidelity]`` (for the same inputs).
        """
        if fidelity != "high":
            from .multifidelity import build_low

            return build_low(self, point, fidelity)
        if not self.is_catenary:
            from ..uq.analytic import SlowModel, make_analytic

            params = {k: (tuple(v) if isinstance(v, list) else v)
                      for k, v in self.model.params.items()}
            model = make_analytic(self.model.kind, **params)
            if self.model.sleep_s > 0:
                model = SlowModel(model, seconds_per_trial=self.model.sleep_s, mode="sleep")
            return model
        from ..model.installed_catenary import InstalledCatenaryModel

        errors = {k: chaospy_distribution(v) for k, v in self.errors.distributions.items()}
        return InstalledCatenaryModel(
            self.catenary_at(point), self._pantograph, errors, speed_kmh=point.speed_kmh,
            uplift_n=point.uplift_n, solver=self.model.solver,
            support_mode=self.errors.support_mode, fixed=dict(self.errors.fixed) or None,
            dt=self.model.dt_s)

    def n_inputs(self) -> int:
        """Number of random inputs (without building the model)."""
        if not self.is_catenary:
            if self.model.kind in ("ishigami", "monomial"):
                return 3 if self.model.kind == "ishigami" else 1
            key = "a" if self.model.kind == "sobol_g" else "coefficients"
            from ..uq.analytic import make_analytic

            return len(self.model.params.get(key, make_analytic(self.model.kind).input_names))
        return len(self._input_layout("type"))

    def _input_layout(self, by: str) -> list[str]:
        """The group of every random input (as ``ErrorSpace.group_names``), from the layout."""
        lay = self.catenary_at(self.points[0]).layout
        per = len(lay.dropper_positions)
        out: list[str] = []
        fixed = set(self.errors.fixed)
        for kind in self.errors.distributions:
            if kind.startswith("dropper"):
                for i in range(lay.n_droppers):
                    s, d = i // per + 1, i % per + 1
                    if f"{kind}[span={s}][dropper={d}]" in fixed:
                        continue
                    out.append({"type": kind, "dropper": f"dropper={d}",
                                "span": f"span={s}"}[by])
                continue
            names = {"common": ["support_height"],
                     "independent": ["messenger_support_height", "steady_arm_height"],
                     "steady_arm_only": ["steady_arm_height"]}[self.errors.support_mode]
            for name in names:
                for k in range(1, lay.n_spans):
                    if f"{name}[support={k}]" in fixed:
                        continue
                    out.append({"type": name, "dropper": "support", "span": f"span={k}"}[by])
        return out

    def n_factors(self, grouping: str | None) -> int:
        """Number of Sobol' factors: groups of a grouping, or inputs."""
        if grouping is None or grouping == "inputs":
            return self.n_inputs()
        if grouping == "table":
            return len(self.analysis.group_table or {})
        return len(dict.fromkeys(self._input_layout(grouping)))


_ANALYSIS_KEYS = {
    "monte_carlo": ("method", "trials", "rule"),
    "pce": ("method", "trials", "rule", "order", "cross_truncation"),
    "sobol": ("method", "samples", "groups", "group_table", "second_order", "resamples",
              "conf_level"),
    "sequential": ("method", "target", "d", "rel_error", "alpha", "sided", "pilot", "batch",
                   "max_trials"),
}


def chaospy_distribution(spec: Mapping[str, Any]) -> Any:
    """The chaospy marginal of one error type of a study's ``[errors]`` table.

    Parameters
    ----------
    spec : mapping
        ``dist`` (``"normal"``, ``"truncnormal"`` or ``"uniform"``) with ``mean`` and
        ``sigma`` [m], or ``lower`` and ``upper`` [m], as in ``docs/studies.md``.

    Returns
    -------
    chaospy.Distribution
    """
    import chaospy

    mean = spec.get("mean", 0.0)
    if spec["dist"] == "normal":
        return chaospy.Normal(mean, spec["sigma"])
    if spec["dist"] == "truncnormal":
        return chaospy.TruncNormal(spec["lower"], spec["upper"], mean, spec["sigma"])
    return chaospy.Uniform(spec["lower"], spec["upper"])


# --- parsing -----------------------------------------------------------------------------

def _numbers_or_one(sec: Section, key: str, default: Any = ..., *,
                    positive: bool = False) -> tuple[float, ...]:
    raw = sec.data.get(key, default)
    if isinstance(raw, list):
        values = sec.numbers(key)
        if not values:
            raise sec.error(key, "expected at least one value")
        for v in values:
            if not math.isfinite(v) or (positive and v <= 0):
                raise sec.error(key, f"every value must be a positive finite number, got {v!r}")
        return values
    return (sec.number(key, default, positive=positive),)


def _boolean(sec: Section, key: str, default: bool) -> bool:
    sec.used.add(key)
    v = sec.data.get(key, default)
    if not isinstance(v, bool):
        raise sec.error(key, f"expected true or false, got {v!r}")
    return v


def _string_list(sec: Section, key: str, default: Sequence[str], *,
                 choices: Sequence[str] = ()) -> tuple[str, ...]:
    sec.used.add(key)
    v = sec.data.get(key, list(default))
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise sec.error(key, f"expected a string or a list of strings, got {v!r}")
    for x in v:
        if choices and x not in choices:
            raise sec.error(key, f"expected one of {', '.join(choices)}, got {x!r}")
    if len(set(v)) != len(v):
        raise sec.error(key, f"values must not repeat, got {v!r}")
    return tuple(v)


def _int_list(sec: Section, key: str, default: Sequence[int], *, minimum: int) -> list[int]:
    sec.used.add(key)
    v = sec.data.get(key, list(default))
    if isinstance(v, int) and not isinstance(v, bool):
        v = [v]
    if not isinstance(v, list) or not v or not all(
            isinstance(x, int) and not isinstance(x, bool) for x in v):
        raise sec.error(key, f"expected an integer or a non-empty list of integers, got {v!r}")
    for x in v:
        if x < minimum:
            raise sec.error(key, f"every value must be at least {minimum}, got {x!r}")
    return list(v)


def _probability_list(sec: Section, key: str, default: Sequence[float]) -> list[float]:
    if key not in sec.data:
        sec.used.add(key)
        return list(default)
    values = list(_numbers_or_one(sec, key))
    for v in values:
        if not 0.0 < v < 1.0:
            raise sec.error(key, f"every value must lie strictly between 0 and 1, got {v!r}")
    return values


def _model_path(study_path: Path, sec: Section, key: str) -> Path:
    rel = sec.string(key)
    p = (study_path.parent / rel).resolve()
    if not p.is_file():
        raise sec.error(key, f"model file not found: {rel!r} (looked for {p})")
    return p


def _parse_model(root: Section, study_path: Path) -> tuple[ModelConfig, Any, Any,
                                                            dict[str, str]]:
    sec = root.table("model")
    kind = sec.string("kind", "catenary", choices=MODEL_KINDS)
    files: dict[str, str] = {}
    if kind == "catenary":
        cat_path = _model_path(study_path, sec, "catenary")
        pan_path = _model_path(study_path, sec, "pantograph")
        try:
            catenary = load_catenary(cat_path)
        except ModelFileError as exc:
            raise sec.error("catenary", str(exc)) from None
        try:
            pantograph = load_pantograph(pan_path)
        except ModelFileError as exc:
            raise sec.error("pantograph", str(exc)) from None
        for key, p in (("catenary", cat_path), ("pantograph", pan_path)):
            files[key] = sha256(p.read_bytes()).hexdigest()
        n_spans = sec.integer("n_spans", None) if "n_spans" in sec.data else None
        if n_spans is not None and n_spans < MIN_SPANS:
            raise sec.error("n_spans", f"must be at least {MIN_SPANS} (a measured span "
                                       f"between two others), got {n_spans!r}")
        sec.used.add("n_spans")
        element_length = (sec.number("element_length_m", positive=True)
                          if "element_length_m" in sec.data else None)
        sec.used.add("element_length_m")
        cfg = ModelConfig(
            kind=kind,
            catenary=sec.data["catenary"],
            pantograph=sec.data["pantograph"],
            n_spans=n_spans,
            element_length_m=element_length,
            solver=sec.string("solver", "offline-online", choices=SOLVERS),
            dt_s=sec.number("dt_s", 1e-3, positive=True, check=dt_problem),
        )
        try:
            from ..catenary.spec import vary

            changes: dict[str, Any] = {}
            if n_spans is not None:
                changes["n_spans"] = n_spans
            if element_length is not None:
                changes["element_length"] = element_length
            varied = vary(catenary, **changes) if changes else None
        except ValueError as exc:
            raise sec.error("n_spans" if n_spans is not None else "element_length_m",
                            str(exc)) from None
        if varied is not None and (problem := size_problem(varied)):
            keys = ", ".join(f"model.{k} = {v!r}" for k, v in (
                ("n_spans", n_spans), ("element_length_m", element_length)) if v is not None)
            raise StudyError(f"{study_path}: {keys}: {problem}")
        sec.finish()
        return cfg, catenary, pantograph, files
    params: dict[str, Any] = {}
    if kind == "ishigami":
        params = {"a": sec.number("a", 7.0), "b": sec.number("b", 0.1)}
    elif kind == "monomial":
        params = {"power": sec.number("power", 5.0, positive=True)}
    elif kind == "sobol_g":
        a = list(sec.numbers("a", [0.0, 1.0, 4.5, 9.0, 99.0, 99.0, 99.0, 99.0]))
        if not a or min(a) < 0:
            raise sec.error("a", f"expected a non-empty list of non-negative numbers, got {a!r}")
        params = {"a": a}
    else:
        coef = list(sec.numbers("coefficients", [1.0, 2.0, 0.5]))
        means = list(sec.numbers("means", [0.0] * len(coef)))
        stds = list(sec.numbers("stds", [1.0] * len(coef)))
        if not coef or len(means) != len(coef) or len(stds) != len(coef):
            raise sec.error("coefficients", "coefficients, means and stds must have the same "
                                            "non-zero length")
        if min(stds) <= 0:
            raise sec.error("stds", f"every value must be positive, got {stds!r}")
        params = {"coefficients": coef, "means": means, "stds": stds,
                  "intercept": sec.number("intercept", 0.0)}
    sleep_s = sec.number("sleep_s", 0.0, non_negative=True)
    for key in ("catenary", "pantograph", "solver", "n_spans", "dt_s"):
        if key in sec.data:
            raise sec.error(key, f"applies to catenary models only (this model is {kind!r})")
    sec.finish()
    return ModelConfig(kind=kind, params=params, sleep_s=sleep_s), None, None, files


def _parse_operation(root: Section, kind: str) -> tuple[str, tuple[float, ...],
                                                        tuple[float, ...]]:
    if kind != "catenary":
        if "operation" in root.data:
            raise root.error("operation", "applies to catenary models only")
        return "none", (), ()
    sec = root.table("operation")
    speeds = _numbers_or_one(sec, "speed_kmh", positive=True)
    for v in speeds:
        if problem := speed_problem(v):
            raise sec.error("speed_kmh", f"{problem}, got {v!r}")
    raw = sec.data.get("uplift_n", "eq9")
    if isinstance(raw, str):
        sec.string("uplift_n", "eq9", choices=("eq9",))
        from ..model.simulation import target_mean_force

        uplifts = tuple(round(target_mean_force(v), 6) for v in speeds)
        rule = "eq9"
    else:
        uplifts = _numbers_or_one(sec, "uplift_n", positive=True)
        rule = "given"
        if len(uplifts) != len(speeds):
            raise sec.error("uplift_n", f"expected one uplift force per speed "
                                        f"({len(speeds)}), got {len(uplifts)}")
    sec.finish()
    return rule, speeds, uplifts


def _parse_sweep(root: Section, kind: str, catenary: Any) -> dict[str, tuple[float, ...]]:
    if "sweep" not in root.data:
        root.used.add("sweep")
        return {}
    if kind != "catenary":
        raise root.error("sweep", "applies to catenary models only")
    sec = root.table("sweep")
    out: dict[str, tuple[float, ...]] = {}
    for key in list(sec.data):
        if key not in SWEEP_KEYS:
            continue
        values = _numbers_or_one(sec, key, positive=key != "presag_m")
        if len(set(values)) != len(values):
            raise sec.error(key, f"values must not repeat, got {list(values)!r}")
        from ..catenary.spec import vary

        for v in values:
            try:
                vary(catenary, **{SWEEP_KEYS[key]: v})
            except ValueError as exc:
                raise sec.error(key, f"{v!r}: {exc}") from None
        out[key] = values
    sec.finish()
    return out


def _parse_distribution(sec: Section, key: str) -> dict[str, Any]:
    raw = sec.data[key]
    if raw is True:
        return {"dist": "normal", "mean": 0.0, "sigma": DEFAULT_SIGMA[key]}
    if isinstance(raw, dict):
        t = sec.table(key)
        dist = t.string("dist", choices=DISTRIBUTIONS)
        if dist == "uniform":
            lower, upper = t.number("lower"), t.number("upper")
            if not lower < upper:
                raise t.error("upper", f"must exceed lower ({lower!r} m), got {upper!r}")
            out = {"dist": dist, "lower": lower, "upper": upper}
        else:
            out = {"dist": dist, "mean": t.number("mean", 0.0),
                   "sigma": t.number("sigma", positive=True)}
            if dist == "truncnormal":
                lower, upper = t.number("lower"), t.number("upper")
                if not lower < upper:
                    raise t.error("upper", f"must exceed lower ({lower!r} m), got {upper!r}")
                if not lower < out["mean"] < upper:
                    raise t.error("mean", f"must lie between lower and upper, got "
                                          f"{out['mean']!r}")
                out.update(lower=lower, upper=upper)
        for bound in ("lower", "upper", "sigma"):
            if bound in out and abs(out[bound]) > MAX_ERROR_SIGMA_M:
                raise t.error(bound, f"expected metres (|value| <= {MAX_ERROR_SIGMA_M:g} m), "
                                     f"got {out[bound]!r}")
        t.finish()
        return out
    sigma = sec.number(key, check=sigma_problem)
    return {"dist": "normal", "mean": 0.0, "sigma": sigma}


def _parse_errors(root: Section, kind: str) -> ErrorsConfig:
    if kind != "catenary":
        if "errors" in root.data:
            raise root.error("errors", "applies to catenary models only")
        return ErrorsConfig()
    sec = root.table("errors")
    dists: dict[str, dict[str, Any]] = {}
    for key in ERROR_TYPES:
        if key in sec.data:
            sec.used.add(key)
            dists[key] = _parse_distribution(sec, key)
    mode = sec.string("support_mode", "common", choices=SUPPORT_MODES)
    fixed_sec = sec.table("fixed", {})
    fixed = {}
    for name in list(fixed_sec.data):
        fixed[name] = fixed_sec.number(name)
    fixed_sec.finish()
    for key in sec.data:
        if key not in sec.used and key not in ("source", "confidence"):
            raise sec.error(key, f"unknown key (error types: {', '.join(ERROR_TYPES)}; "
                                 "options: support_mode, fixed)")
    if not dists:
        raise root.error("errors", f"give at least one error type ({', '.join(ERROR_TYPES)})")
    sec.finish()
    return ErrorsConfig(distributions=dists, support_mode=mode, fixed=fixed)


def _parse_analysis(root: Section, kind: str, outputs: tuple[str, ...],
                    input_names: Sequence[str],
                    model_params: dict[str, Any] | None = None) -> AnalysisConfig:
    sec = root.table("analysis")
    method = sec.string("method", choices=ANALYSIS_METHODS)
    target_default = "nu" if kind == "catenary" else "y"
    kw: dict[str, Any] = {"method": method}
    if method in ("monte_carlo", "pce"):
        kw["trials"] = sec.integer("trials", minimum=2 if method == "monte_carlo" else 10)
        kw["rule"] = sec.string("rule", "random", choices=DESIGN_RULES)
    if method == "pce":
        kw["order"] = sec.integer("order", minimum=1)
        kw["cross_truncation"] = sec.number(
            "cross_truncation", 1.0,
            check=lambda v: "must lie in (0, 1]" if not 0 < v <= 1 else None)
    if method == "sobol":
        if kind == "catenary":
            kw["groups"] = _string_list(sec, "groups", ["type"], choices=GROUPINGS)
            if not kw["groups"]:
                raise sec.error("groups", f"give at least one of {', '.join(GROUPINGS)}")
            kw["samples"] = parse_sobol_samples(sec, kw["groups"])
        else:
            kw["samples"] = sec.integer("samples", minimum=2)
            raw = sec.data.get("groups")
            if raw is None:
                sec.used.add("groups")
                kw["groups"] = ("inputs",)
            else:
                table = sec.table("groups")
                groups: dict[str, list[str]] = {}
                for g in list(table.data):
                    members = list(_string_list(table, g, [], choices=tuple(input_names)))
                    if not members:
                        raise table.error(g, "expected at least one input")
                    groups[g] = members
                table.finish()
                seen = [m for ms in groups.values() for m in ms]
                if sorted(seen) != sorted(input_names):
                    raise sec.error("groups", f"every input ({', '.join(input_names)}) must be "
                                              f"in exactly one group")
                kw["groups"] = ("table",)
                kw["group_table"] = groups
        kw["second_order"] = _boolean(sec, "second_order", False)
        kw["resamples"] = sec.integer("resamples", 1000, minimum=10)
        kw["conf_level"] = sec.number("conf_level", 0.95,
                                      check=lambda v: "must lie in (0, 1)"
                                      if not 0 < v < 1 else None)
    if method == "sequential":
        kw["target"] = sec.string("target", target_default, choices=outputs)
        kw["d"] = sec.number("d", positive=True) if "d" in sec.data else None
        kw["rel_error"] = (sec.number("rel_error", check=lambda v: "must lie in (0, 1)"
                                      if not 0 < v < 1 else None)
                           if "rel_error" in sec.data else None)
        sec.used.update(("d", "rel_error"))
        if kw["d"] is None and kw["rel_error"] is None:
            raise sec.error("d", "give d (mean, Eq. 6) and/or rel_error (variance, Eq. 8)")
        kw["alpha"] = sec.number("alpha", 0.05, check=lambda v: "must lie in (0, 1)"
                                 if not 0 < v < 1 else None)
        kw["sided"] = sec.string("sided", "two", choices=("two", "one"))
        kw["pilot"] = sec.integer("pilot", 200, minimum=2)
        kw["batch"] = sec.integer("batch", 50, minimum=1)
        kw["max_trials"] = sec.integer("max_trials", 100_000, minimum=kw["pilot"])
    if "multifidelity" in sec.data:
        from . import multifidelity as mfstudy

        kw["multifidelity"] = mfstudy.parse(
            sec, method=method, kind=kind, trials=kw.get("trials") or 0, rule=kw.get("rule", ""),
            samples=kw.get("samples") or 0, groups=kw.get("groups", ("inputs",)),
            second_order=kw.get("second_order", False),
            nested_rules=NESTED_RULES, outputs=outputs, model_params=model_params)
    post = method in ("monte_carlo", "sequential")
    for name in ("sizing", "bootstrap", "msets"):
        if name in sec.data and not post:
            raise sec.error(name, f"applies to monte_carlo and sequential analyses only "
                                  f"(method is {method!r})")
    if post:
        target_key = target_default if kw.get("target") is None else kw["target"]
        if "sizing" in sec.data:
            t = sec.table("sizing")
            kw["sizing"] = {
                "output": t.string("output", target_key, choices=outputs),
                "alphas": _probability_list(t, "alphas", [0.05, 0.02, 0.01]),
                "rel_errors": _probability_list(t, "rel_errors", [0.05, 0.02, 0.01]),
                "d": list(_numbers_or_one(t, "d", positive=True)) if "d" in t.data else [],
                "sided": t.string("sided", "two", choices=("two", "one")),
            }
            t.used.add("d")
            t.finish()
        if "bootstrap" in sec.data:
            t = sec.table("bootstrap")
            kw["bootstrap"] = {
                "output": t.string("output", target_key, choices=outputs),
                "sizes": _int_list(t, "sizes", [], minimum=2) if "sizes" in t.data else [],
                "resamples": t.integer("resamples", 2000, minimum=10),
                "level": t.number("level", 0.99, check=lambda v: "must lie in "
                                       "(0, 1)" if not 0 < v < 1 else None),
                "method": t.string("method", "percentile", choices=("percentile", "bca")),
            }
            t.used.add("sizes")
            t.finish()
        if "msets" in sec.data:
            t = sec.table("msets")
            kw["msets"] = {
                "output": t.string("output", target_key, choices=outputs),
                "sets": t.integer("sets", minimum=2),
                "trials": _int_list(t, "trials", [], minimum=2),
                "source": t.string("source", "fresh", choices=("fresh", "sample")),
            }
            t.finish()
    sec.finish()
    cfg = AnalysisConfig(**kw)
    if cfg.trials is not None and cfg.bootstrap is not None:
        for n in cfg.bootstrap["sizes"]:
            if n > cfg.trials:
                raise StudyError(f"{root.path}: analysis.bootstrap.sizes: {n} exceeds "
                                 f"analysis.trials ({cfg.trials})")
    if cfg.msets is not None and cfg.msets["source"] == "sample" and cfg.trials is not None:
        need = cfg.msets["sets"] * max(cfg.msets["trials"])
        if need > cfg.trials:
            raise StudyError(f"{root.path}: analysis.msets: source = \"sample\" needs "
                             f"{need} trials ({cfg.msets['sets']} disjoint sets of "
                             f"{max(cfg.msets['trials'])}), analysis.trials is {cfg.trials}")
    return cfg


def load_study(path: str | os.PathLike[str]) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path : path-like
        The study file (TOML). Model file paths in it are relative to its folder.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        Naming the file, the key path and what was expected, for the first problem found.
    """
    p = Path(path)
    try:
        return _load(p)
    except StudyError:
        raise
    except ModelFileError as exc:
        raise StudyError(str(exc)) from None


def _load(p: Path) -> Study:
    root = read_toml(p)
    head = root.table("study")
    name = head.string("name")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise head.error("name", f"expected letters, digits, '.', '_' or '-' (it names the "
                                 f"results folder), got {name!r}")
    seed = head.integer("seed", minimum=0)
    description = head.string("description", "")
    head.finish()

    model, catenary, pantograph, files = _parse_model(root, p)
    kind = model.kind
    rule, speeds, uplifts = _parse_operation(root, kind)
    sweep = _parse_sweep(root, kind, catenary)
    errors = _parse_errors(root, kind)

    model_outputs = OUTPUTS if kind == "catenary" else ("y",)
    out_sec = root.table("outputs", {})
    names = _string_list(out_sec, "names",
                         DEFAULT_CATENARY_OUTPUTS if kind == "catenary" else ["y"],
                         choices=model_outputs)
    if not names:
        raise out_sec.error("names", "expected at least one output")
    coverage = tuple(_probability_list(out_sec, "coverage", [0.95]))
    coverage_kind = out_sec.string("kind", "symmetric", choices=("symmetric", "shortest"))
    out_sec.finish()

    if kind == "catenary":
        input_names: list[str] = []
    else:
        from ..uq.analytic import make_analytic

        params = {k: (tuple(v) if isinstance(v, list) else v) for k, v in model.params.items()}
        input_names = list(make_analytic(kind, **params).input_names)
    analysis = _parse_analysis(root, kind, model_outputs, input_names, model.params)

    rep = root.table("report", {})
    report = {
        "first_trials": rep.integer("first_trials", 50, minimum=2),
        "spectra_trials": rep.integer("spectra_trials", 3 if kind == "catenary" else 0,
                                      minimum=0),
        "bins": rep.integer("bins", 40, minimum=5),
        "figures": _boolean(rep, "figures", True),
    }
    rep.finish()
    if kind != "catenary" and report["spectra_trials"]:
        raise rep.error("spectra_trials", "applies to catenary models only")

    ex = root.table("execution", {})
    execution = {
        "workers": ex.integer("workers", 1, minimum=1),
        "backend": ex.string("backend", "loky", choices=BACKENDS),
        "scheduler": ex.string("scheduler", "") or None,
        "chunk_size": ex.integer("chunk_size", 0, minimum=0) or None,
    }
    ex.finish()
    root.finish()

    study = Study(path=str(p), name=name, seed=seed, description=description, model=model,
                  uplift_rule=rule, speeds=speeds, uplifts=uplifts, sweep=sweep,
                  errors=errors, analysis=analysis, outputs=names, coverage=coverage,
                  coverage_kind=coverage_kind, report=report, execution=execution,
                  files=files, _catenary=catenary, _pantograph=pantograph)
    if kind == "catenary":
        if errors.fixed:
            from ..model.error_space import error_space

            try:
                error_space(study.catenary_at(study.points[0]),
                            {k: chaospy_distribution(v) for k, v in errors.distributions.items()},
                            support_mode=errors.support_mode, fixed=errors.fixed)
            except ValueError as exc:
                raise StudyError(f"{p}: errors.fixed: {exc}") from None
        if study.n_inputs() == 0:
            raise StudyError(f"{p}: errors: every error is fixed; nothing is random")
        _check_low_fidelity_errors(study)
    check_pce(study)
    check_resources(study)
    return study


def _check_low_fidelity_errors(study: Study) -> None:
    """Refuse a low-fidelity model that cannot represent the study's errors."""
    from .multifidelity import NOMINAL_MESH_KINDS

    mf = study.analysis.multifidelity
    moving = "dropper_spacing" in study.errors.distributions
    if moving and study.model.solver == "batched":
        raise StudyError(
            f"{study.path}: model.solver: 'batched' keeps the nominal mesh and cannot move "
            "droppers (errors.dropper_spacing); use solver = 'offline-online' (the exact "
            "solver) for dropper spacing errors")
    if mf is None or not moving:
        return
    for name, spec in mf["models"].items():
        if spec["kind"] in NOMINAL_MESH_KINDS and spec.get("spacing", "moved") == "moved":
            raise StudyError(
                f"{study.path}: analysis.multifidelity.models.{name}.kind: {spec['kind']!r} "
                "keeps the nominal mesh and cannot move droppers (errors.dropper_spacing); "
                "use kind = 'coarse', or spacing = 'nominal' to leave the spacing errors to "
                "the exact solver (offline-online) and out of this model")


def pce_terms(n_inputs: int, order: int, cross_truncation: float = 1.0) -> int:
    """Number of polynomials of a PCE basis.

    ``C(n_inputs + order, order)`` for total order, fewer with a hyperbolic truncation ``q < 1``
    (counted as chaospy builds the basis).
    """
    total = math.comb(n_inputs + order, order)
    if cross_truncation >= 1.0 or total > 2_000_000:
        return total
    import numpoly

    return len(numpoly.glexindex(0, order + 1, n_inputs, cross_truncation=cross_truncation))


def check_pce(study: Study, key: str | None = None) -> None:
    """Refuse a PCE that a least-squares fit cannot give.

    One with at least as many terms as trials (the fit would interpolate and its leave-one-out
    error would be undefined).
    """
    a = study.analysis
    if a.method != "pce":
        return
    n_in = study.n_inputs()
    terms = pce_terms(n_in, int(a.order), a.cross_truncation)  # type: ignore[arg-type]
    if terms >= int(a.trials):  # type: ignore[arg-type]
        where = key or "analysis.order"
        raise StudyError(
            f"{study.path}: {where}: a PCE of order {a.order} in {n_in} inputs has "
            f"{terms:,} terms; a least-squares fit needs more trials than terms "
            f"(trials = {a.trials}): lower analysis.order or raise analysis.trials")


#: The key that sets the size of each part of an analysis (for messages).
_PART_KEYS = {"mc": "analysis.trials", "pce": "analysis.trials",
              "sequential": "analysis.max_trials", "msets": "analysis.msets.trials",
              "mflo": "analysis.multifidelity.trials"}


def memory_limit() -> int:
    """Bytes a run may hold in memory for its designs and results.

    Half of the machine's physical memory (8 GiB where the system does not say).
    """
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return 8 << 30


def check_resources(study: Study, key: str | None = None) -> None:
    """Refuse a study whose designs and results cannot fit in memory, before any allocation.

    Each part of the analysis holds its design ``(rows, n_inputs)`` and outputs
    ``(rows, n_outputs)`` as float64, a few copies of each, and per-trial bookkeeping; the
    estimate is ``rows * (8 * 4 * (n_inputs + n_outputs) + 64)`` bytes, against
    :func:`memory_limit`. ``key`` names the option that set the size (``--trials``).
    """
    limit = memory_limit()
    n_in = study.n_inputs()
    n_out = len(OUTPUTS) if study.is_catenary else 1
    for part, rows in runs_per_point(study).items():
        if part in ("nominal", "spectra"):
            continue
        need = rows * (8 * 4 * (n_in + n_out) + 64)
        if need > limit:
            where = key or _PART_KEYS.get(part, "analysis.samples")
            raise StudyError(
                f"{study.path}: {where}: the {part} part needs {rows:,} model runs of "
                f"{n_in} inputs, about {_bytes(need)} of memory for its design and results; "
                f"the limit is {_bytes(limit)} (half of this machine's memory)")


def _bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def runs_per_point(study: Study) -> dict[str, int]:
    """Model runs of one sweep point, by part of the analysis (``sequential``: at most)."""
    a = study.analysis
    out: dict[str, int] = {}
    if a.method in ("monte_carlo", "pce"):
        out["mc" if a.method == "monte_carlo" else "pce"] = int(a.trials)  # type: ignore[arg-type]
    elif a.method == "sequential":
        out["sequential"] = a.max_trials
    else:
        for grouping in a.groups:
            k = study.n_factors(None if grouping == "inputs" else grouping)
            step = 2 * k + 2 if a.second_order else k + 2
            out[f"sobol-{grouping}"] = sobol_samples(a.samples, grouping) * step  # type: ignore[arg-type]
            if a.multifidelity is not None:  # the cheap model on M >= N base samples
                from .multifidelity import sobol_partner

                n_lo = sobol_partner(a.multifidelity)[1]["samples"]
                out[f"sobollo-{grouping}"] = sobol_samples(n_lo, grouping) * step
    if a.msets is not None and a.msets["source"] == "fresh":
        out["msets"] = a.msets["sets"] * sum(a.msets["trials"])
    if a.multifidelity is not None and a.method == "monte_carlo":
        from .multifidelity import runs

        out.update(runs(a.multifidelity, int(a.trials)))  # type: ignore[arg-type]
    if study.is_catenary:
        out["nominal"] = 1
        out["spectra"] = min(study.report["spectra_trials"], _main_trials(study))
    return out


def _main_trials(study: Study) -> int:
    a = study.analysis
    if a.method == "sobol":
        return min(sobol_samples(a.samples, g) for g in a.groups)  # type: ignore[arg-type]
    return int(a.trials if a.trials is not None else a.pilot if a.method == "sequential"
               else 0)


def with_trials(study: Study, n: int) -> Study:
    """The study with another trial count (Sobol': base sample size; sequential: the limit)."""
    from dataclasses import replace

    a = study.analysis
    minimum = 10 if a.method == "pce" else 2  # as analysis.trials in the study file
    if n < minimum:
        raise StudyError(f"--trials: must be at least {minimum} for a {a.method} analysis, "
                         f"got {n}")
    if a.multifidelity is not None and a.method == "sobol":
        for name, spec in a.multifidelity["models"].items():
            least = min(sobol_samples(spec["samples"], g) for g in a.groups)
            if n > least:
                raise StudyError(f"--trials: {n} exceeds the {least} base samples of the "
                                 f"low-fidelity model {name!r}")
    elif a.multifidelity is not None:
        for name, spec in a.multifidelity["models"].items():
            if spec["trials"] is not None and n > spec["trials"]:
                raise StudyError(f"--trials: {n} exceeds the {spec['trials']} trials of the "
                                 f"low-fidelity model {name!r}")
        a = replace(a, multifidelity={**a.multifidelity,
                                      "pilot": min(a.multifidelity["pilot"], n)})
    if a.method in ("monte_carlo", "pce"):
        new = replace(a, trials=n)
    elif a.method == "sobol":
        new = replace(a, samples=n)
    else:
        if n < a.pilot:
            raise StudyError(f"--trials: the sequential limit must be at least the pilot "
                             f"({a.pilot}), got {n}")
        new = replace(a, max_trials=n)
    if new.bootstrap is not None and new.trials is not None:
        new = replace(new, bootstrap={**new.bootstrap, "sizes": [
            s for s in new.bootstrap["sizes"] if s <= new.trials]})
    if (new.msets is not None and new.msets["source"] == "sample" and new.trials is not None
            and new.msets["sets"] * max(new.msets["trials"]) > new.trials):
        raise StudyError(f"--trials: {n} trials are too few for the M-sets taken from the "
                         "sample")
    out = replace(study, analysis=new)
    check_pce(out, key="--trials")
    check_resources(out, key="--trials")
    return out
