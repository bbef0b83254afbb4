"""The batched engine in single precision: time and outputs against float64.

The engine's time loop streams three arrays of the catenary's rows times the batch (the
solution ``Y``, ``K_eff u`` and the mass product's ``W``; 12 MB each for 64 trials on the
20-span benchmark) through memory every step, while the factor it reads is shared by the
batch. Held in float32 those arrays move half the bytes, the kernels still summing in
float64 (``float32``, numba compiles them again for the float32 arrays); with the factor,
the mass and the sums of the catenary's sweeps in float32 as well, a vector instruction
takes twice the trials (``float32-sums``). This script runs the same installed catenaries
of scenario (d) through the three, alternated in one process, and prints each variant's
time and how far its outputs move from float64's (docs/fast.md, "The state in float32",
"The sums in float32").

    python benchmarks/batched_float32.py [--spans 20] [--trials 64] [--rounds 1]
        [--element-length 1.2 --dt 2e-3]

The variants are the engine's ``state_dtype`` and ``sum_dtype``; the script switches one
engine between them, so all share the same Offline stage and statics code.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import uqcat.model.batched_engine as be
from uqcat.catenary.spec import vary
from uqcat.model.error_space import error_space
from uqcat.model.files import load_catenary, load_pantograph

ROOT = Path(__file__).resolve().parents[1]
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spans", type=int, default=20)
    ap.add_argument("--trials", type=int, default=64, help="one batch of this many")
    ap.add_argument("--rounds", type=int, default=1, help="alternations of the two")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--element-length", type=float, default=None,
                    help="the engine's element length [m] (the catenary's if omitted)")
    ap.add_argument("--dt", type=float, default=1e-3, help="the engine's time step [s]")
    args = ap.parse_args()

    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    if args.spans != 20:
        cat = vary(cat, n_spans=args.spans)
    if args.element_length is not None:
        cat = vary(cat, element_length=args.element_length)
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    engine = be.BatchedEngine.build(cat, panto, speed_kmh=300.0, uplift_n=168.47, dt=args.dt)
    space = error_space(cat, {"dropper_length": 6.6e-3, "support_height": 0.02})
    X = space.from_unit(np.random.default_rng(args.seed).random((args.trials,
                                                                  space.n_inputs)))
    devs = [space.deviations(x) for x in X]
    variants = {"float64": (np.float64, np.float64), "float32": (np.float32, np.float64),
                "float32-sums": (np.float32, np.float32)}
    # compile the float32 specialisations first (numba caches them)
    small_cat = vary(cat, n_spans=2)
    small = be.BatchedEngine.build(small_cat, panto, speed_kmh=300.0, uplift_n=168.47,
                                   state_dtype=np.float32)
    small_space = error_space(small_cat, {"dropper_length": 6.6e-3})
    for sums in (np.float64, np.float32):
        small.sum_dtype = np.dtype(sums)
        small.run([small_space.deviations(np.zeros(small_space.n_inputs))])
    out, times = {}, {k: [] for k in variants}
    for r in range(args.rounds):
        for name, (state, sums) in variants.items():
            engine.state_dtype, engine.sum_dtype = np.dtype(state), np.dtype(sums)
            t0 = time.perf_counter()
            out[name] = engine.run(devs, batch_size=args.trials)
            times[name].append(time.perf_counter() - t0)
            print(f"round {r}: {name} {times[name][-1]:.1f} s, "
                  f"{times[name][-1] / args.trials:.3f} s a trial", flush=True)
    best = {k: min(v) for k, v in times.items()}
    print(f"{args.trials} trials of scenario (d) on {args.spans} spans, {cat.element_length:g} m "
          f"elements and a {args.dt * 1e3:g} ms step, in one batch, against float64's time "
          f"(best of {args.rounds}): " + ", ".join(
              f"{k} {best[k] / best['float64']:.3f}" for k in variants if k != "float64"))
    for name in variants:
        if name == "float64":
            continue
        for k in ("nu", "dz_max_mm", "f_max_n", "f_std_n"):
            a, b = np.asarray(out["float64"][k]), np.asarray(out[name][k])
            print(f"{name} {k}: largest change {np.max(np.abs(b - a)):.3g}, median "
                  f"{np.median(np.abs(b - a)):.3g}, against a spread of "
                  f"{a.std(ddof=1):.3g} (correlation {np.corrcoef(a, b)[0, 1]:.7f})")


if __name__ == "__main__":
    main()
