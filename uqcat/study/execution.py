"""Carrying a study out: the designs, the ledgers, the nominal and spectra runs."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cost import runs_per_point
from .definition import Point, Study, StudyError
from .summary import _jsonable, summarize, write_outputs


@dataclass
class StudyRun:
    """What :func:`run_study` did: where, how long, and how many trials failed."""

    out: Path
    summary: dict[str, Any]
    wall_s: float
    n_trials: int
    n_failed: int
    interrupted: bool = False


class RunFailed(RuntimeError):
    """A study could not produce its results (no successful trial, nominal run failed...)."""


def ledger_path(out: Path, point: int, part: str) -> Path:
    return out / f"ledger-p{point:03d}-{part}.sqlite"


def _set_meta(path: Path, key: str, value: Any) -> None:
    """Store an extra JSON value in a ledger (e.g. the nominal outputs)."""
    from ..store import annotate_ledger

    annotate_ledger(path, key, json.dumps(_jsonable(value), allow_nan=False))


def _ledger(study: Study, path: Path, point: Point, part: str, model: Any) -> Any:
    from ..runner import check_model
    from ..store import Ledger

    inputs, outputs = check_model(model)
    definition = {"study": study.definition(), "point": point.index, "part": part,
                  "values": point.values()}
    return Ledger(path, definition=definition, seed=study.seed, input_names=inputs,
                  output_names=outputs)


def _design(study: Study, model: Any, part: str) -> tuple[np.ndarray, Any]:
    """The design of a part (drawn from the study seed; the same at every point)."""
    from ..uq.sampling import design, spawn
    from ..uq.sobol import sobol_design

    a = study.analysis
    dist = model.distribution
    if part in ("mc", "pce"):
        return design(dist, int(a.trials), rule=a.rule,  # type: ignore[arg-type]
                      rng=spawn(study.seed, "design")), None
    if part == "mflo":  # the coarse model on the first M rows of the same design stream
        return design(dist, int(a.multifidelity["trials"]), rule=a.rule,  # type: ignore[index]
                      rng=spawn(study.seed, "design")), None
    if part.startswith(("sobol-", "sobollo-")):  # sobollo: the cheap model, M base samples
        grouping = part.split("-", 1)[1]
        n_base = a.samples if part.startswith("sobol-") else a.multifidelity["samples"]  # type: ignore[index]
        if grouping == "inputs":
            groups = None
        elif grouping == "table":
            groups = a.group_table
        else:
            groups = model.space.group_names(grouping)
        return sobol_design(dist, int(n_base), groups=groups,  # type: ignore[arg-type]
                            names=model.input_names, calc_second_order=a.second_order,
                            rng=spawn(study.seed, f"sobol/design/{grouping}"))
    if part == "msets":
        m = a.msets
        gen = spawn(study.seed, "msets")
        blocks = [design(dist, int(s), rule="random", rng=gen)
                  for s in m["trials"] for _ in range(m["sets"])]  # type: ignore[index]
        return np.vstack(blocks), None
    raise ValueError(f"unknown part {part!r}")


def _sequential_design(study: Study, model: Any, n: int) -> np.ndarray:
    """The first ``n`` rows of the sequential stream (a prefix of one long random stream)."""
    from ..uq.sampling import spawn, unit_design

    U = unit_design(n, len(model.input_names), rule="random", rng=spawn(study.seed, "design"))
    from ..uq.sampling import unit_to_distribution

    return unit_to_distribution(model.distribution, U)


def _spectrum_run(catenary: Any, pantograph: Any, kw: dict[str, Any], deviations: Any,
                  max_hz: float = 30.0) -> dict[str, Any]:
    """One run for the report's spectra: outputs, and the amplitude spectrum of the 20 Hz
    filtered contact force in the measurement window up to ``max_hz``. A failed installed
    trial is returned as its reason (the runner records it too); a failed nominal run
    raises."""
    from ..metrics import force_spectrum, lowpass, window_mask
    from ..simulation import measurement_window, simulate, static_geometry

    try:
        res = simulate(catenary, pantograph, deviations=deviations, **kw)
    except Exception as exc:
        if deviations is None:
            raise
        return {"error": f"{type(exc).__name__}: {exc}"}
    traj = res.trajectory
    x_lo, x_hi, _ = measurement_window(catenary)
    f = lowpass(traj.contact_force, kw["dt"])
    freq, amp = force_spectrum(f[window_mask(traj.x, (x_lo, x_hi))], kw["dt"])
    keep = freq <= max_hz
    out: dict[str, Any] = {"frequency_hz": freq[keep], "amplitude": amp[keep]}
    if deviations is None:
        out["outputs"] = {**res.metrics, **static_geometry(res.static, res.static)}
    return out


def _spectra(study: Study, point: Point, model: Any, X: np.ndarray, n_trials: int,
             **execution: Any) -> dict[str, Any]:
    """Amplitude spectra of the 20 Hz filtered contact force in the measurement window, for
    the nominal catenary and the first ``n_trials`` trials, and the nominal outputs; the runs
    go to the study's backend (``execution``: workers, backend, scheduler)."""
    from ..runner import map_calls
    from ..simulation import measurement_window

    cat = study.catenary_at(point)
    kw = {"speed_kmh": point.speed_kmh, "uplift_n": point.uplift_n,
          "solver": study.model.solver, "dt": study.model.dt_s}
    calls = [(cat, study._pantograph, kw, None)]
    calls += [(cat, study._pantograph, kw, model.space.deviations(x)) for x in X[:n_trials]]
    nominal, *runs = map_calls(_spectrum_run, calls, **execution)
    freq = nominal["frequency_hz"]
    trials = []
    for run in runs:
        if "error" in run:
            trials.append({"error": run["error"]})
        else:
            trials.append({"amplitude": run["amplitude"][:freq.size].tolist()})
    return {"nominal": nominal["outputs"], "spectra": {
        "frequency_hz": freq.tolist(), "nominal": nominal["amplitude"].tolist(),
        "trials": trials,
        "span_pass_hz": point.speed_kmh / 3.6 / cat.layout.span_length,  # type: ignore[operator]
        "span_length_m": cat.layout.span_length,
        "window_m": list(measurement_window(cat)[:2]),
        "filter_hz": 20.0}}


def run_study(
    study: Study,
    out: str | os.PathLike[str] | None = None,
    *,
    workers: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    retry_failed: bool = False,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> StudyRun:
    """Run a study: every sweep point and part into its ledger, then the summary and files.

    Parameters
    ----------
    study : Study
    out : path-like, optional
        Results folder (default ``results/<study name>``).
    workers, backend, scheduler : optional
        Override the study's ``[execution]``.
    resume : bool
        Continue a run whose ledgers are in ``out``; without it a folder holding trials is
        an error.
    retry_failed : bool
        With ``resume``: forget the trials recorded as failed, so that they run again (after
        a fix, say).
    progress : bool
        Progress bars on stderr.
    log : callable, optional
        Receives one line per stage.

    Raises
    ------
    StudyError
        When ``out`` already holds trials and ``resume`` is false.
    uqcat.runner.TrialsInterrupted
        On Ctrl-C (SIGINT or SIGTERM); the finished chunks are in the ledgers.
    RunFailed
        When a point has no successful trial or its nominal run fails.
    """
    from ..runner import run_trials

    say = log or (lambda s: None)
    out_dir = Path(out) if out is not None else Path("results") / study.name
    out_dir.mkdir(parents=True, exist_ok=True)
    existing = sorted(out_dir.glob("ledger-p*.sqlite"))
    if existing and not resume:
        from ..store import read_ledger

        if any(read_ledger(p).n_trials for p in existing):
            raise StudyError(f"{out_dir}: already holds the trials of a run; pass --resume "
                             "to continue it or choose another --out")
    ex = dict(study.execution)
    workers = workers or ex["workers"]
    backend = backend or ex["backend"]
    scheduler = scheduler or ex["scheduler"]
    t0 = time.perf_counter()
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        previous = None
    try:
        for point in study.points:
            model = study.build_model(point)
            parts = [p for p in runs_per_point(study) if p not in ("nominal", "spectra")]
            for part in parts:
                low = part == "mflo" or part.startswith("sobollo-")
                part_model = study.build_model(point, fidelity="low") if low else model
                path = ledger_path(out_dir, point.index, part)
                led = _ledger(study, path, point, part, part_model)
                if retry_failed and (n := led.forget_failed()):
                    say(f"point {point.index + 1}: {n} failed trial(s) of {part} to retry")
                try:
                    say(f"point {point.index + 1}/{len(study.points)} ({point.label()}): {part}")
                    common = dict(workers=workers, backend=backend, scheduler=scheduler,
                                  chunk_size=ex["chunk_size"], ledger=led, resume=True,
                                  progress=progress)
                    if part == "sequential":
                        _run_sequential(study, model, run_trials, common)
                    else:
                        X, _ = _design(study, part_model, part)
                        run_trials(part_model, X, **common)
                finally:
                    led.close()
            if study.is_catenary:
                main = ledger_path(out_dir, point.index, parts[0])
                from ..store import read_ledger

                meta = read_ledger(main).metadata
                side = out_dir / f"spectra-p{point.index:03d}.json"
                if "nominal_outputs" not in meta or not side.exists():
                    say(f"point {point.index + 1}: nominal run and spectra")
                    data = read_ledger(main)
                    X = data.X[data.status == "ok"]
                    try:
                        extra = _spectra(study, point, model, X,
                                         study.report["spectra_trials"], workers=workers,
                                         backend=backend, scheduler=scheduler)
                    except ValueError:
                        raise
                    except Exception as exc:
                        raise RunFailed(f"point {point.index + 1} ({point.label()}): the "
                                        f"nominal run failed: {type(exc).__name__}: "
                                        f"{exc}") from exc
                    _set_meta(main, "nominal_outputs", extra["nominal"])
                    side.write_text(json.dumps(_jsonable(extra["spectra"]), allow_nan=False))
        wall = time.perf_counter() - t0
        _set_meta(ledger_path(out_dir, 0, next(iter(runs_per_point(study)))),
                  "run", {"wall_s": wall, "workers": workers, "backend": backend})
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summary = summarize(out_dir)
    write_outputs(out_dir, summary)
    failed_points = [p for p in summary["points"] if p["n_ok"] == 0]
    run = StudyRun(out=out_dir, summary=summary, wall_s=wall, n_trials=summary["n_trials"],
                   n_failed=summary["n_failed"])
    if failed_points:
        raise RunFailed(f"{len(failed_points)} sweep point(s) have no successful trial; "
                        f"see {out_dir / 'summary.json'}")
    return run


def _run_sequential(study: Study, model: Any, run_trials: Callable[..., Any],
                    common: dict[str, Any]) -> Any:
    from ..uq.sequential import sequential_mc

    a = study.analysis
    col = list(model.output_names).index(a.target)

    def evaluate(start: int, n: int) -> np.ndarray:
        X = _sequential_design(study, model, start + n)
        res = run_trials(model, X, **common)
        return res.Y[start:start + n, col]

    return sequential_mc(evaluate, d=a.d, rel_error=a.rel_error, alpha=a.alpha, sided=a.sided,
                         n_pilot=a.pilot, min_batch=a.batch, n_max=a.max_trials)
