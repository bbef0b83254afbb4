"""The coarse batched engine on the trials of scenario (c') whose steady arms it cannot carry.

In the run of ``studies/support-height-steady-arm-eq8.toml`` (``docs/reproduction.md``) five of
the 5,229 trials of the coarse batched engine (1.2 m elements, 2 ms) had steady-arm
corrections beyond the explicit treatment's stability limit (``arm_margin`` 1.02 to 1.14) and
failed. The engine now runs such a trial by the exact solver on its own mesh and step. This
script draws the study's design again (its seed), runs those five trials in one batch with the
trials before each of them, and prints, per trial, the arm margin, whether the exact solver
took it, its nu, and nu of the exact solver on the study's mesh and step (the study's
high-fidelity trial of the same catenary), with the engine's time.

    python benchmarks/arm_fallback.py [--rows 514 1643 2033 2478 3634] [--neighbours 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from uqcat.model.batched_engine import ARM_MARGIN_LIMIT
from uqcat.model.simulation import simulate
from uqcat.study.definition import load_study
from uqcat.study.multifidelity import build_low
from uqcat.uq.sampling import design, spawn

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies/support-height-steady-arm-eq8.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[514, 1643, 2033, 2478, 3634],
                    help="rows of the study's design (the run's failed coarse trials)")
    ap.add_argument("--neighbours", type=int, default=3,
                    help="trials before each row run in the same batch, for comparison")
    ap.add_argument("--no-exact", action="store_true",
                    help="skip the exact solver on the study's mesh")
    args = ap.parse_args()

    study = load_study(STUDY)
    point = study.points[0]
    low = build_low(study, point, "batched-coarse")
    high = study.build_model(point)
    rows = sorted({r - k for r in args.rows for k in range(args.neighbours + 1)})
    # the rows of every model of a multifidelity run: one stream from the study's seed
    X = design(high.distribution, max(rows) + 1, rule=study.analysis.rule,
               rng=spawn(study.seed, "design"))
    devs = [low.space.deviations(X[r]) for r in rows]
    engine = low.engine()
    engine.prepare()
    margins = engine.margins(engine.static_states(devs)[0])
    t0 = time.perf_counter()
    out = engine.run(devs)
    wall = time.perf_counter() - t0
    info = engine.last_run
    print(f"{len(rows)} trials of {STUDY.name} on {low.catenary.element_length:g} m elements "
          f"and a {low.dt * 1e3:g} ms step in one batch: {wall:.1f} s; unstable "
          f"{info.n_unstable}, diverged {info.n_diverged}, run by the exact solver "
          f"{info.n_exact} ({info.exact_s:.1f} s), failed "
          f"{int(np.isnan(out['nu']).sum())}")
    print("row    margin  exact?  nu (engine)  nu (exact solver, the study's mesh)")
    for j, r in enumerate(rows):
        ref = ""
        if r in args.rows and not args.no_exact:
            res = simulate(high.catenary, high.pantograph, speed_kmh=high.speed_kmh,
                           uplift_n=high.uplift_n, dt=high.dt,
                           deviations=high.space.deviations(X[r]))
            ref = f"{res.metrics['nu']:.6f}"
        print(f"{r:5d}  {margins[j]:6.3f}  {'yes' if margins[j] >= ARM_MARGIN_LIMIT else 'no':6s}"
              f"  {out['nu'][j]:.6f}     {ref}", flush=True)


if __name__ == "__main__":
    main()
