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
from .folder import RunFailed, jsonable, ledger_path, set_meta
from .summary import Summary, summarize, write_outputs


@dataclass
class StudyRun:
    """What :func:`run_study` did: where, how long, and how many trials failed."""

    out: Path
    summary: Summary
    wall_s: float
    n_trials: int
    n_failed: int
    interrupted: bool = False


LOCK_NAME = ".uqcat.lock"

#: The longest a worker's chunk of catenary trials should take when the study sets no
#: ``chunk_size`` [s]. An interrupted leg loses its unfinished chunks, one per worker; the
#: runner's default of about 8 chunks a worker made chunks of 188 exact trials of scenario
#: (b) (29 min each) in a run of 3,000.
CHUNK_SECONDS = 300.0


class FolderLock:
    """An exclusive lock on a results folder, held while a run writes there.

    ``flock`` on ``<folder>/.uqcat.lock``: the kernel releases it when the process ends,
    however it ends (a killed run never leaves it stuck); the file holds the pid of the
    holder, for the message of a refused run, which ends with ``busy`` (what to do instead).
    Where ``fcntl`` does not exist the lock is a no-op.

    Raises
    ------
    StudyError
        When another process holds the folder, or the lock file cannot be written.
    """

    def __init__(self, folder: Path, *,
                 busy: str = "wait for it to end or choose another --out") -> None:
        self.path = folder / LOCK_NAME
        try:
            self._file = open(self.path, "a+")  # held until release()
        except OSError as exc:
            raise StudyError(f"{folder}: cannot write in the results folder "
                             f"({exc.strerror}); choose another --out") from None
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return
        try:
            fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._file.seek(0)
            holder = self._file.read().strip() or "unknown"
            self._file.close()
            raise StudyError(f"{folder}: another uqcat process (pid {holder}) is using this "
                             f"results folder; {busy}") from None
        self._file.seek(0)
        self._file.truncate()
        self._file.write(f"{os.getpid()}\n")
        self._file.flush()

    def release(self) -> None:
        """Release the lock (closing the file releases the flock)."""
        if not self._file.closed:
            self._file.close()  # closing the descriptor releases the flock

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.release()


def results_folder(out: str | os.PathLike[str]) -> Path:
    """Create the results folder ``out`` if needed.

    A path that cannot be a folder (an existing file, a path under a file, a name too long, no
    permission) is a StudyError that names it.
    """
    out_dir = Path(out)
    try:
        if out_dir.exists() and not out_dir.is_dir():
            raise StudyError(f"{out_dir}: exists and is not a folder; choose another --out")
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudyError(f"{out_dir}: cannot create the results folder ({exc.strerror}); "
                         "choose another --out") from None
    return out_dir


def expected_definitions(study: Study) -> dict[str, dict[str, Any]]:
    """Ledger file name -> the definition that ledger holds, for every point and part."""
    out = {}
    for point in study.points:
        for part in runs_per_point(study):
            if part in ("nominal", "spectra"):
                continue
            out[ledger_path(Path(), point.index, part).name] = {
                "study": study.definition(), "point": point.index, "part": part,
                "values": point.values()}
    return out


def extends(stored: str, wanted: dict[str, Any]) -> bool:
    """Whether a ledger's stored definition is ``wanted`` with fewer (or as many) trials.

    Only for a Monte Carlo study on random rows without low-fidelity models: its first rows
    do not depend on the number of trials, so a resumed run may add trials (the runner
    still checks every recorded trial's inputs against the design). The study's
    ``description`` may change with them (no result depends on it). ``wanted`` is an entry
    of :func:`expected_definitions`.
    """
    from ..uq.ledger import definition_text

    analysis = wanted["study"]["analysis"]
    if (analysis["method"] != "monte_carlo" or analysis.get("rule") != "random"
            or analysis.get("multifidelity") is not None):
        return False
    try:
        old = json.loads(stored)
        new = json.loads(definition_text(wanted))
        n_old = old["study"]["analysis"].pop("trials")
        n_new = new["study"]["analysis"].pop("trials")
        for d in (old, new):
            d["study"]["study"].pop("description", None)
    except (ValueError, KeyError, TypeError, AttributeError):
        return False
    return bool(old == new and n_old <= n_new)


def check_folder(study: Study, out_dir: Path, *, resume: bool) -> dict[Path, dict[str, Any]]:
    """Refuse, before any trial runs, a results folder this study cannot use.

    Every ledger in it must be readable (a damaged one is named and left as it is) and
    belong to this study; without ``resume`` none may hold trials.

    Returns
    -------
    dict
        The ledgers of a run that grows (:func:`extends`) and the definition each is to
        record, empty otherwise; nothing is written here.
    """
    from ..uq.ledger import definition_text, read_ledger

    existing = sorted(out_dir.glob("ledger-p*.sqlite"))
    data = {p: read_ledger(p) for p in existing}
    definitions = expected_definitions(study)
    wanted = {name: definition_text(d) for name, d in definitions.items()}
    grown = {}
    for p, d in data.items():
        stored = d.metadata.get("definition", "")
        if wanted.get(p.name) == stored:
            continue
        if resume and p.name in definitions and extends(stored, definitions[p.name]):
            grown[p] = definitions[p.name]  # more trials of the same design
            continue
        try:
            other = json.loads(stored)["study"]["study"]["name"]
        except (ValueError, KeyError, TypeError):
            other = "unknown"
        if other != study.name:
            raise StudyError(f"{out_dir}: holds the results of another study ({other!r}, in "
                             f"{p.name}); a results folder belongs to one study: choose "
                             "another --out")
        raise StudyError(f"{out_dir}: {p.name} does not belong to this run: it holds the "
                         f"results of another version of study {other!r} (another study "
                         "file, --trials or model files); choose another --out, or move "
                         "the folder away to start again")
    if not resume and any(d.n_trials for d in data.values()):
        raise StudyError(f"{out_dir}: already holds the trials of a run; pass --resume "
                         "to continue it or choose another --out")
    return grown


def check_execution(backend: str, scheduler: str | None, *, source: str = "") -> None:
    """Refuse a backend that cannot run, before any trial runs.

    A backend whose packages are missing, or a Dask scheduler that does not answer, before any
    trial runs (ValueError naming the option; ``source`` names where the setting came from when
    it is not the command line, e.g. ``"FILE: execution"``).
    """
    import importlib.util

    where = f"{source}." if source else "--"
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise StudyError(f"{where}backend ray: Ray is not installed; pip install "
                         "'uqcat[ray]' or choose another backend")
    if backend == "dask" and importlib.util.find_spec("distributed") is None:
        raise StudyError(f"{where}backend dask: Dask's distributed is not installed; pip "
                         "install 'uqcat[dask]' or choose another backend")
    if backend == "dask" and isinstance(scheduler, str) and scheduler:
        import socket
        from urllib.parse import urlsplit

        address = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
        if address.scheme in ("tcp", "tls"):
            try:
                host, port = address.hostname, address.port
            except ValueError:
                host, port = None, None
            if not host or not port:
                raise StudyError(f"{where}scheduler: expected an address like "
                                 f"tcp://host:8786, got {scheduler!r}")
            try:
                socket.create_connection((host, port), timeout=5.0).close()
            except OSError as exc:
                reason = exc.strerror or type(exc).__name__
                raise StudyError(f"{where}scheduler {scheduler}: no Dask scheduler answers "
                                 f"there ({reason}); start it or check the address") from None


def _record_leg(path: Path, wall_s: float, **execution: Any) -> None:
    """Add this leg of a run to the ledger's ``run`` entry.

    A leg is a first run or a resume, finished or interrupted; in the ledger's ``run`` entry:
    ``legs_s`` lists the wall time of every leg, ``wall_s`` is their sum. Nothing is recorded
    when the ledger was never created.
    """
    from ..uq.ledger import read_ledger

    if not path.exists():
        return
    try:
        old = json.loads(read_ledger(path).metadata.get("run", "{}"))
    except ValueError:
        old = {}
    legs = list(old.get("legs_s", [old["wall_s"]] if "wall_s" in old else []))
    legs.append(wall_s)
    set_meta(path, "run", {**old, "wall_s": float(sum(legs)), "legs_s": legs, **execution})


def _ledger(study: Study, path: Path, point: Point, part: str, model: Any) -> Any:
    from ..uq.ledger import Ledger, LedgerMismatchError
    from ..uq.runner import check_model

    inputs, outputs = check_model(model)
    definition = {"study": study.definition(), "point": point.index, "part": part,
                  "values": point.values()}
    try:
        return Ledger(path, definition=definition, seed=study.seed, input_names=inputs,
                      output_names=outputs)
    except LedgerMismatchError as exc:
        raise StudyError(f"{exc}; choose another --out, or move the folder away to start "
                         "again") from None


def study_design(study: Study, model: Any, part: str) -> tuple[np.ndarray, Any]:
    """The design of one part of a study, drawn from the study seed (the same at every point).

    Parameters
    ----------
    study : Study
    model : black-box model
        The model of the part (its input space).
    part : str
        ``"mc"``, ``"pce"``, ``"mflo"``, ``"msets"`` or ``"sobol-<grouping>"``.

    Returns
    -------
    X : ndarray, shape (n_trials, n_inputs)
    plan : SobolPlan or None
        The Sobol' plan for a Sobol' part.
    """
    from ..uq.sampling import design, spawn
    from ..uq.sobol import sobol_design

    a = study.analysis
    dist = model.distribution
    if part in ("mc", "pce"):
        return design(dist, int(a.trials), rule=a.rule,  # type: ignore[arg-type]
                      rng=spawn(study.seed, "design")), None
    if part.startswith(("sobol-", "sobollo-")):  # sobollo: the low-fidelity model
        from .sobol_samples import sobol_samples

        grouping = part.split("-", 1)[1]
        samples = a.samples
        if part.startswith("sobollo-"):  # its own M >= N base samples, the first N shared
            from .multifidelity import sobol_partner

            samples = sobol_partner(a.multifidelity)[1]["samples"]  # type: ignore[arg-type]
        n_base = sobol_samples(samples, grouping)  # type: ignore[arg-type]
        if grouping == "inputs":
            groups = None
        elif grouping == "table":
            groups = a.group_table
        else:
            groups = model.space.group_names(grouping)
        return sobol_design(dist, n_base, groups=groups,  # type: ignore[arg-type]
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
    """One run for the report's spectra.

    Its outputs, and the amplitude spectrum of the 20 Hz filtered contact force in the
    measurement window up to ``max_hz``. A failed installed
    trial is returned as its reason (the runner records it too); a failed nominal run
    raises.
    """
    from ..dynamics.metrics import force_spectrum, lowpass, window_mask
    from ..model.simulation import measurement_window, simulate, static_geometry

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
    """Amplitude spectra of the 20 Hz filtered contact force in the measurement window.

    For the nominal catenary and the first ``n_trials`` trials, and the nominal outputs; the
    runs go to the study's backend (``execution``: workers, backend, scheduler).
    """
    from ..model.simulation import measurement_window
    from ..uq.runner import map_calls

    cat = study.catenary_at(point)
    # the batched engine computes outputs, not trajectories: its study's nominal run and
    # spectra are the exact solver's on the same mesh and step
    solver = "offline-online" if study.model.solver == "batched" else study.model.solver
    kw = {"speed_kmh": point.speed_kmh, "uplift_n": point.uplift_n,
          "solver": solver, "dt": study.model.dt_s}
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


def max_chunk_sizes(study: Study, workers: int) -> dict[str, int]:
    """Per part, the most trials of a chunk whose estimated time stays within CHUNK_SECONDS.

    From :func:`~uqcat.study.cost.estimate_cost` (the documented cost of a trial on this
    machine, each part's weight); catenary studies only, whose trials take seconds: empty
    otherwise.
    """
    if not study.is_catenary:
        return {}
    from .cost import estimate_cost

    cost = estimate_cost(study, workers=workers)
    per = cost.seconds_per_run * cost.slowdown
    return {part: max(1, int(CHUNK_SECONDS // (per * cost.weights.get(part, 1.0))))
            for part in cost.runs_by_part}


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
    uqcat.uq.runner.TrialsInterrupted
        On Ctrl-C (SIGINT or SIGTERM); the finished chunks are in the ledgers.
    RunFailed
        When a point has no successful trial or its nominal run fails.
    """
    from ..uq.runner import run_trials

    say = log or (lambda s: None)
    ex = dict(study.execution)
    from_file = backend is None and scheduler is None
    workers = workers or ex["workers"]
    backend = backend or ex["backend"]
    scheduler = scheduler or ex["scheduler"]
    check_execution(backend, scheduler, source=f"{study.path}: execution" if from_file else "")
    out_dir = results_folder(out if out is not None else Path("results") / study.name)
    with FolderLock(out_dir):
        from ..uq.ledger import redefine_ledger

        for path, definition in check_folder(study, out_dir, resume=resume).items():
            redefine_ledger(path, definition)  # a Monte Carlo run grown by more trials
        return _run_locked(study, out_dir, run_trials, say, workers=workers, backend=backend,
                           scheduler=scheduler, retry_failed=retry_failed, progress=progress)


def _run_locked(study: Study, out_dir: Path, run_trials: Callable[..., Any],
                say: Callable[[str], None], *, workers: int, backend: str,
                scheduler: str | None, retry_failed: bool, progress: bool) -> StudyRun:
    ex = dict(study.execution)
    t0 = time.perf_counter()
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        previous = None
    try:
        caps = {} if ex["chunk_size"] else max_chunk_sizes(study, workers)
        for point in study.points:
            model = study.build_model(point)
            parts = [p for p in runs_per_point(study) if p not in ("nominal", "spectra")]

            def run_part(part: str, part_model: Any, X: np.ndarray | None,
                         point: Point = point, model: Any = model,
                         chunk_size: int | None = None) -> None:
                path = ledger_path(out_dir, point.index, part)
                led = _ledger(study, path, point, part, part_model)
                if retry_failed and (n := led.forget_failed()):
                    say(f"point {point.index + 1}: {n} failed trial(s) of {part} to retry")
                try:
                    say(f"point {point.index + 1}/{len(study.points)} ({point.label()}): {part}")
                    common = dict(workers=workers, backend=backend, scheduler=scheduler,
                                  chunk_size=chunk_size or ex["chunk_size"], ledger=led,
                                  resume=True, progress=progress,
                                  max_chunk_size=caps.get(part))
                    plan = None
                    if part == "sequential":
                        _run_sequential(study, model, run_trials, common)
                    else:
                        if X is None:
                            X, plan = study_design(study, part_model, part)
                        run_trials(part_model, X, **common)
                finally:
                    led.close()
                if plan is not None:  # the summary reads the design's plan, not its names
                    set_meta(path, "sobol_plan", plan.to_dict())
                space = getattr(part_model, "space", None)
                if space is not None and path.exists():  # the inputs, described once
                    set_meta(path, "error_space", space.describe())

            mf = (study.analysis.multifidelity is not None
                  and study.analysis.method == "monte_carlo")
            if mf:  # the pilot, the allocation, then the exact and low-fidelity trials
                from .multifidelity import run_point

                run_point(study, point, model, out_dir, run_part, say)
            for part in parts:
                if mf and (part == "mc" or part.startswith("mflo-")):
                    continue
                if part.startswith("sobollo-"):  # the Sobol' study's low-fidelity partner
                    from .multifidelity import sobol_partner

                    low = study.build_model(point, fidelity=sobol_partner(
                        study.analysis.multifidelity)[0])  # type: ignore[arg-type]
                    run_part(part, low, None)
                else:
                    run_part(part, model, None)
            if study.is_catenary:
                main = ledger_path(out_dir, point.index, parts[0])
                from ..uq.ledger import read_ledger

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
                    set_meta(main, "nominal_outputs", extra["nominal"])
                    side.write_text(json.dumps(jsonable(extra["spectra"]), allow_nan=False))
        wall = time.perf_counter() - t0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        _record_leg(ledger_path(out_dir, 0, next(iter(runs_per_point(study)))),
                    time.perf_counter() - t0, workers=workers, backend=backend)
    summary = summarize(out_dir)
    write_outputs(out_dir, summary)
    run = StudyRun(out=out_dir, summary=summary, wall_s=wall, n_trials=summary["n_trials"],
                   n_failed=summary["n_failed"])
    if problems := analysis_problems(summary):
        raise RunFailed("; ".join(problems) + f" (the report has what could be computed: "
                        f"{out_dir / 'report.html'})")
    return run


def analysis_problems(summary: dict[str, Any]) -> list[str]:
    """What a finished run could not compute.

    Sweep points without a successful trial (with the reasons of their failures) and analyses
    that could not be done (a PCE that could not be fitted).
    """
    out = []
    for p in summary["points"]:
        where = f"point {p['index'] + 1} ({p.get('label', '')})"
        if p["n_ok"] == 0:
            examples = p.get("failure_examples", {})
            reasons = "; ".join(f"{v} x {examples.get(k, k)}"
                                for k, v in p.get("failures", {}).items())
            out.append(f"{where}: none of its {p['n_trials']} trials succeeded"
                       + (f" ({reasons})" if reasons else ""))
        pce = p.get("pce")
        if isinstance(pce, dict) and "error" in pce:
            out.append(f"{where}: the PCE could not be fitted: {pce['error']}")
    return out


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
