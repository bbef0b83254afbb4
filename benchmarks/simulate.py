"""One nominal benchmark run against its floor, and against the direct integrator.

Prints, from one process on the 20-span benchmark at 300 km/h (1 ms):

- the wall time of ``--repeat`` runs of ``uqcat.simulate`` (offline-online) and the stages
  of the last;
- the floor: ``n_steps`` back-substitutions of the run's own ``K_eff`` with LAPACK's
  ``dpbtrs``, timed alone in the same process right after each run, and the ratios run /
  floor and Online loop / floor of each run with its own floor (the machine's speed drifts
  between minutes), and their median;
- the breakdown of the Online loop: the compiled banded solve (by blocks) alone, the
  history (``K_eff u`` carried from the last step and one mass product) fused with the
  forward pass plus the backward pass, and the rest of the loop (observation, active-set
  solve, superposition, advance, record), each as ``n_steps`` repetitions timed alone;
- with ``--direct``: the direct integrator's wall time, the ratio direct / offline-online
  and their largest contact-force difference relative to the largest force.

The compiled kernels are loaded (or compiled) once before the run; that one-off cost per
process is printed apart.

Usage: python benchmarks/simulate.py [--spans N] [--repeat N] [--direct]
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from uqcat.catenary.spec import vary
from uqcat.dynamics.coupled import build_coupled
from uqcat.dynamics.kernels import block_backward, block_solve, history_forward
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]


def warm_up(panto) -> float:
    """Load or compile the kernels on a 3-span catenary; returns the wall time [s]."""
    t0 = time.perf_counter()
    small = vary(load_catenary(ROOT / "models/catenary/benchmark.toml"), n_spans=3,
                 element_length=2.4)
    simulate(small, panto, speed_kmh=300, uplift_n=168.47, dt=4e-3)
    return time.perf_counter() - t0


def repeat(n: int, fn) -> float:
    """Wall time of ``n`` calls of ``fn()`` [s]."""
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spans", type=int, default=20)
    ap.add_argument("--direct", action="store_true", help="also run the direct integrator")
    ap.add_argument("--repeat", type=int, default=2,
                    help="runs, each with the floor measured after it (default 2)")
    args = ap.parse_args()
    cat = vary(load_catenary(ROOT / "models/catenary/benchmark.toml"), n_spans=args.spans)
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    t_warm = warm_up(panto)

    # each run is followed at once by its floor: n_steps LAPACK back-substitutions of its
    # own K_eff, alone (the machine's speed drifts between minutes; a ratio is taken from
    # a run and the floor measured next to it)
    pairs = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        run = simulate(cat, panto, speed_kmh=300, uplift_n=168.47)
        wall = time.perf_counter() - t0
        tr = run.trajectory
        n_steps = tr.n_steps
        shifted = dataclasses.replace(
            run.system,
            reference_height=run.system.reference_height + panto.reference_offset(168.47),
        )
        with threadpool_limits(limits=1, user_api="blas"):
            model = build_coupled(shifted, panto.pantograph, dt=1e-3, uplift=168.47,
                                  contact_stiffness=panto.contact_stiffness)
            fac = model.factor
            rng = np.random.default_rng(0)
            b = rng.standard_normal(model.N)
            floor = repeat(n_steps, lambda fac=fac, b=b: fac.solve(b))
        pairs.append((wall, tr.loop_s, floor))
    outside = wall - tr.loop_s

    with threadpool_limits(limits=1, user_api="blas"):
        U = model.blocks
        x = np.empty_like(b)

        def band() -> None:
            # from the same right-hand side every time: solving in place again and again
            # would shrink x by K_eff's scale each time into subnormal numbers, whose
            # arithmetic is many times slower
            x[:] = b
            block_solve(U, x)

        t_band = repeat(n_steps, band)
        N = model.N
        state = rng.standard_normal(2 * N)
        extra = np.zeros(N)
        y = np.empty(N)
        H = model.H
        tied = model.tied_history
        r0 = model.keff_product(state[:N])
        r = np.empty(N)

        def history_and_solve() -> None:
            r[:] = r0
            # without the Newmark advance the loop fuses with it (that stays in the rest)
            history_forward(*tied.m_csr, *tied.tail_csr, tied.keff, tied.mass,
                            model.coef.dt, tied.reach, False, state, r, extra, U.start, U.lo,
                            U.fptr, U.fwd, U.inv, y)
            block_backward(U.start, U.hi, U.bptr, U.bwd, U.inv, y)

        t_hist = repeat(n_steps, history_and_solve) - t_band
        t_csr = repeat(n_steps, lambda: H @ state)

    m_nnz = len(tied.m_csr[2])
    print(f"{args.spans} spans, {model.N} dofs, half bandwidth {fac.kd}, {n_steps} steps, "
          f"H nnz {H.nnz} ({H.nnz / model.N:.1f} a row), M {m_nnz / model.n:.1f} a row; "
          "factor by blocks of six columns "
          f"{(U.fwd.size + U.bwd.size) / (2 * fac.kd * model.N):.0%} of the band")
    print(f"kernels loaded/compiled once per process: {t_warm:.2f} s")
    print()
    for k, (w, loop, fl) in enumerate(pairs, 1):
        print(f"run {k} (uqcat.simulate, offline-online): {w:7.2f} s, Online loop "
              f"{loop:6.2f} s; floor after it ({n_steps} dpbtrs of the run's K_eff): "
              f"{fl:6.2f} s ({1e3 * fl / n_steps:.3f} ms each)")
        print(f"  ratio run / floor: {w / fl:.2f}; ratio Online loop / floor: {loop / fl:.2f}")
    loops = [loop / fl for _, loop, fl in pairs]
    print(f"ratio Online loop / floor, median of {len(pairs)} runs: {np.median(loops):.2f}")
    print()
    print(f"the parts below are timed after the last run, each as {n_steps} repetitions")
    print("| part | time [s] | per step [ms] |")
    print("|---|---|---|")
    rows = [
        ("Online loop", tr.loop_s),
        ("  back-substitution (compiled, blocks of six, forward + backward)", t_band),
        ("  history H @ [u; v] (K_eff u_n carried, one M product), fused with the forward "
         "pass", t_hist),
        ("  the rest (observe, active set, superposition, advance (fused with the next "
         "forward pass), record)",
         tr.loop_s - t_band - t_hist),
        ("outside the Online loop", outside),
        ("  form-finding (nominal statics)", run.timings.get("static_s", 0.0)),
        ("  linearisation", run.timings.get("linearise_s", 0.0)),
        ("  coupled matrices, factorisations, schedule, static start", tr.setup_s),
        ("  Offline stage", tr.offline_s),
        ("  outputs", run.timings.get("metrics_s", 0.0)),
    ]
    for label, t in rows:
        print(f"| {label} | {t:.2f} | {1e3 * t / n_steps:.3f} |")
    print(f"(for comparison: the scipy CSR product H @ [u; v] alone, {t_csr:.2f} s)")
    print(f"nu {run.metrics['nu']:.6f}, offline {tr.offline_bytes / 2**20:.1f} MiB")

    if args.direct:
        t0 = time.perf_counter()
        di = simulate(cat, panto, speed_kmh=300, uplift_n=168.47, solver="direct")
        t_di = time.perf_counter() - t0
        fo, fd = tr.contact_force, di.trajectory.contact_force
        print(f"direct {t_di:.2f} s; ratio direct / offline-online {t_di / wall:.2f}; "
              f"largest |F_oo - F_direct| / max|F| "
              f"{np.max(np.abs(fo - fd)) / np.max(np.abs(fd)):.2e}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory of this process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
