"""Which installation errors spread nu: the one-type scenarios on a chosen messenger support.

Fact 3 of docs/validation.md (section 12): with the messenger held along the track, support
height errors barely move nu (S(nu) 0.0010 against 0.0042 for dropper length errors, 100
trials each, docs/reproduction.md), while the paper (sections 5.1 and 6.1) finds dropper
length and support height errors the most influential. This script runs scenario (a)
(dropper length, sigma 6.6 mm) and scenario (c) (support height, sigma 20 mm, common to both
wires) of "Stochastic Monte Carlo simulations of the pantograph-catenary dynamic interaction
to allow for uncertainties introduced during catenary installation" on the same seed with the
messenger held or sliding, and prints mean, S, the 95 % coverage interval and Lambda (Eq. 10)
of nu, dz_max and F_max per scenario, each S with its bootstrap standard error.

Usage: python benchmarks/fidelity_error_ranking.py [--trials 30] [--along-track free]
           [--jobs 2] [--seed 7] [--scenarios a,c] [--vary key=value ...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from uqcat.catenary.spec import vary
from uqcat.model.error_space import error_space
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.installed_catenary import InstalledCatenaryModel
from uqcat.uq.coverage import coverage_interval

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"(a) dropper length": {"dropper_length": 6.6e-3},
             "(c) support height": {"support_height": 0.02}}
SHOWN = ("nu", "dz_max_mm", "f_max_n")


def catenary(along_track: str, changes: dict[str, float | str]):
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    return vary(cat, messenger_along_track=along_track, **changes)


def trials(along_track: str, changes: dict, errors: dict,
           X: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
    """The exact outputs of the rows of ``X`` and their names (one BLAS thread)."""
    with threadpool_limits(1):
        model = InstalledCatenaryModel(
            catenary(along_track, changes),
            load_pantograph(ROOT / "models/pantograph/benchmark.toml"), errors,
            speed_kmh=300.0, uplift_n=168.47, solver="offline-online")
        return model(X), model.output_names


def parse_changes(items: list[str]) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--along-track", default="free", choices=("free", "fixed"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--vary", nargs="*", default=[], help="catenary changes, key=value")
    ap.add_argument("--scenarios", default="a,c", help="comma-separated letters of SCENARIOS")
    ap.add_argument("--out", help="store the samples in this .npz")
    args = ap.parse_args()
    changes = parse_changes(args.vary)
    cat = catenary(args.along_track, changes)
    rng = np.random.default_rng(args.seed)
    print(f"messenger along the track: {args.along_track}; changes {changes or 'none'}; "
          f"{args.trials} trials a scenario, seed {args.seed}")
    print("| scenario | output | mean | S | SE of S | 95 % interval | Lambda [%] |")
    print("|---|---|---|---|---|---|---|")
    stored = {}
    chosen = args.scenarios.split(",")
    for label, errors in SCENARIOS.items():
        if label[1] not in chosen:
            continue
        space = error_space(cat, errors)
        X = space.from_unit(rng.random((args.trials, space.n_inputs)))
        t0 = time.perf_counter()
        chunks = np.array_split(np.arange(args.trials), args.jobs * 3)
        parts = Parallel(n_jobs=args.jobs)(
            delayed(trials)(args.along_track, changes, errors, X[c]) for c in chunks)
        Y = np.concatenate([y for y, _ in parts])
        names = list(parts[0][1])
        stored[label] = Y
        boot = np.random.default_rng(0).integers(0, len(Y), (2000, len(Y)))
        for name in SHOWN:
            y = Y[:, names.index(name)]
            s = y.std(ddof=1)
            se = y[boot].std(axis=1, ddof=1).std()
            ci = coverage_interval(y, 0.95)
            print(f"| {label} | {name} | {y.mean():.4f} | {s:.4f} | {se:.4f} | "
                  f"[{ci.low:.4f}, {ci.high:.4f}] | {ci.lambda_pct:.1f} |",
                  flush=True)
        print(f"({label}: {time.perf_counter() - t0:.0f} s wall)", flush=True)
    if args.out:
        np.savez(args.out, **{k.split()[0].strip("()"): v for k, v in stored.items()})


if __name__ == "__main__":
    main()
