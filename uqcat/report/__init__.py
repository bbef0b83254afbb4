"""The study report: one self-contained HTML page and its PNG figures.

:func:`build_report` takes a study's summary (made by :func:`uqcat.study.summarize`) and its
run's data (the ledgers and spectra, :func:`uqcat.study.read_run`) and writes
``figures/*.png`` and ``report.html``, whose figures are embedded as base64 PNG so the page
reads offline. Sections follow the paper ("Stochastic Monte Carlo simulations of the
pantograph–catenary dynamic interaction to allow for uncertainties introduced during
catenary installation"): provenance; PDFs of the outputs with the nominal value (Figs.
11-14); coverage intervals across points (Figs. 15-16); the statistics table (Table 4); the
first trials against all (Table 5); trial sizing from the study's own data (Eq. 8 table,
bootstrap, M-sets; Tables 1-2, Figs. 9-10) and convergence; pre-sag sweeps (Figs. 17-19);
Sobol' indices (``report/sobol.py``: bars per grouping, the indices by span along the track,
a sentence per output). The report renders what it is given and knows nothing of how a study runs:
the study layer calls it, not the other way round.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["build_report", "unfinished"]

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{font-size:1.3em;border-bottom:1px solid #ccc;margin-top:2em}
h3{font-size:1.1em}table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f3f3f3}
td.l,th.l{text-align:left}figure{display:inline-block;margin:0.5em;vertical-align:top}
figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:0.85em;color:#555}
.note{color:#555;font-size:0.9em}
"""


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def _count(v: float | None) -> str:
    """A count of trials (an estimate, so a float) rounded, thousands separated: 12,056."""
    return "—" if v is None or not math.isfinite(v) else f"{round(v):,}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, left: int = 1) -> str:
    out = ["<table><tr>"]
    out += [f'<th class="{"l" if i < left else ""}">{html.escape(h)}</th>'
            for i, h in enumerate(header)]
    out.append("</tr>")
    for row in rows:
        out.append("<tr>" + "".join(
            f'<td class="{"l" if i < left else ""}">{c if isinstance(c, _Raw) else _fmt(c)}'
            "</td>" for i, c in enumerate(row)) + "</tr>")
    out.append("</table>")
    return "".join(out)


class _Raw(str):
    """HTML that is inserted as is."""


class _Figures:
    """Saves figures as PNG files and returns their embedded HTML."""

    def __init__(self, folder: Path, enabled: bool) -> None:
        self.folder = folder
        self.enabled = enabled
        self.files: list[Path] = []
        if enabled:
            folder.mkdir(parents=True, exist_ok=True)
            for old in folder.glob("*.png"):
                old.unlink()

    def add(self, fig: Any, name: str, caption: str) -> str:
        from .figures import close

        if not self.enabled:
            close(fig)
            return ""
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        close(fig)
        data = buf.getvalue()
        path = self.folder / f"{name}.png"
        path.write_bytes(data)
        self.files.append(path)
        b64 = base64.b64encode(data).decode("ascii")
        return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{b64}">'
                f"<figcaption>{html.escape(caption)} ({html.escape(path.name)})</figcaption>"
                "</figure>")


def _target(names: Sequence[str]) -> str:
    return "nu" if "nu" in names else names[0]


def unfinished(summary: Mapping[str, Any]) -> str | None:
    """What a summary of an unfinished run lacks, or None for a finished one.

    A run's points record fewer trials than the study asks for (``n_planned``: a Monte Carlo
    run's exact trials, a Sobol' run's designs of every grouping) until every leg has run
    (``uqcat run ... --resume`` continues it); its statistics are those of the trials
    recorded.
    """
    short = [p for p in summary["points"]
             if p.get("n_planned") is not None and p["n_trials"] < p["n_planned"]]
    if not short:
        return None
    return ", ".join(f"{p['n_trials']:,} of {p['n_planned']:,} trials at {p['label']}"
                     for p in short)


def build_report(out: str | Path, summary: Mapping[str, Any], run: Any, *,
                 figures: bool = True) -> Path:
    """Write ``figures/*.png`` and ``report.html`` into a results folder.

    Parameters
    ----------
    out : path
        Results folder of :func:`uqcat.study.run_study`.
    summary : mapping
        Its summary (:func:`uqcat.study.summarize`).
    run : uqcat.study.RunData
        Its ledgers and spectra, read once (:func:`uqcat.study.read_run`).
    figures : bool
        Draw the figures (the tables are always written).

    Returns
    -------
    Path
        The report file.
    """
    from . import figures as F

    out_dir = Path(out)
    st = summary["definition"]
    names = list(st["outputs"]["names"])
    levels = [f"{c:g}" for c in st["outputs"]["coverage"]]
    level = "0.95" if "0.95" in levels else levels[0]
    target = _target(names)
    points = summary["points"]
    many = len(points) > 3
    figs = _Figures(out_dir / "figures", figures and bool(st["report"].get("figures", True)))
    bins = int(st["report"].get("bins", 40))
    body: list[str] = []

    # provenance ------------------------------------------------------------------------
    body.append(f"<h1>Study {html.escape(summary['study'])}</h1>")
    if st["study"].get("description"):
        body.append(f"<p>{html.escape(st['study']['description'])}</p>")
    if short := unfinished(summary):
        body.append(f"<p><strong>The run is unfinished</strong> ({html.escape(short)}): "
                    "every figure below is of the trials recorded so far; <code>uqcat run "
                    "... --resume</code> continues it.</p>")
    prov = [("seed", summary["seed"]), ("model", summary["model"]),
            ("analysis", summary["analysis"]), ("sweep points", len(points)),
            ("trials", summary["n_trials"]), ("failed trials", summary["n_failed"]),
            ("wall time [s]", summary["wall_s"]), ("ledger created (UTC)",
                                                   summary.get("created_utc"))]
    ex = summary.get("execution") or {}
    if ex:
        prov.append(("workers / backend", f"{ex.get('workers')} / {ex.get('backend')}"))
    m = st["model"]
    if m.get("kind", "catenary") == "catenary":
        prov += [("catenary file", m.get("catenary")), ("pantograph file", m.get("pantograph")),
                 ("solver", m.get("solver")), ("time step [s]", m.get("dt_s")),
                 ("element length [m]", m.get("element_length_m") or "as in the model file"),
                 ("spans", m.get("n_spans") or "as in the model file")]
        for key, sha in (st.get("files_sha256") or {}).items():
            prov.append((f"{key} SHA-256", sha[:16] + "…"))
        prov.append(("errors", json.dumps({k: v for k, v in st.get("errors", {}).items()})))
    for pkg, ver in (summary.get("versions") or {}).items():
        prov.append((f"version of {pkg}", ver))
    body.append("<h2>Study and provenance</h2>")
    body.append(_table(["item", "value"], prov, left=2))
    if summary.get("failures"):
        body.append("<p>Failures by reason: " + ", ".join(
            f"{html.escape(k)}: {v}" for k, v in summary["failures"].items()) + "</p>")

    # statistics table (Table 4) and across points (Figs. 15-16) ------------------------
    body.append("<h2>Statistics of the outputs (Table 4)</h2>")
    rows = []
    for p in points:
        for n in names:
            o = p["outputs"][n]
            nom = (p.get("nominal") or {}).get(n)
            ci = o["coverage"][level]
            rows.append([p["label"], F.label(n), nom, o["mean"], o["std"], o["skewness"],
                         o["kurtosis"], _Raw(f"[{_fmt(ci[0])}, {_fmt(ci[1])}]"),
                         o["lambda_percent"][level], o["n"]])
    body.append(_table(["point", "output", "nominal", "mean", "std", "skewness",
                        "kurtosis", f"{float(level) * 100:g} % coverage", "Λ [%]", "N"],
                       rows, left=2))
    has_mf = any("multifidelity" in p["outputs"][n] for p in points for n in names)
    mf_note = (" These are the exact trials' alone; the estimates of the exact model from "
               "every model's trials are under Multifidelity estimates below."
               if has_mf else "")
    body.append('<p class="note">Coverage intervals are probabilistically '
                f"{html.escape(st['outputs']['kind'])}; Λ = (c_max − c_min)/c_min · 100 "
                f"(Eq. 10).{mf_note}</p>")
    labels = [p["label"] for p in points]
    body.append(figs.add(F.coverage_figure(
        labels, [p["outputs"][target]["coverage"][level] for p in points],
        [p["outputs"][target]["mean"] for p in points],
        [(p.get("nominal") or {}).get(target) for p in points], name=target, level=level),
        f"coverage-{target}", f"Coverage intervals of {target} across points "
        "(Figs. 15-16)"))

    # first trials against all (Table 5) -------------------------------------------------
    if any("first" in p["outputs"][names[0]] for p in points):
        body.append(f"<h2>The first {st['report']['first_trials']} trials against all "
                    "(Table 5)</h2>")
        rows = []
        for p in points:
            for n in names:
                o = p["outputs"][n]
                if "first" not in o:
                    continue
                rows.append([p["label"], F.label(n), o["first"]["mean"], o["mean"],
                             o["first"]["rel_error_percent"], o["first"]["mu_over_sigma"],
                             o["n"]])
        body.append(_table(["point", "output", f"mean, first {st['report']['first_trials']}",
                            "mean, all", "relative error [%]", "μ/σ", "N"], rows, left=2))

    # multifidelity estimates -------------------------------------------------------------
    if has_mf:
        mf_cfg = st["analysis"].get("multifidelity") or {}
        kinds = {"batched": "batched engine", "coarse": "coarse catenary"}
        described = "; ".join(
            f"{html.escape(name)}: " + ", ".join(
                [html.escape(kinds.get(spec.get("kind", ""), str(spec.get("kind", "model"))))]
                + [f"{k} = {v:g}" if isinstance(v, int | float) else f"{k} = {v}"
                   for k, v in spec.items() if k not in ("kind", "params") and v is not None]
                + [f"{k} = {v}" for k, v in (spec.get("params") or {}).items()])
            for name, spec in (mf_cfg.get("models") or {}).items())
        body.append("<h2>Multifidelity estimates</h2><p>Low-fidelity models "
                    f"({described}) on the same inputs as control variates "
                    f"(<code>uqcat.uq.multifidelity</code>, estimator "
                    f"{html.escape(str(mf_cfg.get('estimator')))}): estimate ± standard "
                    "error, against the exact trials alone, the number of exact trials the "
                    "estimate is worth, the run's cost in exact trials and their ratio (what "
                    "an exact trial of cost buys). The worth is n_0 times the squared ratio of "
                    "the error n_0 exact trials alone would have (from the multifidelity "
                    "estimates of the output's variance and fourth moment) to the "
                    "estimate's standard error; it is itself an estimate: at 30 exact "
                    "trials of scenario (d), the worth of the standard deviation of nu, "
                    "4.20 in truth, was reported between 3.23 and 4.96 in half of 2,000 "
                    "drawn runs (docs/uq.md).</p>")
        rows = []
        for p in points:
            for n in names:
                b = p["outputs"][n].get("multifidelity")
                if b is None or "error" in b:
                    continue
                models = ", ".join(f"{m['name']} {m['n']} (ρ {_fmt(m['rho'], 3)}, "
                                   f"w {_fmt(m['cost_ratio'], 2)})" for m in b["models"])
                for stat in ("mean", "std"):
                    r = b[stat]
                    rows.append([p["label"], F.label(n), stat, models,
                                 f"{_fmt(r['hi_only'])} ± {_fmt(r['hi_only_std_error'], 2)}",
                                 f"{_fmt(r['estimate'])} ± {_fmt(r['std_error'], 2)}",
                                 b["n_hi"], _count(r["equivalent_hi_trials"]),
                                 _count(b["cost_exact_equivalents"]),
                                 None if r["equivalent_hi_trials"] is None else
                                 r["equivalent_hi_trials"] / b["cost_exact_equivalents"]])
        body.append(_table(["point", "output", "statistic", "low-fidelity models",
                            "exact trials alone", "multifidelity", "exact",
                            "worth exact trials", "cost in exact trials", "worth per cost"],
                           rows, left=4))

    # PDFs (Figs. 11-14) -----------------------------------------------------------------
    body.append("<h2>Probability density functions (Figs. 11-14)</h2>")
    for p in points:
        # the summary's sample (a Sobol' point's: the A and B rows of every grouping)
        sample, onames = run.sample(p["index"])
        body.append(f"<h3>{html.escape(p['label'])}</h3>")
        for n in ([target] if many else names):
            y = sample[:, list(onames).index(n)]
            nom = (p.get("nominal") or {}).get(n)
            fin = y[np.isfinite(y)]
            if fin.size and np.ptp(fin) == 0:  # t_cl = 0 in every trial, say: no histogram
                body.append(f"<p>{html.escape(F.label(n))} is {_fmt(float(fin[0]))} in every "
                            f"one of the {fin.size} trials.</p>")
                continue
            body.append(figs.add(F.pdf_figure(y, n, nominal=nom,
                                              coverage=p["outputs"][n]["coverage"][level],
                                              bins=bins, title=f"{F.label(n)}: {p['label']}"),
                                 f"pdf-p{p['index']:03d}-{n}",
                                 f"PDF of {n}, {p['label']}"))

    # sizing and convergence (Tables 1-2, Figs. 9-10) ------------------------------------
    conv_points = [p for p in points if p.get("convergence")]
    if conv_points or any(p.get("sizing") for p in points):
        body.append("<h2>Trial sizing from the study's own data</h2>")
    for p in points if not many else points[:1]:
        body.append(_sizing_html(p, target, summary, figs, F))
    for p in conv_points if not many else conv_points[:1]:
        conv = p["convergence"].get(target)
        if conv:
            body.append(figs.add(F.convergence_figure(conv, target),
                                 f"convergence-p{p['index']:03d}-{target}",
                                 f"Convergence of the mean and std of {target}, "
                                 f"{p['label']}"))

    # pre-sag sweeps (Figs. 17-19) -------------------------------------------------------
    if "presag_m" in (st.get("sweep") or {}):
        body.append(_presag_html(points, run, figs, F))
    elif run.spectra:
        body.append("<h2>Spectrum of the filtered contact force (Fig. 18)</h2>")
        chosen = [(p["label"], run.spectra[p["index"]]) for p in points
                  if p["index"] in run.spectra][:4]
        body.append(figs.add(F.spectrum_figure(chosen), "spectrum",
                             "Spectra of the 20 Hz filtered contact force"))

    # Sobol' -----------------------------------------------------------------------------
    if any(p["outputs"][n].get("sobol_by") for p in points for n in names):
        from .sobol import section

        body.append(section(points, names, run.spectra, figs, _table))
    if any(p.get("pce") for p in points):
        body.append("<h2>Polynomial chaos surrogate</h2>")
        for p in points:
            pce = p.get("pce") or {}
            if "outputs" not in pce:
                body.append(f"<p>{html.escape(str(pce.get('error', '')))}</p>")
                continue
            for n, o in pce["outputs"].items():
                rows = [[f, o["first"][f], o["total"][f]] for f in o["first"]]
                body.append(f"<h3>{html.escape(F.label(n))}: order {pce['order']}, "
                            f"{pce['n_terms']} terms, LOO error {_fmt(o['loo_error'])}</h3>")
                body.append(_table(["input", "first", "total"], rows))

    page = ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>uqcat report: {html.escape(summary['study'])}</title>"
            f"<style>{_CSS}</style></head><body>" + "\n".join(b for b in body if b)
            + "</body></html>")
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path


def _main_part(part: str) -> bool:
    """The ledger whose trials are the study's sample (not the cheap model's, not M-sets)."""
    return part != "msets" and not part.startswith(("mflo-", "sobollo-"))


def _sizing_html(p: Mapping[str, Any], target: str, summary: Mapping[str, Any], figs: _Figures,
                 F: Any) -> str:
    from uqcat.uq.sizing import variance_trials_table

    out = [f"<h3>{html.escape(p['label'])}</h3>"]
    sizing = p.get("sizing") or {}
    var = sizing.get("variance")
    if var is None:
        o = p["outputs"][target]
        gamma = o.get("kurtosis")
        if gamma is not None and math.isfinite(gamma) and gamma >= 1:
            t = variance_trials_table(gamma)
            var = {"output": target, "kurtosis": gamma, "alphas": t.alphas.tolist(),
                   "rel_errors": t.rel_errors.tolist(), "n_trials": t.n_trials.tolist()}
    if var and var.get("n_trials"):
        out.append(f"<p>Eq. 8 with the kurtosis γ = {_fmt(var['kurtosis'])} of "
                   f"{html.escape(var['output'])} estimated from this study (Table 1):</p>")
        header = ["α \\ e", *[f"{e:g}" for e in var["rel_errors"]]]
        rows = [[f"{a:g}", *row] for a, row in zip(var["alphas"], var["n_trials"], strict=True)]
        out.append(_table(header, rows))
        if var.get("rel_error_at_n"):
            out.append("<p>Relative error of the variance reached with this study's trials "
                       "(Eq. 8 inverted): " + ", ".join(
                           f"α = {a}: e = {_fmt(e)}" for a, e in var["rel_error_at_n"].items())
                       + "</p>")
        if var.get("mean_trials"):
            out.append(_table(["d", "α", "N (Eq. 6)"],
                              [[r["d"], r["alpha"], r["n_trials"]] for r in var["mean_trials"]]))
    boot = sizing.get("bootstrap")
    if boot and boot["rows"]:
        out.append(f"<p>Bootstrap of the variance of {html.escape(boot['output'])} "
                   f"({boot['resamples']} resamples, {html.escape(boot['method'])}; Table 2):"
                   "</p>")
        out.append(_table(["N", "S²", "c_min", "c_max", "e_max", "confidence"],
                          [[r["n"], r["variance"], r["low"], r["high"], r["e_max"],
                            r["confidence"]] for r in boot["rows"]]))
        out.append(figs.add(F.bootstrap_figure(boot), f"bootstrap-p{p['index']:03d}",
                            "Bootstrap distributions of the variance (Fig. 10)"))
    ms = sizing.get("msets")
    if ms and "unavailable" in ms:
        out.append(f"<p>M = {ms['sets']} sets of N trials (Fig. 9): not yet, "
                   f"{html.escape(ms['unavailable'])}.</p>")
    elif ms:
        rows = [[n, sm, ss] for n, sm, ss in zip(ms["trials"], ms["spread_mean"],
                                                 ms["spread_std"], strict=True)]
        out.append(f"<p>M = {ms['sets']} sets of N trials ({html.escape(ms['source'])}): "
                   "spread of the set means and standard deviations (Fig. 9):</p>")
        out.append(_table(["N", "std of the set means", "std of the set stds"], rows))
        out.append(figs.add(F.msets_figure(ms), f"msets-p{p['index']:03d}",
                            "Mean and std of each set (Fig. 9)"))
    return "".join(out) if len(out) > 1 else ""


def _presag_html(points: Sequence[Mapping[str, Any]], run: Any, figs: _Figures, F: Any) -> str:
    out = ["<h2>Robust pre-sag (Figs. 17-19)</h2>"]
    speeds = sorted({p.get("speed_kmh") for p in points})
    per: dict[float, list[Mapping[str, Any]]] = {
        v: sorted([p for p in points if p.get("speed_kmh") == v], key=lambda p: p["presag_m"])
        for v in speeds}
    x = [[p["presag_m"] * 1e3 for p in per[v]] for v in speeds]
    means = [[p["outputs"]["nu"]["mean"] if "nu" in p["outputs"] else None for p in per[v]]
             for v in speeds]
    noms = [[(p.get("nominal_all") or {}).get("nu") for p in per[v]] for v in speeds]
    out.append(figs.add(F.presag_figure(speeds, x, means, noms), "presag-nu",
                        "Mean and nominal ν against pre-sag (Fig. 17)"))
    rows = []
    for v, xs, ms_, ns in zip(speeds, x, means, noms, strict=True):
        m = np.array([np.nan if a is None else a for a in ms_], float)
        n = np.array([np.nan if a is None else a for a in ns], float)
        rows.append([f"{v:g} km/h",
                     xs[int(np.nanargmin(m))] if np.isfinite(m).any() else None,
                     float(np.nanmin(m)) if np.isfinite(m).any() else None,
                     xs[int(np.nanargmin(n))] if np.isfinite(n).any() else None,
                     float(np.nanmin(n)) if np.isfinite(n).any() else None])
    out.append(_table(["speed", "robust pre-sag [mm]", "mean ν there", "nominal optimum [mm]",
                       "nominal ν there"], rows))
    # spectra: the point of the robust optimum at each speed
    chosen = []
    for v, r in zip(speeds, rows, strict=True):
        best = r[1]
        for p in per[v]:
            if best is not None and abs(p["presag_m"] * 1e3 - best) < 1e-9 \
                    and p["index"] in run.spectra:
                chosen.append((p["label"], run.spectra[p["index"]]))
    if chosen:
        out.append(figs.add(F.spectrum_figure(chosen), "spectrum",
                            "Spectra of the 20 Hz filtered force at the robust pre-sag "
                            "(Fig. 18)"))
    series = {}
    for v in speeds:
        h, hh = [], []
        for p in per[v]:
            nom = p.get("nominal_all") or {}
            o = p["outputs"]
            mh = o.get("nu_h", {}).get("mean") if "nu_h" in o else None
            mhh = o.get("nu_hhat", {}).get("mean") if "nu_hhat" in o else None
            if mh is None:
                mh = _ledger_mean(run, p["index"], "nu_h")
            if mhh is None:
                mhh = _ledger_mean(run, p["index"], "nu_hhat")
            h.append(_diff_sq(mh, nom.get("nu_h")))
            hh.append(_diff_sq(mhh, nom.get("nu_hhat")))
        series[f"{v:g} km/h"] = {"h": h, "hhat": hh,
                                 "x": [p["presag_m"] * 1e3 for p in per[v]]}
    out.append(figs.add(F.split_figure(x[0], "pre-sag [mm]", series), "split-nu",
                        "ν̄² − ν² on the span-pass harmonics h and the rest ĥ (Fig. 19)"))
    return "".join(out)


def _ledger_mean(run: Any, index: int, name: str) -> float | None:
    key = next((k for k in run.ledgers if k[0] == index and _main_part(k[1])), None)
    if key is None:
        return None
    d = run.ledgers[key]
    if name not in d.output_names:
        return None
    y = d.Y[:, list(d.output_names).index(name)]
    y = y[np.isfinite(y)]
    return float(y.mean()) if y.size else None


def _diff_sq(mean: float | None, nominal: float | None) -> float:
    if mean is None or nominal is None:
        return math.nan
    return float(mean) ** 2 - float(nominal) ** 2
