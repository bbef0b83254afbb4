"""The low-confidence benchmark data fitted jointly to the paper's Table 3 (docs/validation.md).

Runs the nominal benchmark (300 km/h, F_up 168.47 N, the messenger free along the track) on a
scrambled Sobol' design of the low-confidence data, fits an order-2 PCE of nu, dz_max,
F_max and F_mean to the runs (its leave-one-out error is the surrogate's validation error),
calibrates the data to Table 3 through the surrogate with ``uqcat.uq.calibration``, and
checks the best data with one run of the model itself.

Parameters and their plausible ranges (benchmark-data.md, docs/validation.md section 7):

- ``c1`` pantograph damping of the bottom mass, 0 to 100 N s/m (the two sources);
- ``T_c`` contact wire tension, 20 to 22 kN (the two sources);
- ``presag`` pre-sag of the contact wire at mid-span, 0 to 60 mm;
- ``log10_k_reg`` the registration as a vertical spring of 300 to 1e4 N/m with the arm's 1 kg
  at the wire: the 2D models' 300 N/m, about the hinged 1 m bar's geometric stiffness, up to
  the stiff variant of benchmark-data.md.

The pantograph reference stays "preloaded": "unstretched" lowers F_mean by 3.2 % (section 9),
beyond Table 3's 2 %.

Usage: python benchmarks/calibrate_benchmark.py [--runs 48] [--jobs 2] [--out FILE.npz]
       python benchmarks/calibrate_benchmark.py --fit-only FILE.npz
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import chaospy
import numpy as np
from joblib import Parallel, delayed
from paper import UPLIFT_N
from scipy.stats import qmc
from threadpoolctl import threadpool_limits

from uqcat.catenary.spec import vary
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.simulation import simulate
from uqcat.uq.calibration import calibrate, feasible_region
from uqcat.uq.pce import fit_pce

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("c1", "T_c", "presag", "log10_k_reg")
BOUNDS = ((0.0, 100.0), (20000.0, 22000.0), (0.0, 0.060), (np.log10(300.0), 4.0))
OUTPUTS = ("nu", "dz_max_mm", "f_max_n", "f_mean_n")
TABLE3 = (0.2589, 50.22, 256.24, 157.3)  # Table 3 at 300 km/h; F_mean: EN 50367's target
TOLERANCES = (0.05, 0.10, 0.10, 0.02)  # the fidelity issue's targets


def models(theta: np.ndarray):
    """Catenary and pantograph for one row of data ``(c1, T_c, presag, log10_k_reg)``."""
    c1, tc, presag, logk = (float(v) for v in theta)
    cat = vary(load_catenary(ROOT / "models/catenary/benchmark.toml"),
               messenger_along_track="free", contact_tension=tc, presag=presag,
               steady_arm_kind="spring", steady_arm_stiffness=10.0**logk)
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    c = panto.pantograph.c
    panto = dataclasses.replace(
        panto, pantograph=dataclasses.replace(panto.pantograph, c=(c1, c[1], c[2])))
    return cat, panto


def run(theta: np.ndarray, speed_kmh: int = 300) -> tuple[np.ndarray, float]:
    """The four outputs of the nominal run (the paper's F_up at the speed), its wall time [s]."""
    with threadpool_limits(1):
        t0 = time.perf_counter()
        cat, panto = models(theta)
        m = simulate(cat, panto, speed_kmh=speed_kmh, uplift_n=UPLIFT_N[speed_kmh]).metrics
        return np.array([m[k] for k in OUTPUTS]), time.perf_counter() - t0


def fit(X: np.ndarray, Y: np.ndarray) -> None:
    """Surrogate, calibration and feasible set; prints the tables."""
    dist = chaospy.J(*(chaospy.Uniform(lo, hi) for lo, hi in BOUNDS))
    pce = fit_pce(dist, X, Y, order=2, validation="loo", input_names=NAMES,
                  output_names=OUTPUTS)
    errors = ", ".join(f"{o} {e:.3f}" for o, e in zip(OUTPUTS, pce.error, strict=True))
    print(f"\nPCE order 2, {pce.n_terms} terms, {pce.n_train} runs; leave-one-out error "
          f"(relative): {errors}")
    print("first-order indices over the box: " + "; ".join(
        f"{o}: " + " ".join(f"{n} {s:.2f}" for n, s in zip(NAMES, row, strict=True))
        for o, row in zip(OUTPUTS, pce.S1, strict=True)))
    res = calibrate(pce.predict, BOUNDS, TABLE3, TOLERANCES, n_starts=32, seed=1,
                    parameter_names=NAMES, output_names=OUTPUTS)
    print("\nbest data: " + ", ".join(
        f"{n} {v:.4g}{' (on its bound)' if b else ''}"
        for n, v, b in zip(NAMES, res.theta, res.at_bound, strict=True)))
    print(f"objective {res.objective:.2f}; every target met: {res.met}")
    print("| output | Table 3 | surrogate at best | misfit | tolerance |")
    print("|---|---|---|---|---|")
    rows = zip(OUTPUTS, TABLE3, res.predicted, res.misfit, TOLERANCES, strict=True)
    for o, t, p, mf, tol in rows:
        print(f"| {o} | {t:g} | {p:.4g} | {mf:+.1%} | {tol:.0%} |")
    spread = np.ptp(res.starts[res.start_objectives < res.objective + 1.0], axis=0)
    print("spread of the near-best optima: " + ", ".join(
        f"{n} {s:.3g}" for n, s in zip(NAMES, spread, strict=True)))
    region = feasible_region(pce.predict, BOUNDS, TABLE3, TOLERANCES, n=2**16, seed=2)
    print(f"feasible fraction of the box (surrogate): {region.fraction:.4f}")
    for keep, label in (((0,), "nu alone"), ((1,), "dz_max alone"), ((0, 1), "nu and dz_max")):
        sub = feasible_region(lambda x, k=keep: pce.predict(x)[:, k], BOUNDS,
                              [TABLE3[i] for i in keep], [TOLERANCES[i] for i in keep],
                              n=2**16, seed=2)
        print(f"  fraction meeting {label}: {sub.fraction:.4f}")
    y, wall = run(res.theta)
    print(f"\nthe model at the best data ({wall:.0f} s): " + ", ".join(
        f"{o} {v:.4g} ({(v - t) / t:+.1%})" for o, v, t in zip(OUTPUTS, y, TABLE3, strict=True)))
    for v in (250, 200):  # held out: the speed trend of the paper's section 6.3
        y, wall = run(res.theta, v)
        print(f"  at {v} km/h ({wall:.0f} s): " + ", ".join(
            f"{o} {x:.4g}" for o, x in zip(OUTPUTS, y, strict=True)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=48)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", default="calibration-runs.npz")
    ap.add_argument("--fit-only", help="refit the runs stored in this file")
    args = ap.parse_args()
    if args.fit_only:
        data = np.load(args.fit_only)
        fit(data["X"], data["Y"])
        return
    lo, hi = np.array(BOUNDS).T
    sobol = qmc.Sobol(len(NAMES), scramble=True, seed=args.seed)
    X = lo + sobol.random(args.runs) * (hi - lo)  # scipy warns unless runs is a power of 2
    t0 = time.perf_counter()
    out = Parallel(n_jobs=args.jobs, verbose=10)(delayed(run)(x) for x in X)
    Y = np.array([y for y, _ in out])
    walls = np.array([w for _, w in out])
    np.savez(args.out, X=X, Y=Y, walls=walls, names=NAMES, outputs=OUTPUTS)
    print(f"{args.runs} nominal runs, {args.jobs} jobs: {time.perf_counter() - t0:.0f} s wall, "
          f"{walls.mean():.1f} s a run")
    print("| " + " | ".join(NAMES + OUTPUTS) + " |")
    print("|" + "---|" * (len(NAMES) + len(OUTPUTS)))
    for x, y in zip(X, Y, strict=True):
        print("| " + " | ".join(f"{v:.4g}" for v in (*x, *y)) + " |")
    fit(X, Y)


if __name__ == "__main__":
    main()
