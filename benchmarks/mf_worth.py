"""How well a multifidelity run's reported worth measures its real worth, at its sample sizes.

A run reports, per statistic, ``equivalent_hi_trials = n_0 (se_exact / se_MF)^2``: the exact
trials whose plain estimate would be as precise, from two *estimated* standard errors. This
script draws many runs from a population and compares, for the mean and the standard deviation
of nu, the real worth (the spread of the exact-only estimate over that of the multifidelity
estimate across the draws, per exact trial of cost) with what the runs report: the median of
their ``equivalent_hi_trials`` per exact trial of cost, with the exact trials' own error from
the plug-in formula or from the same jackknife as the multifidelity estimate's, their quartiles
and the share of the runs that report at least a given worth.

The population: the 100 installed catenaries of scenario (d) that ``benchmarks/lowfi_vs_exact.py``
ran on the exact solver and on both batched engines (``docs/runs/lowfi_vs_exact-pairs.npz``,
``-pairs-coarse.npz``), resampled with replacement, or a Gaussian with their correlations
(``--gauss``). Costs are those of the engines against an exact trial.

Usage::

    python benchmarks/mf_worth.py [--n 30 69 750] [--draws 400] [--gauss] [--at-least 4]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from uqcat.uq.multifidelity import mf_estimate

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs=3, default=[30, 69, 750],
                    help="trials of the exact solver and of the two batched engines")
    ap.add_argument("--draws", type=int, default=400)
    ap.add_argument("--costs", type=float, nargs=2, default=[0.379, 0.106])
    ap.add_argument("--gauss", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--at-least", type=float, default=4.0,
                    help="print the share of runs that report at least this worth")
    args = ap.parse_args()
    fine = np.load(ROOT / "docs/runs/lowfi_vs_exact-pairs.npz")
    coarse = np.load(ROOT / "docs/runs/lowfi_vs_exact-pairs-coarse.npz")
    j = list(fine["names"]).index("nu")
    P = np.column_stack([fine["exact"][:, j], fine["batched"][:, j], coarse["batched"][:, j]])
    P = P[np.isfinite(P).all(axis=1)]
    n0, n1, n2 = args.n
    cost = n0 + args.costs[0] * n1 + args.costs[1] * n2
    rng = np.random.default_rng(args.seed)
    L = np.linalg.cholesky(np.corrcoef(P.T))
    print(f"population: {'Gaussian with the correlations of' if args.gauss else 'resampled'} "
          f"{len(P)} triples of nu (correlations {np.corrcoef(P.T)[0, 1]:.5f}, "
          f"{np.corrcoef(P.T)[0, 2]:.5f}); trials {n0}, {n1}, {n2}; cost {cost:.1f} exact "
          f"trials; {args.draws} draws")
    stats = ("mean", "std")
    rows: dict[str, list[list[float]]] = {stat: [] for stat in stats}
    for _ in range(args.draws):  # one draw of the run for both statistics
        if args.gauss:
            Z = rng.standard_normal((n2, 3)) @ L.T
        else:
            Z = P[rng.integers(0, len(P), n2)]
        ys = [Z[:n0, 0], Z[:n1, 1], Z[:n2, 2]]
        for stat in stats:
            r = mf_estimate(ys, statistic=stat)
            plug = mf_estimate(ys, statistic=stat, error="analytic").hi_only_std_error
            rows[stat].append([r.estimate, r.hi_only, r.std_error, r.hi_only_std_error, plug,
                               r.reference_std_error])
    at_least: dict[str, dict[str, np.ndarray]] = {"reported": {}, "exact trials' own": {}}
    for stat in stats:
        est, hi, se, se_hi, se_plug, se_ref = np.array(rows[stat]).T
        real = n0 * (hi.std(ddof=1) / est.std(ddof=1)) ** 2 / cost
        worth = {"reported": n0 * (se_ref / se) ** 2 / cost,
                 "exact trials' own": n0 * (se_hi / se) ** 2 / cost}
        print(f"{stat}: real worth {real:.2f} exact trials per exact trial of cost")
        for name, w in worth.items():
            at_least[name][stat] = w >= args.at_least
            q1, q3 = np.percentile(w, [25, 75])
            print(f"  {name + ' error' if name != 'reported' else 'reported (the moments of '}"
                  f"{'all trials)' if name == 'reported' else ''}: median {np.median(w):.2f}, "
                  f"quartiles {q1:.2f} and {q3:.2f}; at least {args.at_least:g} in "
                  f"{100 * np.mean(at_least[name][stat]):.0f} % of the runs")
        print(f"  with the plug-in error of the exact trials: median "
              f"{np.median(n0 * (se_plug / se) ** 2) / cost:.2f}")
        print(f"  spread of the estimates: multifidelity {est.std(ddof=1):.3e}, exact trials "
              f"alone {hi.std(ddof=1):.3e}; mean standard errors: multifidelity {se.mean():.3e}, "
              f"the exact trials' from all trials' moments {se_ref.mean():.3e}, from their own "
              f"jackknife {se_hi.mean():.3e}, plug-in {se_plug.mean():.3e}")
    for name, flags in at_least.items():
        both = np.logical_and(*flags.values())
        print(f"both at least {args.at_least:g} in the same run ({name}): "
              f"{100 * np.mean(both):.0f} % of the runs")


if __name__ == "__main__":
    main()
