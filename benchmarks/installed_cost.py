"""Cost of building an installed catenary against one dynamic run, per error type.

For a few random trials of each error scenario on the 20-span benchmark at 300 km/h, prints
the wall time of the error application and static equilibrium (Eq. 1; for dropper spacing,
the three steps of section 4.2), of the linearisation, and of the dynamic run with the same
solver (of which the Online loop), the ratio static / dynamic, and the whole trial's cost
beyond the Online loop (statics, linearisation, matrices, factorisations, static start,
Offline stage) against the loop (target: at most 20 %).

Usage: python benchmarks/installed_cost.py [--trials 3] [--solver offline-online]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from uqcat.catenary.installation import apply_deviations
from uqcat.dynamics.linearisation import linearise
from uqcat.model.error_space import error_space
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.simulation import Operation, nominal_state, run_dynamics
from uqcat.uq.sampling import design

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {
    "dropper length": {"dropper_length": 6.6e-3},
    "support height": {"support_height": 0.02},
    "combined": {"dropper_length": 6.6e-3, "support_height": 0.02},
    "dropper spacing": {"dropper_spacing": 0.02},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--solver", default="offline-online")
    args = ap.parse_args()
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    op = Operation(speed_kmh=300, uplift_n=168.47)
    nominal = nominal_state(cat)
    print("| scenario | static [s] | linearise [s] | dynamics [s] | of which Online loop [s] "
          "| static / dynamics | beyond the loop / loop |")
    print("|---|---|---|---|---|---|---|")
    for label, errors in SCENARIOS.items():
        space = error_space(cat, errors)
        X = design(space.distribution, args.trials, rng=11)
        ts, tl, td, tloop = [], [], [], []
        for x in X:
            t0 = time.perf_counter()
            state = apply_deviations(nominal, space.deviations(x))
            ts.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            system = linearise(state)
            tl.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run = run_dynamics(state, panto, op, solver=args.solver, system=system)
            td.append(time.perf_counter() - t0)
            tloop.append(run.trajectory.loop_s)
        s, li, d, lp = np.mean(ts), np.mean(tl), np.mean(td), np.mean(tloop)
        beyond = s + li + d - lp
        print(f"| {label} | {s:.3f} | {li:.3f} | {d:.2f} | {lp:.2f} | {100 * s / d:.1f} % "
              f"| {100 * beyond / lp:.1f} % |")


if __name__ == "__main__":
    main()
