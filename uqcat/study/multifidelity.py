"""``[analysis.multifidelity]``: a study's low-fidelity models and their estimates.

The low-fidelity models of a Monte Carlo study, the pilot and allocation of their trials,
and the multifidelity estimates of the summary; the parser also reads the one low-fidelity
model of a Sobol' study (:func:`sobol_partner`).

A low-fidelity model is a name plus a ``kind`` and its settings; :data:`LOW_FIDELITY_KINDS`
maps each kind to the function that builds it from the study's high-fidelity model, so a
new engine is one more entry there. Every model runs on the first rows of the study's one
design (part ``mflo-<name>``, its own ledger), so its first ``trials`` rows are paired with
the exact trials. The estimators are :mod:`uqcat.uq.multifidelity`'s.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ESTIMATORS = ("mfmc", "acvmf")
#: a batched model's ``precision``: the types of the engine's state arrays and of its sums
#: (``uqcat.model.batched_engine.BatchedEngine``'s ``state_dtype``, ``sum_dtype``)
PRECISIONS = {"float64": ("float64", "float64"), "float32": ("float32", "float64"),
              "float32-sums": ("float32", "float32")}
#: default threshold of the probability estimated per output (``P(y > t)``), catenary
DEFAULT_EXCEEDANCE = {"t_cl_percent": 0.0}
PART_PREFIX = "mflo-"


# --- low-fidelity model kinds ----------------------------------------------------------------
def _build_coarse(study: Any, point: Any, settings: Mapping[str, Any]) -> Any:
    """The study's catenary model with a coarser mesh and/or a longer time step."""
    from ..catenary.spec import vary

    high = study.build_model(point)
    cat = high.catenary
    if settings.get("element_length_m") is not None:
        cat = vary(cat, element_length=settings["element_length_m"])
    return dataclasses.replace(high, catenary=cat, dt=settings.get("dt_s") or high.dt)


def _build_analytic(study: Any, point: Any, settings: Mapping[str, Any]) -> Any:
    """The study's analytic model with other parameters (and its own ``sleep_s``)."""
    from ..uq.analytic import SlowModel, make_analytic

    params = {k: (tuple(v) if isinstance(v, list) else v)
              for k, v in {**study.model.params, **settings.get("params", {})}.items()}
    model = make_analytic(study.model.kind, **params)
    sleep = settings.get("sleep_s", 0.0)
    return SlowModel(model, seconds_per_trial=sleep, mode="sleep") if sleep > 0 else model


def _build_batched(study: Any, point: Any, settings: Mapping[str, Any]) -> Any:
    """The study's catenary model on the batched low-fidelity engine.

    :mod:`uqcat.model.batched_engine`: the same installed catenaries, every trial's exact
    static state and contact problem, one factorised nominal operator for a batch of trials.
    With ``element_length_m`` and/or ``dt_s``, on that mesh and step (the coarse model's
    settings, :func:`_build_coarse`); with ``precision = "float32"``, its state arrays in
    single precision, with ``"float32-sums"`` its catenary sweeps' sums too; with
    ``spacing = "nominal"``, every dropper at its nominal place (the engine cannot move
    them; the study's exact trials carry the spacing errors).
    """
    state, sums = PRECISIONS[settings.get("precision", "float64")]
    return dataclasses.replace(_build_coarse(study, point, settings), solver="batched",
                               state_dtype=state, sum_dtype=sums,
                               spacing=settings.get("spacing", "moved"))


#: kind -> (builder, whether it applies to catenary studies)
LOW_FIDELITY_KINDS: dict[str, tuple[Callable[[Any, Any, Mapping[str, Any]], Any], bool]] = {
    "coarse": (_build_coarse, True),
    "batched": (_build_batched, True),
    "analytic": (_build_analytic, False),
}
#: kinds that keep the nominal mesh, so cannot move droppers (dropper spacing errors)
NOMINAL_MESH_KINDS = ("batched",)


def part_name(name: str) -> str:
    """The part (and ledger) name of the low-fidelity model ``name``, ``mflo-<name>``."""
    return f"{PART_PREFIX}{name}"


def model_names(cfg: Mapping[str, Any]) -> list[str]:
    """The low-fidelity models of ``cfg`` in their canonical (sorted) order.

    The order is sorted because the ledgers' definitions store mappings with sorted keys.

    Parameters
    ----------
    cfg : mapping
        ``[analysis.multifidelity]`` as :func:`parse` returns it (or as a ledger stores it).

    Returns
    -------
    list of str
    """
    return sorted(cfg["models"])


def build_low(study: Any, point: Any, name: str) -> Any:
    """The low-fidelity model ``name`` of ``[analysis.multifidelity]`` at a sweep point.

    Parameters
    ----------
    study : Study
        The study; the low-fidelity model is derived from its model (at ``point``).
    point : Point
        The sweep point.
    name : str
        A key of ``models`` in ``[analysis.multifidelity]``.

    Returns
    -------
    object
        A picklable black-box model on the same inputs as the study's model.

    Raises
    ------
    ValueError
        If the study has no low-fidelity model ``name``.
    """
    cfg = study.analysis.multifidelity
    if cfg is None or name not in cfg["models"]:
        raise ValueError(f"the study has no low-fidelity model {name!r}")
    spec = cfg["models"][name]
    return LOW_FIDELITY_KINDS[spec["kind"]][0](study, point, spec)


# --- parsing ---------------------------------------------------------------------------------
def parse(sec: Any, *, method: str, kind: str, trials: int, rule: str,
          nested_rules: Sequence[str], outputs: Sequence[str], model_params: Mapping[str, Any],
          samples: int | Mapping[str, int] = 0, groups: Sequence[str] = ("inputs",),
          second_order: bool = False) -> dict[str, Any]:
    """``[analysis.multifidelity]`` of a study file (``sec`` the ``[analysis]`` section).

    The flat form of one coarse model (``trials``, ``element_length_m``, ``dt_s`` in the table
    itself; ``samples`` instead of ``trials`` in a Sobol' study) is read as ``models.coarse``.
    A Sobol' study (``method = "sobol"``, ``samples`` its exact base samples) takes exactly
    one model, with its own base samples ``samples >= analysis.samples``.

    Parameters
    ----------
    sec : Section
        The ``[analysis]`` section of the study file; its ``multifidelity`` table is read.
    method : str
        ``analysis.method``: ``"monte_carlo"`` or ``"sobol"`` (any other is an error).
    kind : str
        The study's model kind, ``"catenary"`` or an analytic kind.
    trials : int
        ``analysis.trials``, the exact trials ``N`` of a Monte Carlo study: the default
        pilot and the least number of trials of a low-fidelity model.
    rule : str
        The design rule of a Monte Carlo study; it must be one of ``nested_rules``.
    nested_rules : sequence of str
        The rules whose first ``N`` rows are the ``N``-trial design.
    outputs : sequence of str
        The study's output names (for ``allocate_for`` and ``exceedance``).
    model_params : mapping
        The parameters of an analytic ``[model]``; a low-fidelity analytic model's own
        parameters are laid over them.
    samples : int or dict of str to int
        ``analysis.samples`` of a Sobol' study, the exact base samples (of every grouping, or
        by grouping).
    groups : sequence of str
        ``analysis.groups`` of a Sobol' study.
    second_order : bool
        ``analysis.second_order`` of a Sobol' study (it must be false).

    Returns
    -------
    dict
        Monte Carlo: ``estimator``, ``pilot``, ``allocate_for``, ``max_ratio``,
        ``resamples``, ``exceedance`` (output -> threshold ``t`` of ``P(y > t)``, in the
        output's unit) and ``models`` (name -> settings with ``kind`` and ``trials``, None
        for trials to allocate; a coarse model's ``element_length_m`` in m and ``dt_s`` in
        s, None to keep the exact model's). Sobol': ``estimator = "qian2018"`` and ``models``
        of one model with its ``samples``.

    Raises
    ------
    ModelFileError
        Through ``sec.error``: the message names the file, the key and the value.
    """
    if method == "sobol":
        return _parse_sobol(sec, kind=kind, samples=samples, groups=groups,
                            second_order=second_order, model_params=model_params)
    if method != "monte_carlo":
        raise sec.error("multifidelity", f"applies to monte_carlo and sobol analyses only "
                                         f"(method is {method!r})")
    if rule not in nested_rules:
        raise sec.error("multifidelity", "needs a design whose first N rows are the N-trial "
                                         f"design: rule = one of {', '.join(nested_rules)} "
                                         f"(rule is {rule!r})")
    t = sec.table("multifidelity")
    catenary = kind == "catenary"
    flat = _flat_form(sec, t, kind, "trials")
    models: dict[str, dict[str, Any]] = {}
    if flat:
        models["coarse"] = _parse_coarse(t, trials, flat=True)
    else:
        mt = t.table("models")
        if not mt.data:
            raise t.error("models", "give at least one low-fidelity model, e.g. "
                                    "[analysis.multifidelity.models.coarse]")
        for name in list(mt.data):
            m, mk = _model_table(mt, name, kind)
            cost_ratio = _cost_ratio(m)
            if mk == "coarse":
                models[name] = _parse_coarse(m, trials, flat=False)
            elif mk == "batched":
                models[name] = {"kind": "batched", "trials": _trials(m, trials),
                                **_batched_settings(m)}
                m.used.add("kind")
                m.finish()
            else:
                models[name] = _parse_analytic(m, trials, kind, model_params,
                                               skip=("cost_ratio",))
            if cost_ratio is not None:
                models[name]["cost_ratio"] = cost_ratio
            mt.used.add(name)
        mt.finish()
    estimator = t.string("estimator", "mfmc", choices=ESTIMATORS)
    pilot = t.integer("pilot", trials, minimum=4)
    if pilot > trials:
        raise t.error("pilot", f"must not exceed analysis.trials ({trials}), got {pilot}")
    default_for = ["nu"] if "nu" in outputs else [outputs[0]]
    allocate_for = _names(t, "allocate_for", default_for, outputs)
    max_ratio = t.number("max_ratio", 100.0, check=lambda v: "must be at least 1"
                         if v < 1 else None)
    resamples = t.integer("resamples", 1000, minimum=50)
    exc_default = {k: v for k, v in DEFAULT_EXCEEDANCE.items() if catenary and k in outputs}
    et = t.table("exceedance", {})
    exceedance = dict(exc_default) if "exceedance" not in t.data else {}
    for name in list(et.data):
        if name not in outputs:
            raise et.error(name, f"expected an output of the study ({', '.join(outputs)})")
        exceedance[name] = et.number(name)
    et.finish()
    t.finish()  # a misspelt key first: it explains a missing one
    if flat:
        _check_coarse(t, models["coarse"])
    return {"estimator": estimator, "pilot": pilot, "allocate_for": allocate_for,
            "max_ratio": max_ratio, "resamples": resamples, "exceedance": exceedance,
            "models": models}


def _model_table(mt: Any, name: Any, kind: str) -> tuple[Any, str]:
    """The table ``[analysis.multifidelity.models.<name>]`` and its checked kind."""
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise mt.error(name, "model names are letters, digits, '_' and '-'")
    m = mt.table(name)
    catenary = kind == "catenary"
    mk = m.string("kind", "coarse" if catenary else "analytic",
                  choices=tuple(LOW_FIDELITY_KINDS))
    if LOW_FIDELITY_KINDS[mk][1] != catenary:
        raise m.error("kind", f"{mk!r} does not apply to a {kind!r} model")
    return m, mk


def _flat_form(sec: Any, t: Any, kind: str, size: str) -> bool:
    """Whether ``[analysis.multifidelity]`` is the flat form of one coarse catenary model.

    ``size`` is its sample-size key (``trials`` in Monte Carlo, ``samples`` in Sobol'); the
    flat form is refused for an analytic model and beside ``models``.
    """
    keys = (size, "element_length_m", "dt_s")
    if not any(k in t.data for k in keys):
        return False
    if kind != "catenary":
        raise sec.error("multifidelity", f"the flat {'/'.join(keys)} describe a coarse "
                                         f"catenary; a {kind!r} model takes "
                                         "[analysis.multifidelity.models.<name>] tables")
    if "models" in t.data:
        raise t.error("models", f"give either models or the flat {'/'.join(keys)} of one "
                                "coarse model, not both")
    return True


def _parse_sobol(sec: Any, *, kind: str, samples: int | Mapping[str, int], groups: Sequence[str],
                 second_order: bool, model_params: Mapping[str, Any]) -> dict[str, Any]:
    """``[analysis.multifidelity]`` of a Sobol' study: its one low-fidelity model."""
    if second_order:
        raise sec.error("multifidelity", "the multifidelity Sobol' estimator gives first-order "
                                         "and total indices only: second_order = false")
    t = sec.table("multifidelity")
    flat = _flat_form(sec, t, kind, "samples")
    if flat:  # one coarse catenary (_flat_form refused it for an analytic model)
        name, m, mk = "coarse", t, "coarse"
    else:
        mt = t.table("models")
        if len(mt.data) != 1:
            raise t.error("models", "a Sobol' study takes exactly one low-fidelity model "
                                    f"(got {len(mt.data)}: {', '.join(map(str, mt.data))})")
        name = next(iter(mt.data))
        m, mk = _model_table(mt, name, kind)
        mt.used.add(name)
    from .sobol_samples import parse_sobol_samples

    n_lo = parse_sobol_samples(m, groups, minimum=samples)
    if mk == "coarse":
        spec: dict[str, Any] = {"kind": "coarse", **_mesh_settings(m, always=True)}
    elif mk == "batched":
        spec = {"kind": "batched", **_batched_settings(m)}
    else:
        m.used.add("samples")
        spec = _parse_analytic(m, 0, kind, model_params, skip=("samples",), finish=False)
    m.finish()  # a misspelt key first: it explains a missing one
    if not flat:
        mt.finish()
    t.finish()
    if mk == "coarse":
        _check_coarse(m, spec)
    spec.pop("trials", None)
    return {"estimator": "qian2018", "models": {name: {**spec, "samples": n_lo}}}


def sobol_partner(cfg: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """The one low-fidelity model of a multifidelity Sobol' study: its name and settings.

    Parameters
    ----------
    cfg : mapping
        ``[analysis.multifidelity]`` of a Sobol' study, as :func:`parse` returns it.

    Returns
    -------
    name : str
    settings : dict
        A copy, with ``kind`` and the base ``samples`` of the low-fidelity model.
    """
    ((name, spec),) = cfg["models"].items()
    return name, dict(spec)


def _names(t: Any, key: str, default: list[str], outputs: Sequence[str]) -> list[str]:
    v = t._get(key, default)
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or any(x not in outputs for x in v):
        raise t.error(key, f"expected a list of the study's outputs ({', '.join(outputs)}), "
                           f"got {v!r}")
    return list(v)


def _cost_ratio(t: Any) -> float | None:
    """``cost_ratio`` of a model table: its cost against an exact trial for the allocation."""
    if "cost_ratio" not in t.data:
        return None
    return t.number("cost_ratio", positive=True)


def _trials(t: Any, trials: int) -> int | None:
    if "trials" not in t.data:
        t.used.add("trials")
        return None
    return t.integer("trials", minimum=trials)


def _parse_coarse(t: Any, trials: int, *, flat: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"kind": "coarse"}
    if not flat:
        t.used.add("kind")
    n = _trials(t, trials)
    if flat and n is None:
        raise t.error("trials", "missing (the coarse trials in all, M)")
    out["trials"] = n
    out.update(_mesh_settings(t, always=True))
    if not flat:
        t.finish()
        _check_coarse(t, out)
    return out


def _mesh_settings(t: Any, *, always: bool = False) -> dict[str, float | None]:
    """``element_length_m`` [m] and ``dt_s`` [s] of a model table, each positive.

    A coarse model stores both (None where not given); the batched engine only those given,
    so that the definition of a study without them is what it was before they existed.
    """
    out: dict[str, float | None] = {}
    for key in ("element_length_m", "dt_s"):
        if key in t.data:
            out[key] = t.number(key, positive=True)
        elif always:
            out[key] = None
        t.used.add(key)
    return out


def _batched_settings(t: Any) -> dict[str, Any]:
    """A batched model table's mesh and step (:func:`_mesh_settings`), ``precision``, ``spacing``.

    ``precision`` is the type of the engine's state arrays and sums, ``"float64"`` (the
    default), ``"float32"`` (the state; ``uqcat.model.batched_engine.BatchedEngine``'s
    ``state_dtype``) or ``"float32-sums"`` (the catenary sweeps' sums too, ``sum_dtype``);
    ``spacing`` where the droppers hang, ``"moved"`` (the default; the engine refuses dropper
    spacing errors) or ``"nominal"`` (the spacing errors left out,
    ``uqcat.model.installed_catenary.InstalledCatenaryModel``'s ``spacing``). Each is stored
    only when given.
    """
    out: dict[str, Any] = _mesh_settings(t)
    from ..model.installed_catenary import SPACINGS

    for key, choices in (("precision", tuple(PRECISIONS)), ("spacing", SPACINGS)):
        if key in t.data:
            out[key] = t.string(key, choices=choices)
        t.used.add(key)
    return out


def _check_coarse(t: Any, spec: Mapping[str, Any]) -> None:
    if spec["element_length_m"] is None and spec["dt_s"] is None:
        raise t.error("element_length_m", "give the coarse model's element_length_m "
                                          "and/or dt_s")


def _parse_analytic(t: Any, trials: int, kind: str, model_params: Mapping[str, Any],
                    skip: Sequence[str] = (), finish: bool = True) -> dict[str, Any]:
    from ..uq.analytic import make_analytic

    out: dict[str, Any] = {"kind": "analytic"}
    if "trials" not in skip and "samples" not in skip:
        out["trials"] = _trials(t, trials)
    out["sleep_s"] = t.number("sleep_s", 0.0, non_negative=True)
    params: dict[str, Any] = {}
    for key in list(t.data):
        if key in ("kind", "trials", "sleep_s", *skip):
            continue
        v = t._get(key)
        ok = (isinstance(v, int | float) and not isinstance(v, bool)) or (
            isinstance(v, list) and all(isinstance(x, int | float) for x in v))
        if not ok:
            raise t.error(key, f"expected a number or a list of numbers, got {v!r}")
        params[key] = v
    try:
        make_analytic(kind, **{k: (tuple(v) if isinstance(v, list) else v)
                               for k, v in {**model_params, **params}.items()})
    except (TypeError, ValueError) as exc:
        raise t.error(next(iter(params), "kind"), f"not a {kind!r} model: {exc}") from None
    out["params"] = params
    if finish:
        t.finish()
    return out


def resolved(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The configuration as plain TOML-able values.

    ``None`` settings and empty tables of the models are left out; the rest is unchanged.

    Parameters
    ----------
    cfg : mapping
        ``[analysis.multifidelity]`` as :func:`parse` returns it.

    Returns
    -------
    dict
    """
    out = {k: v for k, v in cfg.items() if k != "models"}
    out["models"] = {name: {k: v for k, v in spec.items() if v is not None and v != {}}
                     for name, spec in cfg["models"].items()}
    return out


def runs(cfg: Mapping[str, Any], trials: int) -> dict[str, int]:
    """Runs of every low-fidelity part (an allocated model: its upper bound).

    Parameters
    ----------
    cfg : mapping
        ``[analysis.multifidelity]`` of a Monte Carlo study, as :func:`parse` returns it.
    trials : int
        The exact trials ``N``.

    Returns
    -------
    dict of str to int
        Part name (``mflo-<name>``) -> the model's fixed trials, or
        ``ceil(max_ratio * N)`` for a model whose trials are allocated.
    """
    return {part_name(name): int(spec["trials"]) if spec["trials"] is not None
            else math.ceil(cfg["max_ratio"] * trials) for name, spec in cfg["models"].items()}


# --- running ---------------------------------------------------------------------------------
def _design(study: Any, model: Any, n: int) -> np.ndarray:
    from ..uq.sampling import design, spawn

    return design(model.distribution, int(n), rule=study.analysis.rule,
                  rng=spawn(study.seed, "design"))


def _mean_cost(data: Any, rows: int | None = None) -> float:
    ok = data.status == "ok"
    if rows is not None:
        ok &= data.indices < rows
    w = data.wall_s[ok]
    return float(np.mean(w)) if w.size else math.nan


def paired(datas: Sequence[Any], name: str, rows: int) -> np.ndarray:
    """Outputs ``name`` of every model on the first ``rows`` rows, rows finite in all.

    Parameters
    ----------
    datas : sequence of LedgerData
        The ledgers of the models (high fidelity first), on one design.
    name : str
        An output name.
    rows : int
        Design rows to pair: the trial indices ``0 .. rows - 1``.

    Returns
    -------
    ndarray, shape (n_pairs, len(datas))
        One row per design row that every model ran with a finite output, in row order;
        column ``k`` is model ``k``'s output.
    """
    cols = []
    for d in datas:
        y = np.full(rows, np.nan)
        keep = d.indices < rows
        y[d.indices[keep]] = d.Y[keep, list(d.output_names).index(name)]
        cols.append(y)
    P = np.column_stack(cols)
    return P[np.isfinite(P).all(axis=1)]


def pilot_chunk_size(low: Any, pilot: int) -> int | None:
    """The chunk size of a low-fidelity model's pilot runs.

    A batched model computes a chunk of its batch size in one call, so a pilot that fits in
    one batch would run on one worker while the others wait (a minute or two for the
    batched engine on the study's mesh): it goes out in two chunks instead. The halves
    depend on the pilot alone, not on the workers, so the outputs do not either.

    Parameters
    ----------
    low : object
        The low-fidelity black-box model; a batched one has ``preferred_chunk_size``.
    pilot : int
        Trials of the pilot.

    Returns
    -------
    int or None
        Half the pilot (rounded up), or None (the study's chunks) when the model takes one
        row per call or the pilot fills more than one batch.
    """
    batch = getattr(low, "preferred_chunk_size", None)
    return -(-pilot // 2) if batch and 1 < pilot <= batch else None


def trials_of_models(alloc: Any, fixed: Mapping[str, int | None], pilot: int,
                     batches: Mapping[str, int | None], cap: int) -> dict[str, int]:
    """The trials each low-fidelity model runs, from an allocation.

    A model's fixed ``trials`` as given; an allocated one its trials of ``alloc``
    (:func:`uqcat.uq.multifidelity.allocate`, models in the order of ``fixed``) with its
    last batch filled (:func:`fill_batches`, ``batches`` by model, within ``cap``); one the
    allocation leaves out, the pilot alone. The run and ``uqcat check``'s prediction both
    count with this.
    """
    out = {}
    for k, (name, given) in enumerate(fixed.items()):
        if given is not None:
            out[name] = int(given)
        elif alloc.used[k]:
            out[name] = fill_batches(int(alloc.n[k + 1]), pilot, batches[name], cap)
        else:
            out[name] = pilot
    return out


def fill_batches(n: int, pilot: int, batch: int | None, cap: int) -> int:
    """A batched model's allocated trials rounded up to fill its last batch.

    The trials after the pilot go out in chunks of ``batch``, and a partial batch costs
    more a trial than a full one: in two runs of ``combined-multifidelity --trials 30``, the
    fine engine's 91 trials after the pilot in batches of 64 and 27 took 2.88 s each, 128 in
    two full batches 2.52 s (the batch of 27 about 1.5 times as much a trial), so the
    columns a last batch leaves empty are trials had for little. At most ``max(n, cap)``
    (the allocation's ``max_ratio``); ``n`` itself for a model that takes one row per call
    (``batch`` None or 1) or when ``n <= pilot``.
    """
    if not batch or batch <= 1 or n <= pilot:
        return n
    return min(pilot + -(-(n - pilot) // batch) * batch, max(n, cap))


def run_point(study: Any, point: Any, model: Any, out_dir: Path,
              run: Callable[..., None], say: Callable[[str], None]) -> None:
    """The exact and low-fidelity trials of one sweep point of a Monte Carlo study.

    First the pilot of paired runs, then the allocation (stored in the exact ledger's
    ``mf_allocation``, so a resumed run keeps it), then the rest of every design. The pilot
    is skipped when every model's trials are fixed or an allocation is stored. All designs
    are the first rows of the study's one design, so the pilot rows are not run again.

    Parameters
    ----------
    study : Study
        The study, with ``[analysis.multifidelity]``.
    point : Point
        The sweep point.
    model : object
        The exact (high-fidelity) black-box model at ``point``.
    out_dir : Path
        The study's output folder (the ledgers of the point are in it).
    run : callable
        ``run(part, model, X, chunk_size=None)`` runs the trials of ``X``, shape (n,
        n_inputs), into the part's ledger, resuming what it holds, in chunks of
        ``chunk_size`` trials (the study's own by default).
    say : callable
        ``say(message)`` reports progress.

    Raises
    ------
    RunFailed
        If no output of ``allocate_for`` has 4 pilot rows run successfully by every model,
        or a low-fidelity model's cost ratio to the exact model is not positive and finite.
    """
    from ..uq.ledger import read_ledger
    from ..uq.multifidelity import allocate
    from .folder import ledger_path, set_meta

    cfg = study.analysis.multifidelity
    n0 = int(study.analysis.trials)
    names = model_names(cfg)
    lows = {name: build_low(study, point, name) for name in names}
    main = ledger_path(out_dir, point.index, "mc")
    fixed = {name: cfg["models"][name]["trials"] for name in names}
    stored = read_ledger(main).metadata.get("mf_allocation") if main.exists() else None
    if stored is not None:
        n_lo = json.loads(stored)["n"][1:]
        sizes = dict(zip(names, n_lo, strict=True))
    elif all(v is not None for v in fixed.values()):
        sizes = dict(fixed)
    else:
        pilot = int(cfg["pilot"])
        say(f"point {point.index + 1}: pilot of {pilot} paired runs of "
            f"{1 + len(names)} models")
        X = _design(study, model, pilot)
        run("mc", model, X)
        for name in names:
            run(part_name(name), lows[name], X,
                chunk_size=pilot_chunk_size(lows[name], pilot))
        datas = [read_ledger(main)] + [
            read_ledger(ledger_path(out_dir, point.index, part_name(n))) for n in names]
        c0 = _mean_cost(datas[0], pilot)
        measured = [_mean_cost(d, pilot) / c0 for d in datas[1:]]
        w = [cfg["models"][n].get("cost_ratio") or x for n, x in zip(names, measured,
                                                                      strict=True)]
        pilots = [P for P in (paired(datas, o, pilot) for o in cfg["allocate_for"])
                  if P.shape[0] >= 4]
        if not pilots or not all(np.isfinite(w)) or not all(x > 0 for x in w):
            from .folder import RunFailed

            raise RunFailed(f"point {point.index + 1}: the multifidelity pilot has fewer than "
                            "4 paired successful runs of every model")
        alloc = allocate(pilots, w, n_hi=n0, estimator=cfg["estimator"],
                         max_ratio=cfg["max_ratio"])
        sizes = trials_of_models(
            alloc, fixed, pilot,
            {n: getattr(lows[n], "preferred_chunk_size", None) for n in names},
            math.ceil(cfg["max_ratio"] * n0))
        set_meta(main, "mf_allocation", {
            "models": names, "n": [n0, *sizes.values()], "ratios": list(alloc.ratios),
            "used": list(alloc.used), "pilot_cost_ratios": measured, "cost_ratios": w,
            "variance_ratio": alloc.variance_ratio})
        say(f"point {point.index + 1}: allocation " + ", ".join(
            f"{n} {sizes[n]} (w = {x:.3g}"
            + (f" given, {m:.3g} in the pilot)" if cfg["models"][n].get("cost_ratio")
               else ")")
            for n, x, m in zip(names, w, measured, strict=True)))
    run("mc", model, _design(study, model, n0))
    for name in names:
        run(part_name(name), lows[name], _design(study, model, sizes[name]))


# --- summary ---------------------------------------------------------------------------------
def _nested(datas: Sequence[Any], name: str) -> list[np.ndarray]:
    """Every model's outputs ``name`` on its rows, the samples kept nested.

    A row that failed in any model is dropped from every model that ran it.
    """
    sizes = [int(d.indices.max()) + 1 if d.n_trials else 0 for d in datas]
    big = max(sizes)
    Y = np.full((len(datas), big), np.nan)
    for k, d in enumerate(datas):
        Y[k, d.indices] = d.Y[:, list(d.output_names).index(name)]
    ran = np.arange(big)[None, :] < np.array(sizes)[:, None]
    bad = (ran & ~np.isfinite(Y)).any(axis=0)
    return [Y[k, :sizes[k]][~bad[:sizes[k]]] for k in range(len(datas))]


def _pick(r: Any) -> dict[str, Any]:
    return {"estimate": r.estimate, "std_error": r.std_error, "interval": list(r.interval),
            "hi_only": r.hi_only, "hi_only_std_error": r.hi_only_std_error,
            "weights": list(r.weights), "equivalent_hi_trials": r.equivalent_hi_trials,
            "reference_std_error": r.reference_std_error, "method": r.method}


def summarize_point(hi: Any, lows: Mapping[str, Any], names: Sequence[str],
                    study: Mapping[str, Any], point_index: int, allocation: str | None
                    ) -> dict[str, dict[str, Any]]:
    """The ``multifidelity`` block of every output of one sweep point (docs/studies.md).

    Parameters
    ----------
    hi : LedgerData
        The exact trials (part ``mc``) of the point.
    lows : mapping of str to LedgerData
        The low-fidelity trials by model name.
    names : sequence of str
        The outputs to summarize.
    study : mapping
        The study definition as the ledger stores it (``analysis``, ``study``,
        ``outputs``).
    point_index : int
        The sweep point's index (it names the random stream of the bootstrap).
    allocation : str or None
        The JSON of the exact ledger's ``mf_allocation``, or None when it has none.

    Returns
    -------
    dict of str to dict
        Output name -> its block: the estimator, ``n_hi``, the cost in exact-trial
        equivalents, the models (trials, cost ratio, correlation ``rho``, used), the stored
        allocation if any, and the estimates of ``mean``, ``std``, ``probability`` (when an
        exceedance threshold is set) and ``coverage`` (the quantiles of every coverage level
        and the spread ``lambda_percent`` of Eq. 10, in per cent); ``error`` instead of
        (the rest of) the estimates when they cannot be made.
    """
    from ..uq.coverage import lambda_spread
    from ..uq.multifidelity import mf_estimate, mf_quantiles
    from ..uq.sampling import spawn

    cfg = study["analysis"]["multifidelity"]
    seed = study["study"]["seed"]
    coverage = study["outputs"]["coverage"]
    n_hi_run = hi.n_trials
    c0 = _mean_cost(hi)
    order = [n for n in model_names(cfg) if n in lows]
    cost_ratio = {name: _mean_cost(lows[name]) / c0 for name in order}
    cost_total = n_hi_run + sum(lows[n].n_trials * cost_ratio[n] for n in order
                                if np.isfinite(cost_ratio[n]))
    n_hi = int(hi.indices.max()) + 1 if hi.n_trials else 0
    used = [n for n in order if lows[n].n_trials and int(lows[n].indices.max()) + 1 > n_hi]
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        ys = _nested([hi] + [lows[n] for n in used], name)
        block: dict[str, Any] = {
            "estimator": cfg["estimator"], "n_hi": int(ys[0].size),
            "cost_exact_equivalents": cost_total,
            "models": [{"name": n, "n": int(lows[n].n_trials), "cost_ratio": cost_ratio[n],
                        "rho": None, "used": n in used} for n in order]}
        if allocation is not None:
            block["allocation"] = json.loads(allocation)
        if not used:
            block["error"] = "no low-fidelity model ran on more rows than the exact trials"
            out[name] = block
            continue
        try:
            for statistic in ("mean", "std"):
                r = mf_estimate(ys, statistic=statistic, estimator=cfg["estimator"])
                block[statistic] = _pick(r)
            for m, rho in zip(used, r.rho, strict=True):
                next(e for e in block["models"] if e["name"] == m)["rho"] = rho
            if name in cfg.get("exceedance", {}):
                t = cfg["exceedance"][name]
                r = mf_estimate(ys, statistic="probability", estimator=cfg["estimator"],
                                threshold=t)
                block["probability"] = {"threshold": t, **_pick(r)}
            probs = [q for level in coverage for q in ((1 - level) / 2, (1 + level) / 2)]
            res, rep = mf_quantiles(ys, probs, estimator=cfg["estimator"],
                                    n_resamples=int(cfg["resamples"]),
                                    rng=spawn(seed, f"multifidelity/{point_index}/{name}"))
            cov: dict[str, Any] = {}
            for i, level in enumerate(coverage):
                lo_r, hi_r = res[2 * i], res[2 * i + 1]
                lam = np.array([lambda_spread(a, b) for a, b in rep[:, 2 * i:2 * i + 2]])
                lam = lam[np.isfinite(lam)]
                cov[f"{level:g}"] = {
                    "low": _pick(lo_r), "high": _pick(hi_r),
                    "lambda_percent": {
                        "estimate": lambda_spread(lo_r.estimate, hi_r.estimate),
                        "std_error": float(lam.std(ddof=1)) if lam.size > 1 else math.nan,
                        "interval": (np.quantile(lam, [0.025, 0.975]).tolist()
                                     if lam.size else [math.nan, math.nan]),
                        "hi_only": lambda_spread(lo_r.hi_only, hi_r.hi_only)}}
            block["coverage"] = cov
        except ValueError as exc:  # too few pairs, say
            block["error"] = str(exc)
        out[name] = block
    return out
