"""Nominal benchmark against the paper's Table 3, sensitivity to uncertain data, convergence.

Prints the tables of docs/validation.md, measured in one run:

1. the nominal benchmark at 300, 250 and 200 km/h (uplift forces of the paper, section 6.3)
   against Table 3 (300 km/h) and the mean force of Eq. 9;
2. the sensitivity of the nominal outputs to each uncertain input of benchmark-data.md;
3. convergence of nu, dz_max and F_max against element length and time step.

Usage: python benchmarks/validate_nominal.py [--quick] [--only nominal,sensitivity,convergence]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from paper import UPLIFT_N

from uqcat.catenary.spec import vary
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.simulation import simulate, target_mean_force

ROOT = Path(__file__).resolve().parents[1]
TABLE3 = {"nu": 0.2589, "t_cl_percent": 0.0, "dz_max_mm": 50.22, "f_max_n": 256.24,
          "ss_max_permille": 0.0, "dss_max_permille": 0.0}
KEYS = ("nu", "f_mean_n", "dz_max_mm", "f_max_n", "t_cl_percent", "ss_max_permille")


def row(label: str, m: dict[str, float], extra: str = "") -> str:
    return (f"| {label} | {m['nu']:.4f} | {m['f_mean_n']:.1f} | {m['dz_max_mm']:.2f} | "
            f"{m['f_max_n']:.1f} | {m['t_cl_percent']:.2f} | {m['ss_max_permille']:.2f} |{extra}")


def header(first: str, extra: str = "") -> str:
    return (f"| {first} | nu | F_mean [N] | dz_max [mm] | F_max [N] | t_cl [%] | "
            f"ss_max [per mille] |{extra}\n|" + "---|" * (7 + extra.count("|")))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default="nominal,sensitivity,convergence")
    args = ap.parse_args()
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    parts = args.only.split(",")

    if "nominal" in parts:
        print("## Nominal benchmark\n")
        print(header("speed", " target mean (Eq. 9) [N] | wall [s] |"))
        for v in (300, 250, 200):
            r = simulate(cat, panto, speed_kmh=v, uplift_n=UPLIFT_N[v])
            print(row(f"{v} km/h", r.metrics,
                      f" {target_mean_force(v):.1f} | {r.wall_s:.1f} |"))
        print(row("Table 3, 300 km/h", {**TABLE3, "f_mean_n": target_mean_force(300)}))
        print()

    if "sensitivity" in parts:
        print("## Sensitivity of the nominal outputs (300 km/h, 168.47 N)\n")
        print(header("variant"))
        variants = {
            "nominal (file)": (cat, panto),
            "contact wire tension 22 kN": (vary(cat, contact_tension=22000.0), panto),
            "pre-sag 55 mm": (vary(cat, presag=0.055), panto),
            "pre-sag 20 mm": (vary(cat, presag=0.020), panto),
            "pantograph c1 = 0": (cat, dataclasses.replace(
                panto, pantograph=dataclasses.replace(panto.pantograph, c=(0.0, 0.0, 0.0)))),
            "steady-arm mass 2 kg": (vary(cat, steady_arm_mass=2.0), panto),
            "steady-arm mass 0.5 kg": (vary(cat, steady_arm_mass=0.5), panto),
            "messenger support spring 5e5 N/m": (vary(cat, messenger_support="spring"), panto),
            "steady arm 0.3 m long (stiffer)": (vary(cat, steady_arm_length=0.3), panto),
        }
        for label, (c, p) in variants.items():
            r = simulate(c, p, speed_kmh=300, uplift_n=168.47)
            print(row(label, r.metrics))
        print()

    if "convergence" in parts:
        print("## Convergence (300 km/h): element length and time step\n")
        print(header("element length, dt", " free dofs | wall [s] |"))
        for el, dt in ((2.4, 1e-3), (1.2, 1e-3), (0.6, 1e-3), (0.3, 1e-3),
                       (1.2, 2e-3), (1.2, 0.5e-3)):
            t0 = time.perf_counter()
            r = simulate(vary(cat, element_length=el), panto, speed_kmh=300, uplift_n=168.47,
                         dt=dt)
            print(row(f"{el} m, {dt * 1e3:g} ms", r.metrics,
                      f" {r.system.n_dofs} | {time.perf_counter() - t0:.1f} |"))


if __name__ == "__main__":
    main()
