"""Coverage and variance reduction of the grouped Sobol' estimators on an analytic model.

``GroupedQuadratic.layered()`` (208 inputs in the catenary's groups, exact grouped indices)
over independently scrambled Saltelli designs: for each grouping, how often the 95 %
intervals hold the exact first-order and total indices (single fidelity with ``N`` base
samples; multifidelity with ``N_hi`` expensive and ``M`` cheap ones, its first order
Saltelli's and Janon's combined (the default) or Saltelli's alone; the expensive runs alone),
the variance of the multifidelity indices over the designs against that of the expensive
runs alone, and the standard deviation of the first-order indices over the designs of both
first-order estimators. ``tests/uq/test_sobol_grouped.py`` asserts the same on fewer designs.

Usage::

    python benchmarks/sobol_grouped.py --designs 40 --n 256 --n-hi 32 --m 256
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uqcat.uq.analytic import GroupedQuadratic
from uqcat.uq.sobol import sobol_analyze, sobol_analyze_mf, sobol_design


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=40)
    ap.add_argument("--n", type=int, default=256, help="single-fidelity base samples")
    ap.add_argument("--n-hi", type=int, default=32, help="expensive base samples")
    ap.add_argument("--m", type=int, default=256, help="cheap base samples")
    ap.add_argument("--resamples", type=int, default=300)
    ap.add_argument("--cheap-seed", type=int, default=3)
    args = ap.parse_args()
    model = GroupedQuadratic.layered(unit_inputs=True)
    low = model.perturbed(rng=args.cheap_seed)
    print(f"{len(model.input_names)} inputs; correlation of the cheap model "
          f"{model.correlation(low):.4f}; {args.designs} designs; N = {args.n}, "
          f"N_hi = {args.n_hi}, M = {args.m}")
    t0 = time.perf_counter()
    keys = ("single", "mf", "mf-saltelli", "hi")
    pooled: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for by in ("kind", "position", "block"):
        _, first, total = model.grouped_indices(by)
        exact = np.r_[first, total]
        est: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        hits: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        for r in range(args.designs):
            X, plan = sobol_design(None, max(args.n, args.m), groups=model.groups(by),
                                   names=model.input_names, rng=1000 + r)
            Y = model(X[: max(args.n, args.n_hi) * plan.step])
            s = sobol_analyze(plan, Y[: args.n * plan.step], rng=r + 1,
                              n_resamples=args.resamples)
            mf = sobol_analyze_mf(plan, Y[: args.n_hi * plan.step],
                                  low(X[: args.m * plan.step]), rng=r + 1,
                                  n_resamples=args.resamples)
            sa = sobol_analyze_mf(plan, Y[: args.n_hi * plan.step],
                                  low(X[: args.m * plan.step]), rng=r + 1,
                                  n_resamples=args.resamples, first_order="saltelli2010")
            for key, (a, b, ca, cb) in {
                    "single": (s.S1, s.ST, s.S1_conf, s.ST_conf),
                    "mf": (mf.S1, mf.ST, mf.S1_conf, mf.ST_conf),
                    "mf-saltelli": (sa.S1, sa.ST, sa.S1_conf, sa.ST_conf),
                    "hi": (mf.S1_hi, mf.ST_hi, mf.S1_hi_conf, mf.ST_hi_conf)}.items():
                e, c = np.r_[a[0], b[0]], np.r_[ca[0], cb[0]]
                est[key].append(e)
                hits[key].append(np.abs(e - exact) <= c)
        for key in hits:
            pooled[key].append(np.ravel(hits[key]))
        v_mf = np.var(est["mf"], axis=0)
        v_hi = np.var(est["hi"], axis=0)
        bias = np.abs(np.mean(est["mf"], axis=0) - exact).max()
        k = len(first)
        sd = {key: np.std(np.array(est[key])[:, :k], axis=0, ddof=1)
              for key in ("mf", "mf-saltelli")}
        print(f"{by:9s} {k:2d} groups: coverage single {np.mean(hits['single']):.3f}, "
              f"multifidelity {np.mean(hits['mf']):.3f} (Saltelli's first order "
              f"{np.mean(hits['mf-saltelli']):.3f}), expensive alone "
              f"{np.mean(hits['hi']):.3f}; variance ratio {v_mf.sum() / v_hi.sum():.3f} "
              f"(per index {np.min(v_mf / v_hi):.2f}-{np.max(v_mf / v_hi):.2f}); "
              f"max |mean - exact| {bias:.4f}")
        big = int(np.argmax(first))
        print(f"{'':9s} first order, sd over the designs: combined / Saltelli's "
              f"{np.sum(sd['mf'] ** 2) / np.sum(sd['mf-saltelli'] ** 2):.3f} in variance over "
              f"the {k} groups; at the largest index ({first[big]:.3f}) "
              f"{sd['mf'][big]:.3f} against {sd['mf-saltelli'][big]:.3f}")
    print("pooled coverage: " + ", ".join(
        f"{k} {np.mean(np.concatenate(v)):.3f} ({np.concatenate(v).size} intervals)"
        for k, v in pooled.items()))
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
