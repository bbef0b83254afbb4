"""The registration and messenger support models of the catenary file, side by side.

Prints the registration table of docs/validation.md (section 10): for each model, the static
elasticity of the contact wire at a support and at mid-span of a central span, and the
nominal outputs at the paper's speeds (section 6.3 uplift forces). Every variant keeps the
rest of models/catenary/benchmark.toml (the messenger free along the track unless the
variant says otherwise).

Usage: python benchmarks/fidelity_registration.py [--speeds 300,250,200] [--only NAMES]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from fidelity_steps import elasticity
from paper import UPLIFT_N

from uqcat.catenary.spec import vary
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]


def variants(cat):
    """name -> (description, catenary)."""
    return {
        "hinged": ("hinged bar 1 m (the file's registration)", cat),
        "hinged-0.3": ("hinged bar 0.3 m", vary(cat, steady_arm_length=0.3)),
        "spring-300": ("vertical spring 300 N/m, 1 kg",
                       vary(cat, steady_arm_kind="spring", steady_arm_stiffness=300.0)),
        "spring-2674": ("vertical spring 2674 N/m, 1 kg",
                        vary(cat, steady_arm_kind="spring", steady_arm_stiffness=2674.0)),
        "spring-1e4": ("vertical spring 1e4 N/m, 1 kg",
                       vary(cat, steady_arm_kind="spring", steady_arm_stiffness=1e4)),
        "messenger-held": ("hinged bar 1 m; messenger held along the track (before)",
                           vary(cat, messenger_along_track="fixed")),
        "messenger-spring": ("hinged bar; messenger on a 5e5 N/m vertical spring",
                             vary(cat, messenger_support="spring",
                                  messenger_support_stiffness=5e5)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speeds", default="300,250,200")
    ap.add_argument("--only", help="comma-separated variant names")
    args = ap.parse_args()
    # the registration variants are compared with the messenger sliding (the model file's
    # nominal since docs/validation.md, section 12; set here so the table stays that one)
    cat = vary(load_catenary(ROOT / "models/catenary/benchmark.toml"),
               messenger_along_track="free")
    panto = load_pantograph(ROOT / "models/pantograph/benchmark.toml")
    speeds = [int(s) for s in args.speeds.split(",")]
    chosen = args.only.split(",") if args.only else None
    print("| registration | e support [mm/N] | e mid-span [mm/N] | speed [km/h] | nu | "
          "F_mean [N] | F_max [N] | dz_max [mm] | t_cl [%] | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, (label, c) in variants(cat).items():
        if chosen and name not in chosen:
            continue
        e_s, e_m = elasticity(c)
        for v in speeds:
            t0 = time.perf_counter()
            m = simulate(c, panto, speed_kmh=v, uplift_n=UPLIFT_N[v]).metrics
            print(f"| {label} | {e_s:.3f} | {e_m:.3f} | {v} | {m['nu']:.4f} | "
                  f"{m['f_mean_n']:.1f} | {m['f_max_n']:.1f} | {m['dz_max_mm']:.2f} | "
                  f"{m['t_cl_percent']:.2f} | {time.perf_counter() - t0:.0f} |", flush=True)
    print("| Table 3 (the paper) | | | 300 | 0.2589 | (157.3) | 256.24 | 50.22 | 0 | |")


if __name__ == "__main__":
    main()
