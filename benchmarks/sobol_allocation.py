"""What a multifidelity Sobol' run's intervals are made of, and what a target would cost.

Reads a finished Sobol' study with a partner model (its ``summary.json`` and the ledgers of
one grouping, exact and partner). For every first-order index of the grouping it prints:

- ``h``, the half-width of the exact runs alone (the summary's ``first_hi_conf``);
- ``r``, the correlation between exact and partner runs of the index's Saltelli term
  ``f(B) (f(A_B^g) - f(A))`` over the paired base samples, and ``r_diff`` that of the rows'
  differences ``f(A_B^g) - f(A)``;
- the half-width the control variate's variance ``h^2 ((1 - r^2) + r^2 N / M)`` predicts,
  against the measured one (``first_conf``);
- the least-cost ``N`` (exact) and ``M`` (partner) base samples for a target half-width,
  and its wall time on the run's workers: ``N`` and ``M`` in proportion to
  ``sqrt((1 - r^2) / c_hi)`` and ``sqrt(r^2 / c_lo)``, ``c`` a base sample's cost, taken
  from the ledgers' mean trial times (the partner's times ``--partner-scale``: 0.75 for the
  coarse engine summing in float32 against its float32 runs, docs/fast.md).

The variance model is the first-order control variate's (Qian et al. 2018) with the index's
denominator taken as known; it is checked against the run by the printed pairs of
predicted and measured half-widths.

Usage::

    python benchmarks/sobol_allocation.py results/sobol --grouping type --target 0.05 \\
        --partner-scale 0.75
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from uqcat.uq.ledger import read_ledger
from uqcat.uq.sobol import SobolPlan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="results folder of a finished Sobol' study")
    ap.add_argument("--grouping", default="type")
    ap.add_argument("--target", type=float, default=0.05, help="half-width to reach")
    ap.add_argument("--partner-scale", type=float, default=1.0,
                    help="the partner's cost per run relative to the run's")
    ap.add_argument("--point", type=int, default=0)
    args = ap.parse_args()

    summary = json.loads((args.out / "summary.json").read_text())
    point = summary["points"][args.point]
    workers = int(summary["execution"].get("workers", 1) or 1)
    stem = f"ledger-p{args.point:03d}"
    hi = read_ledger(args.out / f"{stem}-sobol-{args.grouping}.sqlite")
    lo = read_ledger(args.out / f"{stem}-sobollo-{args.grouping}.sqlite")
    plan = SobolPlan.from_dict(json.loads(hi.metadata["sobol_plan"]))
    step, k = plan.step, len(plan.factors)
    n, m = hi.n_trials // step, lo.n_trials // step
    c_hi = step * float(np.nanmean(hi.wall_s)) / workers
    c_lo = step * float(np.nanmean(lo.wall_s)) * args.partner_scale / workers
    print(f"{args.out}: grouping {args.grouping!r}, {k} factors, N = {n} exact and M = {m} "
          f"partner base samples; a base sample {c_hi:.1f} s (exact) and {c_lo:.2f} s "
          f"(partner, x {args.partner_scale:g}) of {workers} worker(s)")
    print(f"{'output':<18}{'factor':<18}{'h':>7}{'r':>7}{'r_diff':>8}{'pred':>7}{'meas':>7}"
          f"{'N*':>7}{'M*':>8}{'min':>7}")
    needs = []  # (v a, v b) of every index, for the grouping's joint choice
    for name, o in point["outputs"].items():
        block = o.get("sobol_by", {}).get(args.grouping)
        if not block or block.get("constant") or "first_hi_conf" not in block:
            continue
        j = list(hi.output_names).index(name)
        yh, yl = hi.Y[:, j], lo.Y[: n * step, j]
        fh = ((yh - yh.mean()) / yh.std()).reshape(n, step)
        fl = ((yl - yl.mean()) / yl.std()).reshape(n, step)
        for g, factor in enumerate(plan.factors, start=1):
            dh, dl = fh[:, g] - fh[:, 0], fl[:, g] - fl[:, 0]
            if np.ptp(dl) == 0:  # the partner does not see this group: no help
                r = r_diff = 0.0
            else:
                r = float(np.corrcoef(fh[:, -1] * dh, fl[:, -1] * dl)[0, 1])
                r_diff = float(np.corrcoef(dh, dl)[0, 1])
            h = float(block["first_hi_conf"][factor])
            a, b = 1.0 - r * r, r * r
            pred = h * math.sqrt(a + b * n / m)
            v = h * h * n  # a base sample's share of the exact-only variance
            scale = v / args.target**2
            n_opt = math.sqrt(a / c_hi) * (math.sqrt(a * c_hi) + math.sqrt(b * c_lo)) * scale
            m_opt = math.sqrt(b / c_lo) * (math.sqrt(a * c_hi) + math.sqrt(b * c_lo)) * scale
            if m_opt < n_opt:  # the partner does not pay: the exact runs alone
                n_opt = m_opt = scale
            needs.append((v * a, v * b))
            minutes = (c_hi * n_opt + c_lo * m_opt) / 60
            print(f"{name:<18}{factor:<18}{h:7.3f}{r:7.3f}{r_diff:8.3f}{pred:7.3f}"
                  f"{float(block['first_conf'][factor]):7.3f}{math.ceil(n_opt):7d}"
                  f"{math.ceil(m_opt):8d}{minutes:7.0f}")

    # one N and one M for every index of the grouping: for each N, the least M that brings
    # every index within the target
    best = None
    for n_try in range(3, 5001):
        t2 = args.target**2
        if any(va / n_try >= t2 for va, _ in needs):
            continue
        m_try = max([n_try] + [math.ceil(vb / (t2 - va / n_try)) for va, vb in needs])
        cost = c_hi * n_try + c_lo * m_try
        if best is None or cost < best[0]:
            best = (cost, n_try, m_try)
    if best is not None:
        print(f"every first-order index of the grouping within +/- {args.target:g}: N = "
              f"{best[1]}, M = {best[2]}, about {best[0] / 60:.0f} min of the grouping's runs")


if __name__ == "__main__":
    main()
