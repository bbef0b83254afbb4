"""Trials per hour of a study of exact trials, with 1 and with 2 workers, in one run.

Scenario (d) of "Stochastic Monte Carlo simulations of the pantograph-catenary dynamic
interaction to allow for uncertainties introduced during catenary installation" (dropper
length sigma 6.6 mm, support height sigma 20 mm, 300 km/h, F_up 168.47 N) on the 20-span
benchmark with the exact Offline/Online solver, through the study's runner
(:func:`uqcat.uq.runner.run_trials`, loky processes, one BLAS thread each), as a study runs
them: the nominal state is built once per worker before the clock starts (a warm-up trial),
then ``--trials`` trials per worker count are timed.

The Online loop is memory-bound (it streams the factor of ``K_eff`` and the history
operators at every step), so two workers on two cores do not double the throughput; the
script prints what they get: trials per hour with 1 and 2 workers, their ratio, and the
wall time per trial of each worker.

Usage::

    python benchmarks/study_throughput.py [--trials 4] [--n-spans 20] [--seed 2024]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from paper import SCENARIOS, UPLIFT_N

from uqcat.catenary.spec import vary
from uqcat.model.error_space import error_space
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.installed_catenary import InstalledCatenaryModel
from uqcat.uq.runner import run_trials

ROOT = Path(__file__).resolve().parents[1]
ERRORS = SCENARIOS["d"][0]


def build(n_spans: int) -> InstalledCatenaryModel:
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    if n_spans != cat.layout.n_spans:
        cat = vary(cat, n_spans=n_spans)
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    return InstalledCatenaryModel(cat, panto, ERRORS, speed_kmh=300.0, uplift_n=UPLIFT_N[300.0],
                                  solver="offline-online")


def timed(model, X: np.ndarray, workers: int) -> tuple[float, np.ndarray]:
    """Wall time of the trials of ``X`` (one trial per chunk) and their outputs."""
    t0 = time.perf_counter()
    res = run_trials(model, X, workers=workers, chunk_size=1)
    return time.perf_counter() - t0, res.Y


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=4, help="timed trials per worker")
    ap.add_argument("--n-spans", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args()
    model = build(args.n_spans)
    space = error_space(model.catenary, ERRORS)
    n = args.trials
    X = space.from_unit(np.random.default_rng(args.seed).random((3 * n + 3, space.n_inputs)))
    cores = os.cpu_count()
    print(f"{args.n_spans} spans, scenario (d), exact offline-online; {cores} cores; "
          f"{n} timed trials per worker", flush=True)
    rows = {}
    start = 0
    for workers in (1, 2):
        # the warm-up: every worker builds the nominal state (and compiles the kernels)
        timed(model, X[start:start + workers], workers)
        start += workers
        wall, Y = timed(model, X[start:start + workers * n], workers)
        start += workers * n
        ok = int(np.isfinite(Y).all(axis=1).sum())
        rows[workers] = (wall, workers * n, ok)
        print(f"  {workers} worker(s): {workers * n} trials in {wall:.1f} s "
              f"({ok} ok): {wall / (workers * n):.2f} s a trial, "
              f"{3600 * workers * n / wall:.0f} trials per hour", flush=True)
    (w1, n1, _), (w2, n2, _) = rows[1], rows[2]
    r = (n2 / w2) / (n1 / w1)
    print(f"\nthroughput with 2 workers / with 1: {r:.2f} (2.00 would be perfect scaling)")
    print(f"seconds per trial and worker: 1 worker {w1 / n1:.2f}, 2 workers {2 * w2 / n2:.2f} "
          f"(x{2 * w2 / n2 / (w1 / n1):.2f}: the memory bandwidth the two share)")
    print(f"a 10,000-trial scenario: {1e4 * w1 / n1 / 3600:.1f} h with 1 worker, "
          f"{1e4 * w2 / n2 / 3600:.1f} h with 2")


if __name__ == "__main__":
    main()
