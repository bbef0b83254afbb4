"""Study files: one TOML file describes one experiment; :func:`run_study` carries it out.

A study names its model (a catenary and a pantograph model file, or a built-in analytic
function), the operation (speeds and uplift forces), the sweep points, the installation errors,
the solver, the analysis (Monte Carlo, sequential Monte Carlo, Sobol' indices or a PCE
surrogate, with trial sizing, bootstrap and M-sets), the outputs and coverage levels, the seed
and the execution defaults. The schema, every key with its type, default and unit, is in
``docs/studies.md``.

Every problem in a study file is a :class:`StudyError` (a ``ValueError``) naming the file, the
key path and what was expected.

Seeding: the study seed makes every random number through :func:`uqcat.uq.sampling.spawn`
with a fixed name per consumer (``"design"``, ``"sobol/design/<groups>"``, ``"bootstrap"``,
``"msets"``, ...). Every sweep point uses the same design (common random numbers: the same
installation errors at every speed and pre-sag), so differences between points are not blurred
by sampling noise. Same seed, same numbers, whatever the workers or the backend.

Results: one ledger per sweep point and part of the analysis
(``ledger-p000-mc.sqlite``, ``ledger-p000-sobol-type.sqlite``, ``ledger-p000-msets.sqlite``,
...), each holding the resolved study in its definition; :func:`summarize` rebuilds every
statistic from the ledgers alone.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import signal
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from hashlib import sha256
from pathlib import Path
from typing import Any

import numpy as np

from .io import ModelFileError, Section, load_catenary, load_pantograph, read_toml

__all__ = [
    "ANALYSIS_METHODS",
    "ANALYTIC_KINDS",
    "SOLVERS",
    "SOLVER_SECONDS",
    "Point",
    "Study",
    "StudyError",
    "StudyRun",
    "estimate_cost",
    "load_study",
    "read_run",
    "run_study",
    "summarize",
    "with_trials",
    "write_outputs",
]

ANALYTIC_KINDS = ("ishigami", "sobol_g", "linear_gaussian")
MODEL_KINDS = ("catenary", *ANALYTIC_KINDS)
SOLVERS = ("offline-online", "direct", "fast")
ANALYSIS_METHODS = ("monte_carlo", "sequential", "sobol", "pce")
DESIGN_RULES = ("random", "lhs", "sobol", "halton")
GROUPINGS = ("type", "dropper", "span")
ERROR_TYPES = ("dropper_length", "dropper_spacing", "support_height")
SUPPORT_MODES = ("common", "independent", "steady_arm_only")
DISTRIBUTIONS = ("normal", "truncnormal", "uniform")
BACKENDS = ("loky", "dask", "ray")
# The paper, sections 4.1-4.3.
PAPER_SIGMA = {"dropper_length": 6.6e-3, "dropper_spacing": 0.02, "support_height": 0.02}
SWEEP_KEYS = {  # study key -> argument of uqcat.catenary.spec.vary
    "presag_m": "presag",
    "contact_tension_n": "contact_tension",
    "messenger_tension_n": "messenger_tension",
    "steady_arm_mass_kg": "steady_arm_mass",
}
CATENARY_OUTPUTS = ("nu", "t_cl_percent", "dz_max_mm", "f_max_n", "f_mean_n", "f_std_n",
                    "f_stat_max_n", "f_stat_min_n", "ss_max_permille", "dss_max_permille",
                    "nu_h", "nu_hhat", "cw_height_std_mm", "cw_height_maxdev_mm")
DEFAULT_CATENARY_OUTPUTS = ("nu", "t_cl_percent", "dz_max_mm", "f_max_n", "ss_max_permille",
                            "dss_max_permille")

#: Wall time of one trial [s] on one core of the 20-span benchmark at 300 km/h, dt = 1 ms,
#: 0.6 m elements, as ``benchmarks/simulate.py`` measured it on the project's 2-core machine
#: when idle: offline-online 12.9 s plus about 1 s of statics, direct 85 s (the
#: run stops one span after the measurement window, 10,560 steps).
#: ``fast`` is a provisional figure until its benchmark measures it.
#: ``uqcat check --measure`` times one run instead.
SOLVER_SECONDS = {"offline-online": 14.0, "direct": 86.0, "fast": 1.0}
_REFERENCE = {"n_spans": 20, "speed_kmh": 300.0, "dt_s": 1e-3}


class StudyError(ModelFileError):
    """A study file that cannot be used; the message names the file, the key path and what
    was expected."""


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
    samples: int | None = None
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


@dataclass(frozen=True)
class Point:
    """One sweep point: the operation and the catenary changes (``vary`` arguments)."""

    index: int
    speed_kmh: float | None
    uplift_n: float | None
    changes: dict[str, float] = field(default_factory=dict)

    def label(self) -> str:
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
                analysis[sub] = dict(getattr(self.analysis, sub))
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
        from .catenary.spec import vary

        cat = self._catenary
        changes: dict[str, Any] = {}
        if self.model.n_spans is not None:
            changes["n_spans"] = self.model.n_spans
        if self.model.element_length_m is not None:
            changes["element_length"] = self.model.element_length_m
        changes.update({SWEEP_KEYS[k]: v for k, v in point.changes.items()})
        return vary(cat, **changes) if changes else cat

    def build_model(self, point: Point) -> Any:
        """The black-box model of a sweep point (picklable)."""
        if not self.is_catenary:
            from .uq.analytic import SlowModel, make_analytic

            params = {k: (tuple(v) if isinstance(v, list) else v)
                      for k, v in self.model.params.items()}
            model = make_analytic(self.model.kind, **params)
            if self.model.sleep_s > 0:
                model = SlowModel(model, seconds_per_trial=self.model.sleep_s, mode="sleep")
            return model
        from .model import InstalledCatenaryModel

        errors = {k: _chaospy_dist(v) for k, v in self.errors.distributions.items()}
        return InstalledCatenaryModel(
            self.catenary_at(point), self._pantograph, errors, speed_kmh=point.speed_kmh,
            uplift_n=point.uplift_n, solver=self.model.solver,
            support_mode=self.errors.support_mode, fixed=dict(self.errors.fixed) or None,
            dt=self.model.dt_s)

    def distribution(self, model: Any) -> Any:
        return model.distribution

    def n_inputs(self) -> int:
        """Number of random inputs (without building the model)."""
        if not self.is_catenary:
            if self.model.kind == "ishigami":
                return 3
            key = "a" if self.model.kind == "sobol_g" else "coefficients"
            from .uq.analytic import make_analytic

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


def _chaospy_dist(spec: Mapping[str, Any]) -> Any:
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
        if n_spans is not None and n_spans < 3:
            raise sec.error("n_spans", f"must be at least 3 (a measured span between two "
                                       f"others), got {n_spans!r}")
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
            dt_s=sec.number("dt_s", 1e-3, positive=True,
                            check=lambda v: "must not exceed 0.01 s" if v > 0.01 else None),
        )
        try:
            from .catenary.spec import vary

            changes: dict[str, Any] = {}
            if n_spans is not None:
                changes["n_spans"] = n_spans
            if element_length is not None:
                changes["element_length"] = element_length
            if changes:
                vary(catenary, **changes)
        except ValueError as exc:
            raise sec.error("n_spans" if n_spans is not None else "element_length_m",
                            str(exc)) from None
        sec.finish()
        return cfg, catenary, pantograph, files
    params: dict[str, Any] = {}
    if kind == "ishigami":
        params = {"a": sec.number("a", 7.0), "b": sec.number("b", 0.1)}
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
        if v > 500:
            raise sec.error("speed_kmh", f"expected a train speed in km/h up to 500, got {v!r}")
    raw = sec.data.get("uplift_n", "eq9")
    if isinstance(raw, str):
        sec.string("uplift_n", "eq9", choices=("eq9",))
        from .simulation import target_mean_force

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
        from .catenary.spec import vary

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
        return {"dist": "normal", "mean": 0.0, "sigma": PAPER_SIGMA[key]}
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
            if bound in out and abs(out[bound]) > 0.5:
                raise t.error(bound, f"expected metres (|value| <= 0.5 m), got {out[bound]!r}")
        t.finish()
        return out
    sigma = sec.number(key, non_negative=True,
                       check=lambda v: "expected a standard deviation in metres (at most "
                                       "0.5 m)" if v > 0.5 else None)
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
                    input_names: Sequence[str]) -> AnalysisConfig:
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
        kw["samples"] = sec.integer("samples", minimum=2)
        if kind == "catenary":
            kw["groups"] = _string_list(sec, "groups", ["type"], choices=GROUPINGS)
            if not kw["groups"]:
                raise sec.error("groups", f"give at least one of {', '.join(GROUPINGS)}")
        else:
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

    model_outputs = CATENARY_OUTPUTS if kind == "catenary" else ("y",)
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
        from .uq.analytic import make_analytic

        params = {k: (tuple(v) if isinstance(v, list) else v) for k, v in model.params.items()}
        input_names = list(make_analytic(kind, **params).input_names)
    analysis = _parse_analysis(root, kind, model_outputs, input_names)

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
            from .model import error_space

            try:
                error_space(study.catenary_at(study.points[0]),
                            {k: _chaospy_dist(v) for k, v in errors.distributions.items()},
                            support_mode=errors.support_mode, fixed=errors.fixed)
            except ValueError as exc:
                raise StudyError(f"{p}: errors.fixed: {exc}") from None
        if study.n_inputs() == 0:
            raise StudyError(f"{p}: errors: every error is fixed; nothing is random")
    return study


def with_trials(study: Study, n: int) -> Study:
    """The study with another trial count (Sobol': base sample size; sequential: the limit)."""
    from dataclasses import replace

    a = study.analysis
    if n < 2:
        raise StudyError(f"--trials: must be at least 2, got {n}")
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
    return replace(study, analysis=new)


# --- cost estimate -----------------------------------------------------------------------

@dataclass
class CostEstimate:
    """Model runs a study implies and the time they take."""

    runs: int
    runs_by_part: dict[str, int]
    seconds_per_run: float
    per_run_source: str
    workers: int
    upper_bound: bool = False

    @property
    def seconds(self) -> float:
        return self.runs * self.seconds_per_run / max(1, self.workers)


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
            out[f"sobol-{grouping}"] = int(a.samples) * step  # type: ignore[operator]
    if a.msets is not None and a.msets["source"] == "fresh":
        out["msets"] = a.msets["sets"] * sum(a.msets["trials"])
    if study.is_catenary:
        out["nominal"] = 1
        out["spectra"] = min(study.report["spectra_trials"], _main_trials(study))
    return out


def _main_trials(study: Study) -> int:
    a = study.analysis
    return int(a.trials if a.trials is not None else a.pilot if a.method == "sequential"
               else a.samples or 0)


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
        scale = ((n_spans / _REFERENCE["n_spans"]) ** 1.5 * (_REFERENCE["speed_kmh"] / speed)
                 * (_REFERENCE["dt_s"] / study.model.dt_s))
        per = SOLVER_SECONDS[study.model.solver] * scale
        source = (f"{SOLVER_SECONDS[study.model.solver]:g} s per run of the 20-span benchmark "
                  f"with the {study.model.solver} solver, scaled to {n_spans} spans and "
                  f"{speed:g} km/h")
    else:
        model = study.build_model(points[0])
        from .uq.sampling import design

        x = design(model.distribution, 1, rng=0)
        reps = 1 if study.is_catenary else 200
        t0 = time.perf_counter()
        for _ in range(reps):
            model(x)
        per = (time.perf_counter() - t0) / reps
        source = "measured with one run" if study.is_catenary else f"measured ({reps} runs)"
    return CostEstimate(runs=runs, runs_by_part=runs_by_part, seconds_per_run=per,
                        per_run_source=source, workers=workers,
                        upper_bound=study.analysis.method == "sequential")


# --- running -----------------------------------------------------------------------------

@dataclass
class StudyRun:
    """What :func:`run_study` did: where, how long, and how many trials failed."""

    out: Path
    summary: dict[str, Any]
    wall_s: float
    n_trials: int
    n_failed: int
    interrupted: bool = False


class RunFailed(RuntimeError):
    """A study could not produce its results (no successful trial, nominal run failed...)."""


def ledger_path(out: Path, point: int, part: str) -> Path:
    return out / f"ledger-p{point:03d}-{part}.sqlite"


def _set_meta(path: Path, key: str, value: Any) -> None:
    """Store an extra JSON value in a ledger (e.g. the nominal outputs)."""
    from .store import annotate_ledger

    annotate_ledger(path, key, json.dumps(_jsonable(value), allow_nan=False))


def _jsonable(value: Any) -> Any:
    """Plain JSON types, NaN and infinities as null."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


def _ledger(study: Study, path: Path, point: Point, part: str, model: Any) -> Any:
    from .runner import check_model
    from .store import Ledger

    inputs, outputs = check_model(model)
    definition = {"study": study.definition(), "point": point.index, "part": part,
                  "values": point.values()}
    return Ledger(path, definition=definition, seed=study.seed, input_names=inputs,
                  output_names=outputs)


def _design(study: Study, model: Any, part: str) -> tuple[np.ndarray, Any]:
    """The design of a part (drawn from the study seed; the same at every point)."""
    from .uq.sampling import design, spawn
    from .uq.sobol import sobol_design

    a = study.analysis
    dist = model.distribution
    if part in ("mc", "pce"):
        return design(dist, int(a.trials), rule=a.rule,  # type: ignore[arg-type]
                      rng=spawn(study.seed, "design")), None
    if part.startswith("sobol-"):
        grouping = part[len("sobol-"):]
        if grouping == "inputs":
            groups = None
        elif grouping == "table":
            groups = a.group_table
        else:
            groups = model.space.group_names(grouping)
        return sobol_design(dist, int(a.samples), groups=groups,  # type: ignore[arg-type]
                            names=model.input_names, calc_second_order=a.second_order,
                            rng=spawn(study.seed, f"sobol/design/{grouping}"))
    if part == "msets":
        m = a.msets
        gen = spawn(study.seed, "msets")
        blocks = [design(dist, int(s), rule="random", rng=gen)
                  for s in m["trials"] for _ in range(m["sets"])]  # type: ignore[index]
        return np.vstack(blocks), None
    raise ValueError(f"unknown part {part!r}")


def _sequential_design(study: Study, model: Any, n: int) -> np.ndarray:
    """The first ``n`` rows of the sequential stream (a prefix of one long random stream)."""
    from .uq.sampling import spawn, unit_design

    U = unit_design(n, len(model.input_names), rule="random", rng=spawn(study.seed, "design"))
    from .uq.sampling import unit_to_distribution

    return unit_to_distribution(model.distribution, U)


def _spectrum_run(catenary: Any, pantograph: Any, kw: dict[str, Any], deviations: Any,
                  max_hz: float = 30.0) -> dict[str, Any]:
    """One run for the report's spectra: outputs, and the amplitude spectrum of the 20 Hz
    filtered contact force in the measurement window up to ``max_hz``. A failed installed
    trial is returned as its reason (the runner records it too); a failed nominal run
    raises."""
    from .metrics import force_spectrum, lowpass, window_mask
    from .simulation import measurement_window, simulate, static_geometry

    try:
        res = simulate(catenary, pantograph, deviations=deviations, **kw)
    except Exception as exc:
        if deviations is None:
            raise
        return {"error": f"{type(exc).__name__}: {exc}"}
    traj = res.trajectory
    x_lo, x_hi, _ = measurement_window(catenary)
    f = lowpass(traj.contact_force, kw["dt"])
    freq, amp = force_spectrum(f[window_mask(traj.x, (x_lo, x_hi))], kw["dt"])
    keep = freq <= max_hz
    out: dict[str, Any] = {"frequency_hz": freq[keep], "amplitude": amp[keep]}
    if deviations is None:
        out["outputs"] = {**res.metrics, **static_geometry(res.static, res.static)}
    return out


def _spectra(study: Study, point: Point, model: Any, X: np.ndarray, n_trials: int,
             **execution: Any) -> dict[str, Any]:
    """Amplitude spectra of the 20 Hz filtered contact force in the measurement window, for
    the nominal catenary and the first ``n_trials`` trials, and the nominal outputs; the runs
    go to the study's backend (``execution``: workers, backend, scheduler)."""
    from .runner import map_calls

    cat = study.catenary_at(point)
    kw = {"speed_kmh": point.speed_kmh, "uplift_n": point.uplift_n,
          "solver": study.model.solver, "dt": study.model.dt_s}
    calls = [(cat, study._pantograph, kw, None)]
    calls += [(cat, study._pantograph, kw, model.space.deviations(x)) for x in X[:n_trials]]
    nominal, *runs = map_calls(_spectrum_run, calls, **execution)
    freq = nominal["frequency_hz"]
    trials = []
    for run in runs:
        if "error" in run:
            trials.append({"error": run["error"]})
        else:
            trials.append({"amplitude": run["amplitude"][:freq.size].tolist()})
    return {"nominal": nominal["outputs"], "spectra": {
        "frequency_hz": freq.tolist(), "nominal": nominal["amplitude"].tolist(),
        "trials": trials,
        "span_pass_hz": point.speed_kmh / 3.6 / cat.layout.span_length,  # type: ignore[operator]
        "filter_hz": 20.0}}


def run_study(
    study: Study,
    out: str | os.PathLike[str] | None = None,
    *,
    workers: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> StudyRun:
    """Run a study: every sweep point and part into its ledger, then the summary and files.

    Parameters
    ----------
    study : Study
    out : path-like, optional
        Results folder (default ``results/<study name>``).
    workers, backend, scheduler : optional
        Override the study's ``[execution]``.
    resume : bool
        Continue a run whose ledgers are in ``out``; without it a folder holding trials is
        an error.
    retry_failed : bool
        With ``resume``: forget the trials recorded as failed, so that they run again (after
        a fix, say).
    progress : bool
        Progress bars on stderr.
    log : callable, optional
        Receives one line per stage.

    Raises
    ------
    StudyError
        When ``out`` already holds trials and ``resume`` is false.
    uqcat.runner.TrialsInterrupted
        On Ctrl-C (SIGINT or SIGTERM); the finished chunks are in the ledgers.
    RunFailed
        When a point has no successful trial or its nominal run fails.
    """
    from .runner import run_trials

    say = log or (lambda s: None)
    out_dir = Path(out) if out is not None else Path("results") / study.name
    out_dir.mkdir(parents=True, exist_ok=True)
    existing = sorted(out_dir.glob("ledger-p*.sqlite"))
    if existing and not resume:
        from .store import read_ledger

        if any(read_ledger(p).n_trials for p in existing):
            raise StudyError(f"{out_dir}: already holds the trials of a run; pass --resume "
                             "to continue it or choose another --out")
    ex = dict(study.execution)
    workers = workers or ex["workers"]
    backend = backend or ex["backend"]
    scheduler = scheduler or ex["scheduler"]
    t0 = time.perf_counter()
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        previous = None
    try:
        for point in study.points:
            model = study.build_model(point)
            parts = [p for p in runs_per_point(study) if p not in ("nominal", "spectra")]
            for part in parts:
                path = ledger_path(out_dir, point.index, part)
                led = _ledger(study, path, point, part, model)
                if retry_failed and (n := led.forget_failed()):
                    say(f"point {point.index + 1}: {n} failed trial(s) of {part} to retry")
                try:
                    say(f"point {point.index + 1}/{len(study.points)} ({point.label()}): {part}")
                    common = dict(workers=workers, backend=backend, scheduler=scheduler,
                                  chunk_size=ex["chunk_size"], ledger=led, resume=True,
                                  progress=progress)
                    if part == "sequential":
                        _run_sequential(study, model, run_trials, common)
                    else:
                        X, _ = _design(study, model, part)
                        run_trials(model, X, **common)
                finally:
                    led.close()
            if study.is_catenary:
                main = ledger_path(out_dir, point.index, parts[0])
                from .store import read_ledger

                meta = read_ledger(main).metadata
                side = out_dir / f"spectra-p{point.index:03d}.json"
                if "nominal_outputs" not in meta or not side.exists():
                    say(f"point {point.index + 1}: nominal run and spectra")
                    data = read_ledger(main)
                    X = data.X[data.status == "ok"]
                    try:
                        extra = _spectra(study, point, model, X,
                                         study.report["spectra_trials"], workers=workers,
                                         backend=backend, scheduler=scheduler)
                    except ValueError:
                        raise
                    except Exception as exc:
                        raise RunFailed(f"point {point.index + 1} ({point.label()}): the "
                                        f"nominal run failed: {type(exc).__name__}: "
                                        f"{exc}") from exc
                    _set_meta(main, "nominal_outputs", extra["nominal"])
                    side.write_text(json.dumps(_jsonable(extra["spectra"]), allow_nan=False))
        wall = time.perf_counter() - t0
        _set_meta(ledger_path(out_dir, 0, next(iter(runs_per_point(study)))),
                  "run", {"wall_s": wall, "workers": workers, "backend": backend})
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summary = summarize(out_dir)
    write_outputs(out_dir, summary)
    failed_points = [p for p in summary["points"] if p["n_ok"] == 0]
    run = StudyRun(out=out_dir, summary=summary, wall_s=wall, n_trials=summary["n_trials"],
                   n_failed=summary["n_failed"])
    if failed_points:
        raise RunFailed(f"{len(failed_points)} sweep point(s) have no successful trial; "
                        f"see {out_dir / 'summary.json'}")
    return run


def _run_sequential(study: Study, model: Any, run_trials: Callable[..., Any],
                    common: dict[str, Any]) -> Any:
    from .uq.sequential import sequential_mc

    a = study.analysis
    col = list(model.output_names).index(a.target)

    def evaluate(start: int, n: int) -> np.ndarray:
        X = _sequential_design(study, model, start + n)
        res = run_trials(model, X, **common)
        return res.Y[start:start + n, col]

    return sequential_mc(evaluate, d=a.d, rel_error=a.rel_error, alpha=a.alpha, sided=a.sided,
                         n_pilot=a.pilot, min_batch=a.batch, n_max=a.max_trials)


# --- reading back and summarising -----------------------------------------------------------

@dataclass
class RunData:
    """The ledgers of a results folder, by point and part, with the resolved study."""

    out: Path
    study: dict[str, Any]
    points: list[dict[str, Any]]
    ledgers: dict[tuple[int, str], Any]
    metadata: dict[str, Any]
    spectra: dict[int, dict[str, Any]]


def read_run(out: str | os.PathLike[str]) -> RunData:
    """Read every ledger of a results folder (no study file needed)."""
    from .store import read_ledger

    out_dir = Path(out)
    paths = sorted(out_dir.glob("ledger-p*.sqlite"))
    if not paths:
        raise StudyError(f"{out_dir}: no ledger (ledger-p*.sqlite) in this folder")
    ledgers: dict[tuple[int, str], Any] = {}
    study: dict[str, Any] | None = None
    points: dict[int, dict[str, Any]] = {}
    first_meta: dict[str, Any] = {}
    for p in paths:
        m = re.fullmatch(r"ledger-p(\d{3})-(.+)\.sqlite", p.name)
        if not m:
            continue
        data = read_ledger(p)
        definition = json.loads(data.metadata["definition"])
        study = study or definition["study"]
        if not first_meta:
            first_meta = data.metadata
        idx, part = int(m.group(1)), m.group(2)
        ledgers[(idx, part)] = data
        entry = points.setdefault(idx, {"index": idx, "values": definition["values"]})
        if "nominal_outputs" in data.metadata:
            entry["nominal"] = json.loads(data.metadata["nominal_outputs"])
    spectra = {}
    for idx in points:
        side = out_dir / f"spectra-p{idx:03d}.json"
        if side.exists():
            spectra[idx] = json.loads(side.read_text())
    assert study is not None
    return RunData(out=out_dir, study=study, points=[points[i] for i in sorted(points)],
                   ledgers=ledgers, metadata=first_meta, spectra=spectra)


def _output_stats(y: np.ndarray, coverage: Sequence[float], kind: str) -> dict[str, Any]:
    from .uq.coverage import coverage_interval
    from .uq.montecarlo import describe

    s = describe(y)
    out: dict[str, Any] = {"mean": s.mean, "std": s.std, "skewness": s.skewness,
                           "kurtosis": s.kurtosis, "min": s.minimum, "max": s.maximum,
                           "n": s.n, "coverage": {}, "lambda_percent": {}}
    for level in coverage:
        key = f"{level:g}"
        if s.n:
            ci = coverage_interval(y, level, kind=kind)
            out["coverage"][key] = [ci.low, ci.high]
            out["lambda_percent"][key] = ci.lambda_pct
        else:
            out["coverage"][key] = [math.nan, math.nan]
            out["lambda_percent"][key] = math.nan
    return out


def summarize(out: str | os.PathLike[str]) -> dict[str, Any]:
    """The summary of a results folder, from its ledgers (and spectra files) alone.

    The shape is documented in ``docs/studies.md``; NaN values become ``None`` so the result
    dumps to strict JSON.
    """
    from .uq.bootstrap import bootstrap
    from .uq.montecarlo import _msets_from_sets, m_sets, running_statistics
    from .uq.sampling import spawn
    from .uq.sizing import trials_for_mean, variance_error_for_trials, variance_trials_table

    run = read_run(out)
    st = run.study
    seed = st["study"]["seed"]
    a = st["analysis"]
    names = st["outputs"]["names"]
    coverage = st["outputs"]["coverage"]
    kind = st["outputs"]["kind"]
    points = []
    n_trials = n_failed = 0
    reasons: dict[str, int] = {}
    wall_trials = 0.0
    for entry in run.points:
        idx = entry["index"]
        parts = {part: data for (i, part), data in run.ledgers.items() if i == idx}
        point: dict[str, Any] = {"index": idx, **entry["values"]}
        point["label"] = _label(entry["values"])
        if "nominal" in entry:
            point["nominal"] = {k: entry["nominal"].get(k) for k in names}
            point["nominal_all"] = entry["nominal"]
        main_part = next(p for p in parts if p != "msets")
        data = parts[main_part]
        onames = list(data.output_names)
        for d in parts.values():
            n_trials += d.n_trials
            bad = d.status != "ok"
            n_failed += int(bad.sum())
            wall_trials += float(np.nansum(d.wall_s))
            for i in d.indices[bad]:
                reason = d.errors.get(int(i), "failed").split(":", 1)[0]
                reasons[reason] = reasons.get(reason, 0) + 1
        ok = data.status == "ok"
        point["n_trials"] = data.n_trials
        point["n_ok"] = int(ok.sum())
        Y = data.Y
        if main_part.startswith("sobol-"):

            # moments from the A and B rows of every base sample (distributed as the inputs)
            k_factors = _n_factors_from(run, data, main_part)
            step = 2 * k_factors + 2 if a["second_order"] else k_factors + 2
            rows = np.zeros(data.n_trials, bool)
            rows[0::step] = True
            rows[step - 1::step] = True
            sample = Y[rows]
        else:
            sample = Y
        point["outputs"] = {}
        for name in names:
            y = sample[:, onames.index(name)]
            point["outputs"][name] = _output_stats(y, coverage, kind)
        # first trials against all (Table 5)
        first = int(st["report"]["first_trials"])
        if not main_part.startswith("sobol-") and data.n_trials >= first:
            for name in names:
                y = Y[:, onames.index(name)]
                yf = y[:first]
                o = point["outputs"][name]
                mf = float(np.nanmean(yf)) if np.isfinite(yf).any() else math.nan
                o["first"] = {"n": first, "mean": mf,
                              "rel_error_percent": (abs(mf - o["mean"]) / abs(o["mean"]) * 100
                                                    if o["mean"] else math.nan),
                              "mu_over_sigma": o["mean"] / o["std"] if o["std"] else math.nan}
        # convergence (Figs. 9-10 style)
        if not main_part.startswith("sobol-"):
            conv = {}
            for name in names:
                y = Y[:, onames.index(name)]
                if np.isfinite(y).sum() >= 3:
                    r = running_statistics(y)
                    conv[name] = {"n": r.n, "mean": r.mean, "mean_low": r.mean_low,
                                  "mean_high": r.mean_high, "std": r.std, "std_low": r.std_low,
                                  "std_high": r.std_high}
            point["convergence"] = conv
        # Sobol'
        for part, d in parts.items():
            if not part.startswith("sobol-"):
                continue
            res = _sobol_from_ledger(run, d, part, seed)
            if res is None:
                point.setdefault("sobol_failed", []).append(part)
                continue
            for name in names:
                j = res.output_names.index(name)
                block = {
                    "first": dict(zip(res.factors, res.S1[j].tolist(), strict=True)),
                    "first_conf": dict(zip(res.factors, res.S1_conf[j].tolist(), strict=True)),
                    "total": dict(zip(res.factors, res.ST[j].tolist(), strict=True)),
                    "total_conf": dict(zip(res.factors, res.ST_conf[j].tolist(), strict=True)),
                }
                o = point["outputs"][name]
                grouping = part[len("sobol-"):]
                o.setdefault("sobol_by", {})[grouping] = block
                merged = o.setdefault("sobol", {"first": {}, "first_conf": {}, "total": {},
                                                "total_conf": {}})
                for key in merged:
                    merged[key].update(block[key])
                o["sobol"]["n_base"] = res.n_base
                o["sobol"]["n_evaluations"] = res.n_evaluations
        # PCE
        if "pce" in parts:
            point["pce"] = _pce_summary(run, parts["pce"], names)
        # sequential
        if "sequential" in parts:
            t = a["target"]
            y = Y[:, onames.index(t)]
            point["sequential"] = _sequential_summary(a, y)
        # sizing
        sizing: dict[str, Any] = {}
        if a.get("sizing"):
            s = a["sizing"]
            y = Y[:, onames.index(s["output"])]
            o = _output_stats(y, [0.95], kind)
            table = {"output": s["output"], "kurtosis": o["kurtosis"], "std": o["std"],
                     "alphas": s["alphas"], "rel_errors": s["rel_errors"], "sided": s["sided"]}
            if o["kurtosis"] is not None and np.isfinite(o["kurtosis"]):
                t = variance_trials_table(o["kurtosis"], alphas=s["alphas"],
                                          rel_errors=s["rel_errors"], sided=s["sided"])
                table["n_trials"] = t.n_trials.tolist()
                table["rel_error_at_n"] = {
                    f"{al:g}": variance_error_for_trials(o["kurtosis"], int(np.isfinite(y).sum()),
                                                         al, sided=s["sided"])
                    for al in s["alphas"]}
            if s["d"] and o["std"] is not None and np.isfinite(o["std"]):
                table["mean_trials"] = [
                    {"d": dd, "alpha": al, "n_trials": trials_for_mean(o["std"], dd, al,
                                                                       sided=s["sided"])}
                    for dd in s["d"] for al in s["alphas"]]
            sizing["variance"] = table
        if a.get("bootstrap"):
            b = a["bootstrap"]
            y = Y[:, onames.index(b["output"])]
            sizes = b["sizes"] or sorted({max(2, data.n_trials // 4), max(2, data.n_trials // 2),
                                          data.n_trials})
            rows = []
            for n in sizes:
                if n > data.n_trials:
                    continue
                r = bootstrap(y[:n], n_resamples=b["resamples"], confidence=b["level"],
                              method=b["method"], rng=spawn(seed, f"bootstrap/{n}"),
                              keep_distribution=True)
                rows.append({"n": n, "variance": r.estimate, "low": r.low, "high": r.high,
                             "e_max": r.e_max, "confidence": r.confidence,
                             "distribution": np.quantile(r.distribution,
                                                         np.linspace(0, 1, 201)).tolist()})
            sizing["bootstrap"] = {"output": b["output"], "method": b["method"],
                                   "resamples": b["resamples"], "rows": rows}
        if a.get("msets"):
            ms = a["msets"]
            if ms["source"] == "fresh" and "msets" in parts:
                d = parts["msets"]
                y = d.Y[:, list(d.output_names).index(ms["output"])]
                sets, start = [], 0
                for s_ in ms["trials"]:
                    row = []
                    for _ in range(ms["sets"]):
                        row.append(y[start:start + s_])
                        start += s_
                    sets.append(row)
                res = _msets_from_sets(np.asarray(ms["trials"]), sets)
            else:
                y = Y[:, onames.index(ms["output"])]
                res = m_sets(y, n_sets=ms["sets"], n_per_set=ms["trials"],
                             rng=spawn(seed, "msets"))
            sizing["msets"] = {"output": ms["output"], "sets": ms["sets"],
                               "trials": ms["trials"], "source": ms["source"],
                               "means": res.means.tolist(), "stds": res.stds.tolist(),
                               "spread_mean": res.spread_mean.tolist(),
                               "spread_std": res.spread_std.tolist()}
        if sizing:
            point["sizing"] = sizing
        if idx in run.spectra:
            point["spectra_file"] = f"spectra-p{idx:03d}.json"
        points.append(point)
    run_meta = json.loads(run.metadata.get("run", "null") or "null") or {}
    summary = {
        "study": st["study"]["name"],
        "seed": seed,
        "n_trials": n_trials,
        "n_failed": n_failed,
        "wall_s": run_meta.get("wall_s", wall_trials),
        "points": points,
        "failures": reasons,
        "model": st["model"].get("kind", "catenary"),
        "analysis": a["method"],
        "definition": st,
        "versions": run.metadata.get("versions", {}),
        "created_utc": run.metadata.get("created_utc"),
        "execution": run_meta,
    }
    return _jsonable(summary)


def _label(values: Mapping[str, Any]) -> str:
    return Point(index=0, speed_kmh=values.get("speed_kmh"), uplift_n=values.get("uplift_n"),
                 changes={k: v for k, v in values.items()
                          if k not in ("speed_kmh", "uplift_n")}).label()


def _n_factors_from(run: RunData, data: Any, part: str) -> int:
    grouping = part[len("sobol-"):]
    st = run.study
    if grouping == "inputs":
        return len(data.input_names)
    if grouping == "table":
        return len(st["analysis"]["group_table"])
    return len(dict.fromkeys(_groups_of(data.input_names, grouping)))


def _groups_of(names: Sequence[str], by: str) -> list[str]:
    """The group of each catenary input name (as ``ErrorSpace.group_names``)."""
    out = []
    for name in names:
        kind = name.split("[", 1)[0]
        span = re.search(r"\[span=(\d+)\]", name)
        support = re.search(r"\[support=(\d+)\]", name)
        dropper = re.search(r"\[dropper=(\d+)\]", name)
        if by == "type":
            out.append(kind)
        elif by == "dropper":
            out.append(f"dropper={dropper.group(1)}" if dropper else "support")
        else:
            out.append(f"span={span.group(1) if span else support.group(1)}")  # type: ignore[union-attr]
    return out


def _sobol_from_ledger(run: RunData, data: Any, part: str, seed: int) -> Any:
    from .uq.sampling import spawn
    from .uq.sobol import SobolPlan, sobol_analyze

    a = run.study["analysis"]
    grouping = part[len("sobol-"):]
    names = tuple(data.input_names)
    if grouping == "inputs":
        groups = None
    elif grouping == "table":
        owner = {m: g for g, ms in a["group_table"].items() for m in ms}
        groups = tuple(owner[n] for n in names)
    else:
        groups = tuple(_groups_of(names, grouping))
    factors = tuple(dict.fromkeys(groups)) if groups is not None else names
    plan = SobolPlan(input_names=names, n_base=int(a["samples"]),
                     calc_second_order=bool(a["second_order"]), groups=groups, factors=factors)
    n_rows = plan.n_base * plan.step
    if data.n_trials != n_rows or not (data.status == "ok").all():
        return None
    return sobol_analyze(plan, data.Y, conf_level=a["conf_level"], n_resamples=a["resamples"],
                         rng=spawn(seed, f"sobol/analyze/{grouping}"),
                         output_names=data.output_names)


def _pce_summary(run: RunData, data: Any, names: Sequence[str]) -> dict[str, Any]:
    from .uq.pce import fit_pce

    st = run.study
    study = _study_from_definition(st)
    dist = study.build_model(study.points[0]).distribution if study is not None else None
    if dist is None:
        return {"error": "the model could not be rebuilt"}
    cols = [list(data.output_names).index(n) for n in names]
    try:
        res = fit_pce(dist, data.X, data.Y[:, cols], order=int(st["analysis"]["order"]),
                      cross_truncation=float(st["analysis"]["cross_truncation"]),
                      input_names=data.input_names, output_names=names)
    except ValueError as exc:
        return {"error": str(exc)}
    out = {}
    for j, n in enumerate(names):
        out[n] = {"loo_error": float(res.error[j]), "mean": float(res.mean[j]),
                  "std": float(math.sqrt(max(res.variance[j], 0.0))),
                  "first": dict(zip(res.input_names, res.S1[j].tolist(), strict=True)),
                  "total": dict(zip(res.input_names, res.ST[j].tolist(), strict=True))}
    return {"order": res.order, "n_terms": res.n_terms, "n_train": res.n_train,
            "outputs": out}


def _study_from_definition(definition: Mapping[str, Any]) -> Study | None:
    """An analytic study rebuilt from its resolved definition (for PCE distributions)."""
    kind = definition["model"].get("kind")
    if kind not in ANALYTIC_KINDS:
        return None
    params = {k: v for k, v in definition["model"].items() if k not in ("kind", "sleep_s")}
    model = ModelConfig(kind=kind, params=params)
    return Study(path="", name=definition["study"]["name"], seed=definition["study"]["seed"],
                 description="", model=model, uplift_rule="none", speeds=(), uplifts=(),
                 sweep={}, errors=ErrorsConfig(),
                 analysis=AnalysisConfig(method="pce"), outputs=("y",), coverage=(0.95,),
                 coverage_kind="symmetric", report={}, execution={})


def _sequential_summary(a: Mapping[str, Any], y: np.ndarray) -> dict[str, Any]:
    from .uq.montecarlo import _moments, finite
    from .uq.sizing import trials_for_mean, trials_for_variance

    f, _ = finite(y)
    _mean, s, _, kurt = _moments(f)
    required = 2
    if a["d"] is not None and np.isfinite(s):
        required = max(required, trials_for_mean(s, a["d"], a["alpha"], sided=a["sided"]))
    if a["rel_error"] is not None and np.isfinite(kurt):
        required = max(required, trials_for_variance(kurt, a["rel_error"], a["alpha"],
                                                     sided=a["sided"]))
    return {"target": a["target"], "n_trials": int(y.size), "n_finite": int(f.size),
            "n_required": int(required), "converged": bool(f.size >= required),
            "d": a["d"], "rel_error": a["rel_error"], "alpha": a["alpha"]}


def write_outputs(out: str | os.PathLike[str], summary: Mapping[str, Any] | None = None,
                  *, figures: bool = True) -> dict[str, Path]:
    """Write ``summary.json``, ``trials.csv``, the figures and ``report.html`` into ``out``."""
    out_dir = Path(out)
    summary = summary if summary is not None else summarize(out_dir)
    paths = {"summary": out_dir / "summary.json", "trials": out_dir / "trials.csv"}
    paths["summary"].write_text(json.dumps(summary, indent=1, allow_nan=False))
    _write_csv(out_dir, paths["trials"])
    from .report import build_report

    paths["report"] = build_report(out_dir, summary, figures=figures)
    return paths


def _write_csv(out_dir: Path, path: Path) -> None:
    import csv

    run = read_run(out_dir)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        header_done = False
        for (idx, part), d in sorted(run.ledgers.items()):
            if not header_done:
                w.writerow(["point", "part", "trial", "status", *d.output_names, "wall_s",
                            *d.input_names, "error"])
                header_done = True
            for j, i in enumerate(d.indices):
                w.writerow([idx, part, int(i), d.status[j],
                            *("" if not np.isfinite(v) else repr(float(v)) for v in d.Y[j]),
                            repr(float(d.wall_s[j])),
                            *(repr(float(v)) for v in d.X[j]), d.errors.get(int(i), "")])
