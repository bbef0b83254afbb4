"""The yardstick of a multifidelity run's worth against the spread it stands for.

``MultifidelityResult.reference_std_error`` is the error of the plain estimate of ``n_0``
exact outputs, worked out from the multifidelity estimates of the output's variance and
fourth moment; ``hi_only_std_error`` is the same error from the ``n_0`` outputs alone (the
jackknife). This script draws many runs of 30 exact outputs and a correlated cheap model
(30 paired and 600 further outputs) from populations of several kurtoses and prints, for the
standard deviation, the mean of each squared error over the spread of the 30 outputs' own
standard deviation across the draws, and each one's coefficient of variation.

Usage::

    python benchmarks/mf_reference_error.py [--draws 1000] [--n 30] [--n-lo 600]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from uqcat.uq.multifidelity import mf_estimate

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--n-lo", type=int, default=600)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    pairs = np.load(ROOT / "docs/runs/lowfi_vs_exact-pairs.npz")
    nu = pairs["exact"][:, list(pairs["names"]).index("nu")]
    nu = (nu[np.isfinite(nu)] - np.nanmean(nu)) / np.nanstd(nu)
    populations = {
        "normal": lambda rng, s: rng.standard_normal(s),
        "Student t, 10 d.o.f. (kurtosis 4)": lambda rng, s: rng.standard_t(10, s) / math.sqrt(1.25),
        "gamma, shape 4 (kurtosis 4.5)": lambda rng, s: (rng.gamma(4.0, size=s) - 4.0) / 2.0,
        "nu of 100 catenaries of (d), resampled": lambda rng, s: nu[rng.integers(0, nu.size, s)],
        "Student t, 6 d.o.f. (kurtosis 6)": lambda rng, s: rng.standard_t(6, s) / math.sqrt(1.5),
    }
    print(f"{args.draws} draws of {args.n} exact outputs and a cheap model (the exact plus 0.2 "
          f"of an independent draw on the pairs, {args.n_lo} further outputs)")
    print(f"{'population':42s} {'moments: mean se^2 / spread^2':>30s} {'jackknife':>10s} "
          f"{'cv moments':>11s} {'cv jackknife':>13s}")
    for name, draw in populations.items():
        rng = np.random.default_rng(args.seed)
        ref, jack, hi = [], [], []
        for _ in range(args.draws):
            y = draw(rng, args.n)
            lo = np.concatenate([y + 0.2 * draw(rng, args.n), draw(rng, args.n_lo)])
            r = mf_estimate([y, lo], statistic="std")
            ref.append(r.reference_std_error)
            jack.append(r.hi_only_std_error)
            hi.append(r.hi_only)
        ref2, jack2, spread2 = np.array(ref) ** 2, np.array(jack) ** 2, np.var(hi, ddof=1)
        print(f"{name:42s} {ref2.mean() / spread2:30.3f} {jack2.mean() / spread2:10.3f} "
              f"{ref2.std() / ref2.mean():11.2f} {jack2.std() / jack2.mean():13.2f}")


if __name__ == "__main__":
    main()
