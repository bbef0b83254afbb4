"""Reading a results folder back.

The statistics of every ledger, ``summary.json`` and ``trials.csv``.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .definition import (
    ANALYTIC_KINDS,
    AnalysisConfig,
    ErrorsConfig,
    ModelConfig,
    Point,
    Study,
    StudyError,
)
from .folder import jsonable
from .sobol_samples import sobol_samples


@dataclass(frozen=True, eq=False)
class Summary(Mapping[str, Any]):
    """The summary of a results folder: what ``summary.json`` holds, typed at the top.

    It reads as the mapping of its JSON form too (``summary["points"]``), and
    ``dict(summary)`` is that form, key for key and in the same order, so that
    ``json.dumps(dict(summary))`` writes ``summary.json`` as the schema of
    ``docs/studies.md`` describes it. Values are plain JSON types, NaN as ``None``.

    Attributes
    ----------
    study : str
        The study's name.
    seed : int
        The study seed.
    n_trials, n_failed : int
        Trials in all ledgers, and those that failed.
    wall_s : float
        Wall time of the run [s]: the sum of its legs (the first run and each resume), or of
        the trials' when the run did not record it.
    wall_legs_s : list of float
        Wall time of each leg [s].
    points : list of dict
        One summary per sweep point (``docs/studies.md``, "summary.json").
    failures : dict of str to int
        Failure reasons and their counts.
    model, analysis : str
        The model kind and the analysis method.
    definition : dict
        The resolved study.
    versions : dict of str to str
        Package versions recorded in the ledger.
    created_utc : str or None
        When the first ledger was created.
    execution : dict
        Workers, backend and wall time of the run.
    """

    study: str
    seed: int
    n_trials: int
    n_failed: int
    wall_s: float
    wall_legs_s: list[float]
    points: list[dict[str, Any]]
    failures: dict[str, int]
    model: str
    analysis: str
    definition: dict[str, Any]
    versions: dict[str, Any]
    created_utc: str | None
    execution: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self.__dataclass_fields__)

    def __len__(self) -> int:
        return len(self.__dataclass_fields__)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: a plain dict in the schema's key order."""
        return dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Summary:
        """A Summary from its JSON form (``summary.json`` read back)."""
        return cls(**data)


@dataclass
class RunData:
    """The ledgers of a results folder, by point and part, with the resolved study."""

    out: Path
    study: dict[str, Any]
    points: list[dict[str, Any]]
    ledgers: dict[tuple[int, str], Any]
    metadata: dict[str, Any]
    spectra: dict[int, dict[str, Any]]

    def main_part(self, index: int) -> str | None:
        """The part of point ``index`` whose trials are the study's sample.

        Not a low-fidelity model's, not the M-sets'; of a Sobol' study, its first grouping
        (``sobol-type`` though ``sobol-dropper`` comes first by name). None without one.
        """
        parts = [p for i, p in self.ledgers if i == index and p != "msets"
                 and not p.startswith(("mflo-", "sobollo-"))]
        a = self.study["analysis"]
        first = f"sobol-{a['groups'][0]}" if a.get("groups") else None
        if a["method"] == "sobol" and first in parts:
            return first
        return parts[0] if parts else None

    def sample(self, index: int) -> tuple[np.ndarray, tuple[str, ...]]:
        """Point ``index``'s sample of the outputs, ``(n_trials, n_outputs)``, and their names.

        The main part's trials (:meth:`main_part`); of a Sobol' point, the A and B rows of
        every base sample of every grouping (each grouping draws its own, distributed as the
        inputs), in the outputs of the first grouping's ledger.
        """
        part = self.main_part(index)
        if part is None:
            raise KeyError(f"point {index} has no ledger of its sample")
        data = self.ledgers[(index, part)]
        names = tuple(data.output_names)
        if not part.startswith("sobol-"):
            return data.Y, names
        blocks = []
        for (i, p), d in self.ledgers.items():
            if i != index or not p.startswith("sobol-"):
                continue
            step = _sobol_plan(self, d, p).step
            rows = np.zeros(d.n_trials, bool)
            rows[0::step] = True
            rows[step - 1::step] = True
            blocks.append(d.Y[rows][:, [list(d.output_names).index(n) for n in names]])
        return np.vstack(blocks), names


def read_run(out: str | os.PathLike[str]) -> RunData:
    """Read every ledger of a results folder (no study file needed)."""
    from ..uq.ledger import read_ledger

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
    # the legs of a run are kept in the ledger of the study's first part
    # (``execution._record_leg``), which need not come first by name (``sobol-type`` after
    # ``sobol-span``)
    leg = next((d.metadata["run"] for d in ledgers.values() if "run" in d.metadata), None)
    metadata = first_meta if leg is None else {**first_meta, "run": leg}
    return RunData(out=out_dir, study=study, points=[points[i] for i in sorted(points)],
                   ledgers=ledgers, metadata=metadata, spectra=spectra)


def _output_stats(y: np.ndarray, coverage: Sequence[float], kind: str) -> dict[str, Any]:
    from ..uq.coverage import coverage_interval
    from ..uq.montecarlo import describe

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


def summarize(out: str | os.PathLike[str]) -> Summary:
    """The summary of a results folder, from its ledgers (and spectra files) alone.

    The shape is documented in ``docs/studies.md``; NaN values become ``None`` so the result
    dumps to strict JSON.

    Parameters
    ----------
    out : path
        Results folder of :func:`run_study`.

    Returns
    -------
    Summary
        Typed at the top; ``dict(summary)`` is the JSON form of ``summary.json``.
    """
    from ..uq.bootstrap import bootstrap
    from ..uq.montecarlo import m_sets, msets_from_sets, running_statistics
    from ..uq.sampling import spawn
    from ..uq.sizing import trials_for_mean, variance_error_for_trials, variance_trials_table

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
        main_part = run.main_part(idx)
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
        point["n_trials"] = data.n_trials
        # the trials the study asks of this part; more than n_trials: the run is unfinished
        if a["method"] == "monte_carlo" and a.get("trials") is not None:
            point["n_planned"] = int(a["trials"])
        elif main_part.startswith("sobol-"):  # every grouping's design, those not begun too
            point["n_trials"], point["n_planned"] = _sobol_progress(run, parts, data)
        # a Sobol' point's runs and failures are those of every grouping's exact design
        failed_in = ([d for p, d in parts.items() if p.startswith("sobol-")]
                     if main_part.startswith("sobol-") else [data])
        point["n_ok"] = sum(int((d.status == "ok").sum()) for d in failed_in)
        why = [d.errors.get(int(i), "failed") for d in failed_in
               for i in d.indices[d.status != "ok"]]
        point["failures"] = dict(sorted(Counter(r.split(":", 1)[0] for r in why).items()))
        point["failure_examples"] = {k: next(r for r in why if r.split(":", 1)[0] == k)
                                     for k in point["failures"]}
        Y = data.Y
        sample = run.sample(idx)[0]  # a Sobol' point's: the A and B rows of every grouping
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
        low_model = None
        if a["method"] == "sobol" and a.get("multifidelity"):
            from .multifidelity import sobol_partner

            name_lo, spec_lo = sobol_partner(a["multifidelity"])
            low_model = {"name": name_lo, **spec_lo}
        for grouping in a.get("groups", []):  # in the study's order
            part = f"sobol-{grouping}"
            if part not in parts:
                continue
            d = parts[part]
            res, dropped = _sobol_from_ledger(run, d, parts.get(f"sobollo-{grouping}"), part,
                                              seed)
            if res is None:
                point.setdefault("sobol_failed", []).append(part)
                continue
            for name in names:
                block = _sobol_block(res, res.output_names.index(name), dropped, low_model)
                o = point["outputs"][name]
                o.setdefault("sobol_by", {})[grouping] = block
                merged = o.setdefault("sobol", {"first": {}, "first_conf": {}, "total": {},
                                                "total_conf": {}, "n_base": res.n_base,
                                                "n_evaluations": 0,
                                                "estimator": res.estimator})
                for key in ("first", "first_conf", "total", "total_conf"):
                    merged[key].update(block[key])
                merged["n_evaluations"] += res.n_evaluations  # every grouping's runs
        # multifidelity: the low-fidelity models as control variates
        lows = {p[len("mflo-"):]: d for p, d in parts.items() if p.startswith("mflo-")}
        if lows and a.get("multifidelity"):
            from .multifidelity import summarize_point

            mf = summarize_point(data, lows, names, st, idx,
                                 data.metadata.get("mf_allocation"))
            for name, block in mf.items():
                point["outputs"][name]["multifidelity"] = block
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
        ms = a.get("msets")
        fresh = bool(ms) and ms["source"] == "fresh" and "msets" in parts
        if ms:  # an unfinished run may not have the trials its sets need yet
            have = parts["msets"].n_trials if fresh else int(Y.shape[0])
            need = ms["sets"] * (sum(ms["trials"]) if fresh else max(ms["trials"]))
            if have < need:
                sizing["msets"] = {"output": ms["output"], "sets": ms["sets"],
                                   "trials": ms["trials"], "source": ms["source"],
                                   "unavailable": f"{ms['sets']} sets of up to "
                                   f"{max(ms['trials'])} trials need {need} trials, "
                                   f"{have} recorded"}
                ms = None
        if ms:
            if fresh:
                d = parts["msets"]
                y = d.Y[:, list(d.output_names).index(ms["output"])]
                sets, start = [], 0
                for s_ in ms["trials"]:
                    row = []
                    for _ in range(ms["sets"]):
                        row.append(y[start:start + s_])
                        start += s_
                    sets.append(row)
                res = msets_from_sets(np.asarray(ms["trials"]), sets)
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
        "wall_legs_s": run_meta.get("legs_s", []),
        "points": points,
        "failures": reasons,
        "model": st["model"].get("kind", "catenary"),
        "analysis": a["method"],
        "definition": st,
        "versions": run.metadata.get("versions", {}),
        "created_utc": run.metadata.get("created_utc"),
        "execution": run_meta,
    }
    return Summary.from_dict(jsonable(summary))


def _label(values: Mapping[str, Any]) -> str:
    return Point(index=0, speed_kmh=values.get("speed_kmh"), uplift_n=values.get("uplift_n"),
                 changes={k: v for k, v in values.items()
                          if k not in ("speed_kmh", "uplift_n")}).label()


def _sobol_block(res: Any, j: int, dropped: Mapping[str, int],
                 mf: Mapping[str, Any] | None) -> dict[str, Any]:
    """The indices of output ``j`` of a grouping, with the estimator that made them."""
    def by(values: np.ndarray) -> dict[str, float]:
        return dict(zip(res.factors, values[j].tolist(), strict=True))

    block: dict[str, Any] = {
        "estimator": res.estimator, "conf_level": res.conf_level,
        "constant": bool(res.constant[j]) if res.constant else False,
        "n_base": res.n_base, "n_evaluations": res.n_evaluations,
        "first": by(res.S1), "first_conf": by(res.S1_conf),
        "total": by(res.ST), "total_conf": by(res.ST_conf),
        "n_base_dropped": dict(dropped),
    }
    if res.n_base_lo:
        block.update({
            "n_base_lo": res.n_base_lo, "n_evaluations_lo": res.n_evaluations_lo,
            "rho": float(res.rho[j]),
            "low_fidelity": {k: v for k, v in (mf or {}).items() if v is not None},
            "first_hi": by(res.S1_hi), "first_hi_conf": by(res.S1_hi_conf),
            "total_hi": by(res.ST_hi), "total_hi_conf": by(res.ST_hi_conf)})
    return block


def _complete(data: Any, n_rows: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Outputs ``(n_base, step, n_outputs)`` in design order, and the complete base samples.

    A base sample is complete when every row of it finished with finite outputs.
    """
    Y = np.full((n_rows, len(data.output_names)), np.nan)
    ok = np.zeros(n_rows, bool)
    inside = data.indices < n_rows
    Y[data.indices[inside]] = data.Y[inside]
    ok[data.indices[inside]] = (data.status == "ok")[inside]
    ok &= np.isfinite(Y).all(axis=1)
    return Y.reshape(-1, step, Y.shape[1]), ok.reshape(-1, step).all(axis=1)


def _sobol_plan(run: RunData, data: Any, part: str) -> Any:
    """The :class:`~uqcat.uq.sobol.SobolPlan` a grouping's design was drawn with."""
    from ..uq.sobol import SobolPlan

    stored = data.metadata.get("sobol_plan")
    if stored is not None:  # the plan the design was drawn with
        return SobolPlan.from_dict(json.loads(stored))
    # a ledger written before the plan was stored: rebuilt from the names
    return _sobol_plan_of(run, tuple(data.input_names), part[len("sobol-"):])


def _sobol_plan_of(run: RunData, names: tuple[str, ...], grouping: str) -> Any:
    """The plan of ``grouping`` on the inputs ``names``, from the study's definition."""
    from ..model.error_space import group_labels
    from ..uq.sobol import SobolPlan

    a = run.study["analysis"]
    if grouping == "inputs":
        groups = None
    elif grouping == "table":
        owner = {m: g for g, ms in a["group_table"].items() for m in ms}
        groups = tuple(owner[n] for n in names)
    else:
        groups = tuple(group_labels(names, grouping))
    factors = tuple(dict.fromkeys(groups)) if groups is not None else names
    return SobolPlan(input_names=names, n_base=sobol_samples(a["samples"], grouping),
                     calc_second_order=bool(a["second_order"]), groups=groups,
                     factors=factors)


def _sobol_progress(run: RunData, parts: Mapping[str, Any], data: Any) -> tuple[int, int]:
    """Trials recorded and planned over every grouping of a Sobol' point (the exact model's).

    A grouping not begun yet (no ledger) counts with its plan from the study's definition on
    the inputs of ``data``, a ledger of the point.
    """
    recorded = planned = 0
    for grouping in run.study["analysis"].get("groups", []):
        part = f"sobol-{grouping}"
        d = parts.get(part)
        plan = (_sobol_plan(run, d, part) if d is not None
                else _sobol_plan_of(run, tuple(data.input_names), grouping))
        recorded += d.n_trials if d is not None else 0
        planned += plan.n_base * plan.step
    return recorded, planned


def _sobol_from_ledger(run: RunData, data: Any, low: Any, part: str, seed: int
                       ) -> tuple[Any, dict[str, int]]:
    """The indices of one grouping, and the base samples left out.

    SALib's estimator, or the multifidelity one when the low-fidelity model's ledger
    (``sobollo-<grouping>``) is there. A base sample with a failed row
    (in either model) is left out whole and counted; None when fewer than 2 remain (3 pairs
    for the multifidelity weights).
    """
    from ..uq.sampling import spawn
    from ..uq.sobol import sobol_analyze, sobol_analyze_mf

    a = run.study["analysis"]
    grouping = part[len("sobol-"):]
    plan = _sobol_plan(run, data, part)
    rng = spawn(seed, f"sobol/analyze/{grouping}")
    kw = dict(conf_level=a["conf_level"], n_resamples=a["resamples"], rng=rng,
              output_names=data.output_names)
    Yh, ok_h = _complete(data, plan.n_base * plan.step, plan.step)
    if low is None:
        if ok_h.sum() < 2:
            return None, {}
        res = sobol_analyze(plan, Yh[ok_h].reshape(-1, Yh.shape[2]), **kw)
        return res, {"hi": int((~ok_h).sum())}
    from .multifidelity import sobol_partner

    n_lo = sobol_samples(sobol_partner(a["multifidelity"])[1]["samples"], grouping)
    Yl, ok_l = _complete(low, n_lo * plan.step, plan.step)
    pairs = ok_h & ok_l[:plan.n_base]
    if pairs.sum() < 3:
        return None, {}
    extra = ok_l[plan.n_base:]
    m = Yh.shape[2]
    y_lo = np.concatenate([Yl[:plan.n_base][pairs], Yl[plan.n_base:][extra]])
    res = sobol_analyze_mf(plan, Yh[pairs].reshape(-1, m), y_lo.reshape(-1, m), **kw)
    return res, {"hi": int((~pairs).sum()), "lo": int((~ok_l).sum())}


def _pce_summary(run: RunData, data: Any, names: Sequence[str]) -> dict[str, Any]:
    from ..uq.pce import fit_pce

    st = run.study
    study = _study_from_definition(st)
    if study is not None:
        dist = study.build_model(study.points[0]).distribution
    else:
        dist = catenary_distribution(st, data.input_names)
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


def catenary_distribution(definition: Mapping[str, Any], input_names: Sequence[str]) -> Any:
    """The joint law of a catenary study's inputs.

    From its definition and the input names (``dropper_length[span=1][dropper=2]``,
    ``steady_arm_height[support=3]``, ...): every input is independent with the law its error
    type has in ``[errors]``.
    """
    import chaospy

    from .definition import chaospy_distribution

    errors = definition["errors"]
    marginals = []
    for name in input_names:
        kind = name.split("[", 1)[0]
        if kind in ("messenger_support_height", "steady_arm_height"):
            kind = "support_height"
        marginals.append(chaospy_distribution(errors[kind]))
    return chaospy.J(*marginals)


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
    from ..uq.montecarlo import finite, moments
    from ..uq.sizing import trials_for_mean, trials_for_variance

    f, _ = finite(y)
    _mean, s, _, kurt = moments(f)
    required = 2
    if a["d"] is not None and np.isfinite(s):
        required = max(required, trials_for_mean(s, a["d"], a["alpha"], sided=a["sided"]))
    if a["rel_error"] is not None and np.isfinite(kurt):
        required = max(required, trials_for_variance(kurt, a["rel_error"], a["alpha"],
                                                     sided=a["sided"]))
    return {"target": a["target"], "n_trials": int(y.size), "n_finite": int(f.size),
            "n_required": int(required), "converged": bool(f.size >= required),
            "d": a["d"], "rel_error": a["rel_error"], "alpha": a["alpha"]}


def compare_runs(folders: Sequence[str | os.PathLike[str]], *, output: str = "nu",
                 level: str = "0.95") -> list[dict[str, Any]]:
    """One output across the sweep points of several results folders.

    The paper's Table 4 and Figs. 15-16, whose scenarios are separate studies.

    Each folder's ``summary.json`` is read (rebuilt from its ledgers when missing).

    Returns
    -------
    list of dict
        One row per folder and point: ``folder``, ``study``, ``point`` (its label), ``n_ok``,
        ``nominal`` (None for analytic models), ``mean``, ``std``, ``coverage`` (``[low,
        high]`` at ``level``, or None) and ``lambda_percent`` (Eq. 10).

    Raises
    ------
    StudyError
        A folder that holds no run, or a run without ``output`` or the coverage ``level``.
    """
    rows = []
    for folder in folders:
        path = Path(folder)
        if not path.is_dir() or not any(path.glob("ledger-p*.sqlite")):
            raise StudyError(f"{path}: not a results folder (no ledger-p*.sqlite)")
        file = path / "summary.json"
        summary = json.loads(file.read_text()) if file.exists() else summarize(path)
        for point in summary["points"]:
            outs = point.get("outputs", {})
            if output not in outs:
                raise StudyError(f"{path}: no output {output!r} (it has "
                                 f"{', '.join(outs) or 'none'})")
            o = outs[output]
            if level not in o["coverage"]:
                raise StudyError(f"{path}: no {level} coverage interval of {output!r} (levels "
                                 f"{', '.join(o['coverage'])})")
            lam = o["lambda_percent"]
            rows.append({
                "folder": str(path), "study": summary["study"], "point": point["label"],
                "n_ok": point["n_ok"], "nominal": (point.get("nominal") or {}).get(output),
                "mean": o["mean"], "std": o["std"], "coverage": o["coverage"][level],
                "lambda_percent": lam.get(level) if isinstance(lam, dict) else lam,
            })
    return rows


def write_outputs(out: str | os.PathLike[str], summary: Mapping[str, Any] | None = None,
                  *, figures: bool = True, source: str | os.PathLike[str] | None = None
                  ) -> dict[str, Path]:
    """Write ``summary.json``, ``trials.csv``, the figures and ``report.html`` into ``out``.

    From the ledgers in ``source`` (default ``out``), of which ``summary`` is the summary
    (made from them when not given).
    """
    from ..report import build_report

    out_dir = Path(out)
    src = Path(source) if source is not None else out_dir
    summary = summary if summary is not None else summarize(src)
    run = read_run(src)
    paths = {"summary": out_dir / "summary.json", "trials": out_dir / "trials.csv"}
    paths["summary"].write_text(json.dumps(dict(summary), indent=1, allow_nan=False))
    _write_csv(run, paths["trials"])
    paths["report"] = build_report(out_dir, summary, run, figures=figures)
    return paths


def _write_csv(run: RunData, path: Path) -> None:
    import csv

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
