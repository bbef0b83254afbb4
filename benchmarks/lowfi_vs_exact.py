"""The batched low-fidelity engine against the exact Offline/Online solver, side by side.

Scenario (d) of "Stochastic Monte Carlo simulations of the pantograph-catenary dynamic
interaction to allow for uncertainties introduced during catenary installation" (the
``combined`` study's errors: dropper length sigma 6.6 mm, support height sigma 20 mm, 300
km/h, F_up 168.47 N; or another scenario the engine represents, (a), (c) or (c'), or another
speed of section 6.3 with its F_up) on the same random installed catenaries with both
solvers, in one run: the exact trials in a worker process
(one core, one trial after the other, as a study runs them), the batched engine
(:class:`uqcat.model.batched_engine.BatchedEngine`) in this process at the same time.
Prints, per output, the correlation of the two samples, the largest and median differences,
and the cost per trial of each side (wall and CPU time, the batched side's set-up and
statics included) and their ratio.

Usage::

    python benchmarks/lowfi_vs_exact.py [--trials 100] [--n-spans 20] [--seed 2024]
        [--batch-size 64] [--statics newton] [--no-corrections]
        [--element-length M] [--dt S] [--speed-kmh 300] [--scenario d]
        [--exact-store FILE ...] [--timed 4] [--exact-only [--reverse]]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from paper import SCENARIOS, UPLIFT_N

from uqcat.catenary.spec import vary
from uqcat.model.error_space import OUTPUTS, error_space
from uqcat.model.files import load_catenary, load_pantograph
from uqcat.model.installed_catenary import InstalledCatenaryModel

ROOT = Path(__file__).resolve().parents[1]
# the targets of the issue: correlation with the exact solver, and the cost ratio
TARGETS = {"nu": 0.995, "dz_max_mm": 0.99, "f_max_n": 0.99}
COST_RATIO = 1.0 / 8.0


def load(n_spans: int):
    cat = load_catenary(ROOT / "models/catenary/benchmark.toml")
    if n_spans != cat.layout.n_spans:
        cat = vary(cat, n_spans=n_spans)
    return cat, load_pantograph(ROOT / "models/pantograph/benchmark.toml")


def design(catenary, n: int, seed: int, scenario: str = "d") -> np.ndarray:
    errors, mode = SCENARIOS[scenario]
    space = error_space(catenary, errors, support_mode=mode)
    return space.from_unit(np.random.default_rng(seed).random((n, space.n_inputs)))


def exact_side(n_spans: int, X: np.ndarray, todo: np.ndarray | None = None,
               store: Path | None = None, speed_kmh: float = 300.0,
               scenario: str = "d") -> dict:
    """Exact trials one after the other (worker process); outputs and per-trial costs.

    Only the rows ``todo`` (all by default) are computed; with ``store``, every finished
    trial is written there at once (``X``, ``Y``, ``wall``, ``cpu``, ``done``), so that an
    interrupted run loses nothing.
    """
    from threadpoolctl import threadpool_limits

    cat, panto = load(n_spans)
    errors, mode = SCENARIOS[scenario]
    model = InstalledCatenaryModel(cat, panto, errors, support_mode=mode, speed_kmh=speed_kmh,
                                   uplift_n=UPLIFT_N[speed_kmh], solver="offline-online")
    model.nominal_outputs()  # the nominal form-finding, shared by the trials as in a study
    old = _read_store(store, X, speed_kmh, scenario) if store and store.exists() else None
    Y, wall, cpu, done = (old if old else (np.full((len(X), len(OUTPUTS)), np.nan),
                                           np.zeros(len(X)), np.zeros(len(X)),
                                           np.zeros(len(X), dtype=bool)))
    todo = np.arange(len(X)) if todo is None else todo
    with threadpool_limits(limits=1):
        for n, i in enumerate(todo):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                Y[i] = model(X[i][None, :])[0]
            except Exception as exc:  # a failed trial is a result (NaN), reported below
                print(f"  exact trial {i} failed: {type(exc).__name__}: {exc}", flush=True)
            wall[i], cpu[i] = time.perf_counter() - t0, time.process_time() - c0
            done[i] = True
            if store:
                np.savez(store, X=X, Y=Y, wall=wall, cpu=cpu, done=done, speed_kmh=speed_kmh,
                         scenario=scenario)
            if (n + 1) % 10 == 0:
                print(f"  exact: {n + 1}/{len(todo)} trials, {np.mean(wall[todo[: n + 1]]):.2f} "
                      f"s wall, {np.mean(cpu[todo[: n + 1]]):.2f} s CPU a trial", flush=True)
    return {"Y": Y, "wall": wall, "cpu": cpu, "done": done}


def _merged_store(stores: list[Path], X: np.ndarray, speed_kmh: float, scenario: str):
    """The exact trials of several stores of the same design, speed and scenario, or None."""
    merged = None
    for store in stores:
        part = _read_store(store, X, speed_kmh, scenario)
        if part is None:
            continue
        if merged is None:
            merged = part
            continue
        new = part[3] & ~merged[3]
        for a, b in zip(merged, part, strict=True):
            a[new] = b[new]
    return merged


def _read_store(store: Path, X: np.ndarray, speed_kmh: float, scenario: str):
    """The stored exact trials of the same design, speed and scenario, or None."""
    if not store.exists():
        return None
    with np.load(store) as z:
        if z["X"].shape != X.shape or not np.array_equal(z["X"], X):
            raise SystemExit(f"{store}: holds another design (other seed, trials or spans)")
        stored = float(z["speed_kmh"]) if "speed_kmh" in z.files else 300.0  # older stores
        if stored != speed_kmh:
            raise SystemExit(f"{store}: holds trials at {stored:g} km/h, not {speed_kmh:g}")
        held = str(z["scenario"]) if "scenario" in z.files else "d"  # older stores
        if held != scenario:
            raise SystemExit(f"{store}: holds trials of scenario ({held}), not ({scenario})")
        return z["Y"].copy(), z["wall"].copy(), z["cpu"].copy(), z["done"].copy()


def batched_side(n_spans: int, X: np.ndarray, *, batch_size: int, statics: str,
                 corrections: bool, element_length: float | None = None,
                 dt: float = 1e-3, speed_kmh: float = 300.0, scenario: str = "d") -> dict:
    """The batched engine on the same installed catenaries (with ``element_length`` [m],
    on a mesh of its own, and a step of ``dt`` [s]); outputs and costs."""
    from threadpoolctl import threadpool_limits

    from uqcat.model.batched_engine import BatchedEngine
    from uqcat.model.simulation import nominal_state

    cat, panto = load(n_spans)
    if element_length is not None:
        cat = vary(cat, element_length=element_length)
    errors, mode = SCENARIOS[scenario]
    space = error_space(cat, errors, support_mode=mode)
    if space.names != error_space(load(n_spans)[0], errors, support_mode=mode).names:
        raise SystemExit(f"--element-length {element_length}: the mesh changes the error space")
    nominal_state(cat)  # the nominal form-finding, as on the exact side (not counted)
    with threadpool_limits(limits=1):
        t0, c0 = time.perf_counter(), time.process_time()
        engine = BatchedEngine.build(cat, panto, speed_kmh=speed_kmh,
                                     uplift_n=UPLIFT_N[speed_kmh],
                                     statics=statics, corrections=corrections,
                                     batch_size=batch_size, dt=dt)
        if statics != "exact":
            engine.static_states([space.deviations(X[0])])  # the sensitivities, in set-up
        setup_wall, setup_cpu = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        out = engine.run([space.deviations(x) for x in X])
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"Y": np.column_stack([out[n] for n in OUTPUTS]), "setup_wall": setup_wall,
            "setup_cpu": setup_cpu, "wall": wall, "cpu": cpu, "run": engine.last_run}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--n-spans", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--statics", default="newton")
    ap.add_argument("--no-corrections", action="store_true")
    ap.add_argument("--element-length", type=float, default=None,
                    help="the batched side's element length [m] (the model file's if omitted)")
    ap.add_argument("--dt", type=float, default=1e-3, help="the batched side's time step [s]")
    ap.add_argument("--speed-kmh", type=float, default=300.0, choices=sorted(UPLIFT_N),
                    help="the train speed [km/h], with the paper's F_up at it")
    ap.add_argument("--scenario", default="d", choices=[k for k in SCENARIOS if k != "b"],
                    help="the errors of section 6.1 ((b) moves droppers, which the engine "
                    "cannot)")
    ap.add_argument("--save", type=Path, default=None, help="write both samples to this .npz")
    ap.add_argument("--exact-store", type=Path, default=None, nargs="+",
                    help="keep the exact trials here (.npz); a rerun computes only the missing "
                    "ones, and re-times --timed fresh exact trials in this run for the ratio")
    ap.add_argument("--timed", type=int, default=4,
                    help="with --exact-store: exact trials re-run in this run for the cost")
    ap.add_argument("--exact-only", action="store_true",
                    help="only fill --exact-store (the first file given)")
    ap.add_argument("--reverse", action="store_true",
                    help="with --exact-only: from the last trial backwards (a second worker)")
    args = ap.parse_args()

    cat, _ = load(args.n_spans)
    sc = args.scenario
    X = design(cat, args.trials, args.seed, sc)
    speed = args.speed_kmh
    print(f"{args.trials} installed catenaries of scenario ({sc}), {args.n_spans} spans, "
          f"{speed:g} km/h, F_up {UPLIFT_N[speed]} N, seed {args.seed}; batched: batch "
          f"{args.batch_size}, statics {args.statics!r}, corrections "
          f"{not args.no_corrections}, elements {args.element_length or 'of the model file'} m, "
          f"step {args.dt} s", flush=True)
    if args.exact_only:
        if not args.exact_store:
            raise SystemExit("--exact-only needs --exact-store")
        old = _merged_store(args.exact_store, X, speed, sc)
        todo = np.arange(len(X)) if old is None else np.flatnonzero(~old[3])
        exact_side(args.n_spans, X, todo[::-1] if args.reverse else todo, args.exact_store[0],
                   speed, sc)
        return
    todo = None
    stored = None
    if args.exact_store:
        stored = _merged_store(args.exact_store, X, speed, sc)
        if stored is not None:
            missing = np.flatnonzero(~stored[3])
            # the cost is measured in this run: a few stored trials are re-run beside the
            # batched engine, plus any missing ones
            todo = np.unique(np.concatenate([missing, np.arange(min(args.timed, len(X)))]))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=1) as pool:
        fut = pool.submit(exact_side, args.n_spans, X, todo, None, speed, sc)
        b = batched_side(args.n_spans, X, batch_size=args.batch_size, statics=args.statics,
                         corrections=not args.no_corrections,
                         element_length=args.element_length, dt=args.dt, speed_kmh=speed,
                         scenario=sc)
        print(f"  batched side done after {time.perf_counter() - t0:.0f} s", flush=True)
        e = fut.result()
    print(f"both sides done after {time.perf_counter() - t0:.0f} s\n")
    if stored is not None:
        fresh = todo
        Y = stored[0].copy()
        Y[fresh] = e["Y"][fresh]
        if not np.allclose(stored[0][fresh][stored[3][fresh]], e["Y"][fresh][stored[3][fresh]],
                           rtol=1e-9, atol=1e-12, equal_nan=True):
            print("warning: the re-run exact trials differ from the stored ones")
        e = {"Y": Y, "wall": e["wall"][fresh], "cpu": e["cpu"][fresh]}
        print(f"exact outputs: {len(X)} trials from {args.exact_store}, the cost from "
              f"{len(fresh)} of them re-run in this run")
    if args.save:
        np.savez(args.save, X=X, exact=e["Y"], batched=b["Y"], names=np.array(OUTPUTS))

    ok = np.all(np.isfinite(e["Y"]), axis=1) & np.all(np.isfinite(b["Y"]), axis=1)
    print(f"trials compared: {ok.sum()} of {len(X)}")
    print(f"{'output':20s} {'corr':>8s} {'target':>7s} {'max |d|':>10s} {'median |d|':>11s} "
          f"{'mean d':>10s} {'std exact':>10s}")
    col = {n: j for j, n in enumerate(OUTPUTS)}
    for name in ("nu", "dz_max_mm", "f_max_n", "t_cl_percent", "f_mean_n", "f_std_n",
                 "ss_max_permille", "dss_max_permille", "cw_height_std_mm",
                 "cw_height_maxdev_mm"):
        ye, yb = e["Y"][ok, col[name]], b["Y"][ok, col[name]]
        d = yb - ye
        rho = (np.corrcoef(ye, yb)[0, 1] if np.std(ye) > 0 and np.std(yb) > 0 else float("nan"))
        tgt = f"{TARGETS[name]:.3f}" if name in TARGETS else ""
        mark = ("" if name not in TARGETS else (" met" if rho >= TARGETS[name] else " NOT met"))
        print(f"{name:20s} {rho:8.5f} {tgt:>7s} {np.max(np.abs(d)):10.3e} "
              f"{np.median(np.abs(d)):11.3e} {np.mean(d):10.3e} {np.std(ye, ddof=1):10.3e}"
              f"{mark}")
    n = len(X)
    run = b["run"]
    print("\ncost per trial [s]            wall      CPU")
    print(f"exact                      {np.mean(e['wall']):7.3f}  {np.mean(e['cpu']):7.3f}")
    bw = (b["setup_wall"] + b["wall"]) / n
    bc = (b["setup_cpu"] + b["cpu"]) / n
    print(f"batched, all included      {bw:7.3f}  {bc:7.3f}")
    print(f"  set-up (once)            {b['setup_wall'] / n:7.3f}  {b['setup_cpu'] / n:7.3f}"
          f"   ({b['setup_wall']:.1f} s wall in all)")
    print(f"  statics                  {run.statics_s / n:7.3f}")
    print(f"  dynamics                 {run.dynamics_s / n:7.3f}   "
          f"({run.dynamics_s / n / run.n_steps * 1e3:.4f} ms a trial and step)")
    print(f"  outputs                  {run.metrics_s / n:7.3f}")
    for kind, ex, ba in (("wall", np.mean(e["wall"]), bw), ("CPU", np.mean(e["cpu"]), bc)):
        r = ba / ex
        print(f"cost ratio ({kind}): {r:.4f} = 1/{1 / r:.1f} "
              f"(target <= 1/8: {'met' if r <= COST_RATIO else 'NOT met'})")


if __name__ == "__main__":
    main()
