"""The report's Sobol' section.

Bars with their intervals per grouping, the indices by span along the track with the
measurement window, and a sentence per output on what dominates.

Everything here reads a study summary (``sobol_by`` of each output, see ``docs/studies.md``)
and, for the track, the span length and the measurement window that a catenary run stores
beside its spectra.
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .figures import label, plt

#: groupings drawn as bars side by side (the span grouping is drawn along the track)
_BAR_ORDER = ("type", "dropper", "inputs", "table")


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _values(block: Mapping[str, Any], key: str, factors: Sequence[str]) -> np.ndarray:
    return np.array([_num(block[key][f]) for f in factors])


def _span_number(factor: str) -> int:
    m = re.fullmatch(r"span=(\d+)", factor)
    return int(m.group(1)) if m else 0


def bars_figure(name: str, by: Mapping[str, Mapping[str, Any]]) -> Any:
    """First-order and total indices with their intervals, one panel per grouping.

    Every grouping but the span grouping, which :func:`track_figure` draws.
    """
    groupings = [g for g in _BAR_ORDER if g in by] + [
        g for g in by if g not in _BAR_ORDER and g != "span"]
    widths = [max(2.2, 0.42 * len(by[g]["first"]) + 1.0) for g in groupings]
    fig, axes = plt.subplots(1, len(groupings),
                             figsize=(min(11.0, max(4.8, sum(widths) + 0.6)), 3.7),
                             dpi=100, squeeze=False, gridspec_kw={"width_ratios": widths},
                             sharey=True)
    for ax, g in zip(axes[0], groupings, strict=True):
        block = by[g]
        factors = list(block["first"])
        x = np.arange(len(factors))
        s1, st = _values(block, "first", factors), _values(block, "total", factors)
        ax.bar(x - 0.2, s1, 0.4, yerr=_values(block, "first_conf", factors), capsize=2,
               color="C0", label="first order")
        ax.bar(x + 0.2, st, 0.4, yerr=_values(block, "total_conf", factors), capsize=2,
               color="C1", alpha=0.75, label="total")
        short = [f.replace("dropper_", "").replace("_height", "").replace("dropper=", "d")
                 for f in factors]
        ax.set_xticks(x, short, rotation=45 if len(factors) > 3 else 0,
                      ha="right" if len(factors) > 3 else "center", fontsize=8)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"by {g}", fontsize=9)
    limits = [_limits(by[g]) for g in groupings]  # one axis for every panel
    axes[0, 0].set_ylim(min(lo for lo, _ in limits), max(hi for _, hi in limits))
    axes[0, 0].set_ylabel("Sobol' index")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Sobol' indices of {label(name)}\n({_conf_text(by)}, cut at the frame)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def track_figure(name: str, block: Mapping[str, Any], *, span_length_m: float | None,
                 window_m: Sequence[float] | None) -> Any:
    """The indices of the span grouping along the track, the measurement window shaded."""
    factors = sorted(block["first"], key=_span_number)
    spans = np.array([_span_number(f) for f in factors], float)
    length = span_length_m or 1.0
    centres = (spans - 0.5) * length
    fig, ax = plt.subplots(figsize=(min(11.0, 0.35 * len(factors) + 4.0), 3.2), dpi=100)
    if window_m is not None:
        ax.axvspan(window_m[0], window_m[1], color="C2", alpha=0.12,
                   label="measurement window")
    w = 0.38 * length
    ax.bar(centres - w / 2, _values(block, "first", factors), w,
           yerr=_values(block, "first_conf", factors), capsize=2, color="C0",
           label="first order")
    ax.bar(centres + w / 2, _values(block, "total", factors), w,
           yerr=_values(block, "total_conf", factors), capsize=2, color="C1", alpha=0.75,
           label="total")
    for k in range(int(spans.max()) + 1 if spans.size else 0):
        ax.axvline(k * length, color="0.85", lw=0.6, zorder=0)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(*_limits(block))
    ax.set_xlim(0, (spans.max() if spans.size else 1) * length)
    ax.set_xlabel("position along the track [m] (grey: supports)" if span_length_m
                  else "span along the track")
    ax.set_ylabel("Sobol' index")
    ax.set_title(f"Sobol' indices of {label(name)} by span ({_conf_text({'span': block})})",
                 fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def _limits(block: Mapping[str, Any]) -> tuple[float, float]:
    """The axis of an index, ``[-0.1, 1.05]`` at the widest.

    An interval that reaches beyond is cut at the frame (an index lies in [0, 1]; the
    estimate may stray a little).
    """
    vals = [_num(v) for key in ("first", "total") for v in block[key].values()]
    tops = [_num(v) + _num(c) for key in ("first", "total")
            for v, c in zip(block[key].values(), block[f"{key}_conf"].values(), strict=True)]
    finite = [v for v in vals + tops if math.isfinite(v)]
    hi = min(1.05, max([0.1, *finite]) * 1.1)
    lo = max(-0.1, min([0.0, *(v for v in vals if math.isfinite(v))]) * 1.1)
    return lo, hi


def _conf_text(by: Mapping[str, Mapping[str, Any]]) -> str:
    b = next(iter(by.values()))
    return f"{float(b.get('conf_level', 0.95)) * 100:g} % intervals"


def _pm(block: Mapping[str, Any], key: str, f: str) -> str:
    v, c = block[key][f], block[f"{key}_conf"][f]
    return f"{_num(v):.2f}" + (f" ± {_num(c):.2f}" if c is not None else "")


def _leaders(block: Mapping[str, Any], where: str) -> list[str]:
    """The groups whose total index stands out of the others' intervals, as a clause.

    One or two groups whose intervals lie above every other group's; if none does, that the
    intervals are too wide to rank the groups (a handful of base samples: the largest
    estimate alone is noise).
    """
    st = {f: _num(v) for f, v in block["total"].items()}
    ct = {f: _num(block["total_conf"][f]) for f in st}
    if not st or not all(math.isfinite(v) for v in (*st.values(), *ct.values())):
        return []
    ranked = sorted(st, key=st.__getitem__, reverse=True)
    for k in (1, 2):
        rest = [st[f] + ct[f] for f in ranked[k:]]
        if len(ranked) > k and min(st[f] - ct[f] for f in ranked[:k]) > max(rest):
            lead = " and ".join(f"{f} (total {_pm(block, 'total', f)})" for f in ranked[:k])
            return [f"{where}, {lead} {'leads' if k == 1 else 'lead'}"]
    return [f"{where}, the intervals are too wide to rank the groups (± {ct[ranked[0]]:.2f} "
            f"on the largest total, N = {block.get('n_base')} base samples)"]


def _outside(block: Mapping[str, Any], window_m: Sequence[float],
             span_length_m: float) -> list[str]:
    """How much the spans outside the measurement window can carry, as a clause.

    The largest upper end of their total indices' intervals: a bound the data support,
    where a share of the first-order sum by span would rest on indices whose intervals are
    as wide as the indices (a handful of base samples).
    """
    up = {_span_number(f): _num(v) + _num(block["total_conf"][f])
          for f, v in block["total"].items()}
    outside = [s for s in up if not window_m[0] < (s - 0.5) * span_length_m < window_m[1]]
    if not outside or not all(math.isfinite(up[s]) for s in outside):
        return []
    top = max(outside, key=up.__getitem__)
    return [f"outside the measurement window no span's total index reaches above "
            f"{max(up[top], 0.0):.2f} (span {top}, the upper end of its interval)"]


def sentence(name: str, by: Mapping[str, Mapping[str, Any]],
             window_m: Sequence[float] | None, span_length_m: float | None) -> str:
    """What dominates the variance of one output, in a sentence or two (plain text)."""
    parts = []
    main = next((g for g in ("type", "inputs", "table") if g in by), next(iter(by)))
    block = by[main]
    s1 = {f: _num(v) for f, v in block["first"].items()}
    c1 = {f: _num(v) for f, v in block["first_conf"].items()}
    if s1 and all(math.isfinite(v) for v in s1.values()):
        top = max(s1, key=s1.__getitem__)
        others = [s1[f] + c1[f] for f in s1 if f != top]
        if not (s1[top] - c1[top] > max(others, default=-math.inf)):
            return (f"{label(name)}: the intervals overlap, too wide to say what dominates "
                    f"(± {c1[top]:.2f} on the largest first-order index by {main}, "
                    f"N = {block.get('n_base')} base samples).")
    if main in ("type", "inputs", "table"):
        if all(math.isfinite(v) for v in s1.values()):
            top = max(s1, key=s1.__getitem__)
            verb = "dominate" if s1[top] - c1[top] > 0.5 else "lead"
            what = f"the {top} errors" if main == "type" else top
            parts.append(f"{what} {verb} (first order {_pm(block, 'first', top)}, total "
                         f"{_pm(block, 'total', top)})")
            rest = 1.0 - sum(s1.values())
            parts.append(f"interactions between the {main} groups about {rest:.2f} of the "
                         "variance (1 − Σ first order)")
    if "dropper" in by:
        parts.extend(_leaders(by["dropper"], "by position"))
    if "span" in by and window_m is not None and span_length_m:
        parts.extend(_outside(by["span"], window_m, span_length_m))
    if not parts:
        return ""
    text = "; ".join(parts)
    return f"{label(name)}: {text[0].upper()}{text[1:]}."


def section(points: Sequence[Mapping[str, Any]], names: Sequence[str], spectra: Mapping[int, Any],
            figs: Any, table: Any) -> str:
    """The HTML of the Sobol' section.

    ``figs`` is the report's figure store, ``table`` its table writer.
    """
    out = ["<h2>Sobol' indices</h2>"]
    first = next(p["outputs"][n]["sobol_by"] for p in points for n in names
                 if p["outputs"][n].get("sobol_by"))
    b = next(iter(first.values()))
    est = html.escape(b.get("estimator", ""))

    def by_grouping(key: str) -> str:  # "60" or "60 (type), 12 (dropper), ..."
        ns = {g: blk.get(key) for g, blk in first.items()}
        if len(set(ns.values())) == 1:
            return f"{b.get(key)}"
        return ", ".join(f"{n} ({html.escape(g)})" for g, n in ns.items())

    runs = f"N = {by_grouping('n_base')} base samples"
    if b.get("n_base_lo"):
        lo = b.get("low_fidelity") or {}
        desc = ", ".join(f"{k} = {v}" for k, v in lo.items() if k != "samples")
        runs += (f" of the model and M = {by_grouping('n_base_lo')} of the low-fidelity "
                 f"model ({html.escape(desc)})")
    out.append(f'<p class="note">Estimator: {est}; {runs}. First order: the share of the '
               "variance a group explains alone; total: with all its interactions.</p>")
    for p in points:
        side = spectra.get(p["index"]) or {}
        length, window = side.get("span_length_m"), side.get("window_m")
        for n in names:
            o = p["outputs"][n]
            by = o.get("sobol_by")
            if not by:
                continue
            head = f"<h3>{html.escape(label(n))} — {html.escape(p['label'])}</h3>"
            if any(blk.get("constant") for blk in by.values()):
                out.append(head + f"<p>{html.escape(label(n))} is {_fmt(o.get('mean'))} in "
                           "every trial: it has no variance to share out, and no indices.</p>")
                continue
            out.append(head)
            text = sentence(n, by, window, length)
            if text:
                out.append(f"<p>{html.escape(text)}</p>")
            bars = [g for g in by if g != "span"]
            if bars and figs.enabled:
                out.append(figs.add(bars_figure(n, {g: by[g] for g in bars}),
                                    f"sobol-p{p['index']:03d}-{n}",
                                    f"Sobol' indices of {n} by " + ", ".join(bars)))
            if "span" in by and figs.enabled:
                out.append(figs.add(track_figure(n, by["span"], span_length_m=length,
                                                 window_m=window),
                                    f"sobol-span-p{p['index']:03d}-{n}",
                                    f"Sobol' indices of {n} by span along the track"))
            rows = []
            for g, blk in by.items():
                for f in blk["first"]:
                    row = [g, f, blk["first"][f], blk["first_conf"][f], blk["total"][f],
                           blk["total_conf"][f]]
                    if blk.get("n_base_lo"):
                        row += [blk["first_hi"][f], blk["total_hi"][f]]
                    rows.append(row)
            header = ["grouping", "factor", "first", "± conf", "total", "± conf"]
            if any(blk.get("n_base_lo") for blk in by.values()):
                header += ["first, model runs alone", "total, model runs alone"]
            out.append("<details><summary>The indices in numbers</summary>"
                       + table(header, rows, left=2) + "</details>")
    return "".join(out)


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{float(v):.4g}"
