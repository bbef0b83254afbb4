"""Regenerate ``tests/data/exact_outputs.json``: the exact solver's pinned outputs.

Runs the nominal 20-span benchmark at 300 km/h and three installed catenaries of scenario
(d) (dropper length and support height errors with the paper's sigmas, drawn from a fixed
seed) with the offline-online solver, and writes every output at full precision. Run it
only for a deliberate change of the model, and say why in the commit; the regression test
(``tests/integration/test_exact_regression.py``) holds the solver to these values at 1e-10.

Usage: python benchmarks/exact_outputs.py [--out tests/data/exact_outputs.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from paper import SCENARIOS, UPLIFT_N

from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.installed_catenary import InstalledCatenaryModel
from uqcat.model.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
ERRORS = SCENARIOS["d"][0]
SEED = 20261216


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=ROOT / "tests/data/exact_outputs.json")
    args = ap.parse_args()
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    model = InstalledCatenaryModel(cat, panto, errors=ERRORS, speed_kmh=300,
                                   uplift_n=UPLIFT_N[300.0])
    X = model.space.from_unit(np.random.default_rng(SEED).random((3, model.space.n_inputs)))
    t0 = time.perf_counter()
    nominal = simulate(cat, panto, speed_kmh=300, uplift_n=UPLIFT_N[300.0])
    print(f"nominal {time.perf_counter() - t0:.1f} s", flush=True)
    data = {"errors": ERRORS, "seed": SEED,
            "nominal": {k: float(v) for k, v in nominal.metrics.items()}, "installed": []}
    for x in X:
        t0 = time.perf_counter()
        out = model.evaluate_one(x)
        print(f"trial {time.perf_counter() - t0:.1f} s", flush=True)
        data["installed"].append({"x": x.tolist(),
                                  "outputs": {k: float(v) for k, v in out.items()}})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
