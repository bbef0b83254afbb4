"""Study sub-commands of the ``uqcat`` command line: check, run, report, compare, size.

Each one is a few calls of :mod:`uqcat.study`, :mod:`uqcat.report` and :mod:`uqcat.uq.sizing`.
Exit status as in :mod:`uqcat.cli`: 0 success, 1 the run failed, 2 invalid input; 130 after
Ctrl-C (what is done is kept; ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .commands import EXIT_FAILED, EXIT_INPUT, EXIT_OK, InputError, command

EXIT_INTERRUPTED = 130


def _err(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


# --- check -------------------------------------------------------------------------------

def _add_check(p: argparse.ArgumentParser) -> None:
    """Validate a study and print it resolved, with the model runs it implies."""
    p.add_argument("study", help="study file (TOML)")
    p.add_argument("--measure", action="store_true",
                   help="time one model run instead of using the solver's documented cost")
    p.add_argument("--workers", type=int, help="workers for the time estimate")
    p.add_argument("--trials", type=int,
                   help="the number of trials `uqcat run --trials` would use (Sobol': the "
                        "base sample size)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


@command("check", _add_check)
def _check(args: argparse.Namespace) -> int:
    from ..study import estimate_cost, load_study, with_trials
    from ..study.execution import check_execution

    study = load_study(args.study)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be at least 1, got {args.workers}")
    if args.trials is not None:
        study = with_trials(study, args.trials)
    check_execution(study.execution["backend"], study.execution["scheduler"],
                    source=f"{study.path}: execution")
    cost = estimate_cost(study, measure=args.measure, workers=args.workers)
    if args.json:
        print(json.dumps({"study": study.resolved(), "points": len(study.points),
                          "runs": cost.runs, "runs_by_part": cost.runs_by_part,
                          "seconds_per_run": cost.seconds_per_run,
                          "per_run_source": cost.per_run_source, "workers": cost.workers,
                          "estimated_s": cost.seconds, "upper_bound": cost.upper_bound,
                          "weights": cost.weights, "slowdown": cost.slowdown,
                          "machine_factor": cost.machine,
                          "predicted_at_most": cost.predicted, "scenario": cost.scenario,
                          "reference_scenario": cost.reference_scenario,
                          "reference_speed_kmh": cost.reference_speed_kmh}))
        return EXIT_OK
    print(f"# {study.path}: valid")
    print(_toml(study.resolved()))
    bound = "at most " if cost.upper_bound else ""
    print(f"# sweep points: {len(study.points)}")
    for pt in study.points:
        print(f"#   {pt.index + 1}: {pt.label()}")
    parts = ", ".join(f"{k} {v}" for k, v in cost.runs_by_part.items())
    print(f"# model runs: {bound}{cost.runs} ({parts})")
    print(f"# per run: {cost.seconds_per_run:.3g} s ({cost.per_run_source})")
    for part, weight in cost.weights.items():
        print(f"#   a run of {part}: {weight:.2g} of that")
    if cost.slowdown != 1.0:
        print(f"#   each of {cost.workers} workers {cost.slowdown:g} times slower than one alone "
              "(the memory bandwidth they share)")
    if cost.predicted:
        ref = cost.reference_scenario
        whose = (f"scenario ({ref}) at {cost.reference_speed_kmh:g} km/h" if ref == cost.scenario
                 else f"scenario ({ref}) at {cost.reference_speed_kmh:g} km/h, none measured "
                 "for these errors")
        print(f"# low-fidelity runs predicted from the reference correlations of nu "
              f"({whose}, docs/fast.md); the pilot decides them: "
              + ", ".join(f"{p} at most {n}" for p, n in cost.predicted.items()))
    print(f"# estimated time: {bound}{_duration(cost.seconds)} with {cost.workers} worker(s)")
    return EXIT_OK


def _toml_value(v: object) -> str:
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _toml(data: dict) -> str:
    """The resolved study as TOML text (unset optional values as comments)."""
    lines = []
    for table, values in data.items():
        lines.append(f"[{table}]")
        for k, v in values.items():
            if v is None:
                lines.append(f"# {k}: not set")
            else:
                lines.append(f"{_key(k)} = {_toml_value(v)}")
        lines.append("")
    return "\n".join(lines).rstrip()


# --- run ---------------------------------------------------------------------------------

def _add_run(p: argparse.ArgumentParser) -> None:
    """Run a study: ledger, summary.json, trials.csv, figures and report.html."""
    p.add_argument("study", help="study file (TOML)")
    p.add_argument("--out", help="results folder (default results/<study name>)")
    p.add_argument("--workers", type=int, help="parallel workers (default: the study's)")
    p.add_argument("--backend", choices=("loky", "dask", "ray"),
                   help="parallel backend (default: the study's)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue the run whose ledgers are in the results folder")
    p.add_argument("--retry-failed", action="store_true",
                   help="with --resume: evaluate again the trials recorded as failed")
    p.add_argument("--trials", type=int,
                   help="override the number of trials (Sobol': the base sample size)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


@command("run", _add_run)
def _run(args: argparse.Namespace) -> int:
    from ..study import RunFailed, load_study, run_study, with_trials
    from ..uq.runner import TrialsInterrupted

    study = load_study(args.study)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be at least 1, got {args.workers}")
    if args.retry_failed and not args.resume:
        raise InputError("--retry-failed: needs --resume (it retries the failed trials of "
                         "the run in the results folder)")
    if args.trials is not None:
        study = with_trials(study, args.trials)
    if args.scheduler and (args.backend or study.execution["backend"]) != "dask":
        raise InputError("--scheduler: needs --backend dask")
    out = Path(args.out) if args.out else Path("results") / study.name
    try:
        run = run_study(study, out, workers=args.workers, backend=args.backend,
                        scheduler=args.scheduler, resume=args.resume,
                        retry_failed=args.retry_failed,
                        progress=not args.quiet and sys.stderr.isatty(),
                        log=None if args.quiet else _err)
    except TrialsInterrupted as exc:
        p = exc.partial
        _err(f"uqcat: interrupted after {p.n_trials - p.n_pending} of {p.n_trials} trials of "
             f"this part; finished trials are kept in {out}; run again with --resume")
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        _err(f"uqcat: interrupted; finished trials are kept in {out}; run again with --resume")
        return EXIT_INTERRUPTED
    except RunFailed as exc:
        _err(f"uqcat: failed: {exc}")
        return EXIT_FAILED
    s = run.summary
    total = s.get("wall_s")
    legs = s.get("wall_legs_s") or []
    wall = (f"{run.wall_s:.1f} s ({total:.1f} s over {len(legs)} legs)"
            if len(legs) > 1 and total is not None else f"{run.wall_s:.1f} s")
    print(f"{s['study']}: {s['n_trials']} trials, {s['n_failed']} failed, "
          f"{wall}; results in {run.out}")
    if s["n_failed"]:
        _err(f"uqcat: warning: {s['n_failed']} trials failed: "
             + ", ".join(f"{k} x{v}" for k, v in s["failures"].items()))
    return EXIT_OK


# --- report ------------------------------------------------------------------------------

def _add_report(p: argparse.ArgumentParser) -> None:
    """Rebuild summary.json, trials.csv, the figures and report.html from the ledgers."""
    p.add_argument("dir", help="results folder of a run")
    p.add_argument("--to", metavar="FOLDER",
                   help="write the summary, trials.csv, figures and report.html into FOLDER "
                   "instead, reading the run's ledgers without touching them: the progress "
                   "of a run that is still going")


@command("report", _add_report)
def _report(args: argparse.Namespace) -> int:
    from ..report import unfinished
    from ..study import analysis_problems, summarize, write_outputs
    from ..study.execution import FolderLock

    out = Path(args.dir)
    if not out.is_dir():
        raise InputError(f"{out}: no such results folder")
    if not any(out.glob("ledger-p*.sqlite")):
        raise InputError(f"{out}: holds no ledger of a run (ledger-p*.sqlite)")
    if args.to is not None:  # the ledgers read only (a run may be writing them)
        to = Path(args.to)
        if to.resolve() == out.resolve():
            raise InputError(f"--to {to}: is the run's own folder; without --to the report "
                             "is written there")
        if any(to.glob("ledger-p*.sqlite")):
            raise InputError(f"--to {to}: holds the ledgers of a run; choose another folder")
        try:
            to.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--to {to}: cannot be made a folder ({exc.strerror})") from None
        summary = summarize(out)
        paths = write_outputs(to, summary, source=out)
    else:
        with FolderLock(out, busy=f"wait for it to end, or write a report of its progress "
                        f"elsewhere: uqcat report {out} --to FOLDER"):  # not while it writes
            summary = summarize(out)
            paths = write_outputs(out, summary)
    print(f"report: {paths['report']}")
    if short := unfinished(summary):
        _err(f"uqcat: note: the run is unfinished ({short}); the report is of the trials "
             f"recorded; `uqcat run STUDY --out {out} --resume` continues it")
    if problems := analysis_problems(summary):
        _err("uqcat: failed: " + "; ".join(problems))
        return EXIT_FAILED
    return EXIT_OK


# --- compare -----------------------------------------------------------------------------

def _add_compare(p: argparse.ArgumentParser) -> None:
    """One output across finished runs: a table like the paper's Table 4 and its coverage
    intervals against the nominal values (Figs. 15-16).
    """  # noqa: D205 (the first line is the sub-command's help, kept as it was)
    p.add_argument("dirs", nargs="+", help="results folders of finished runs")
    p.add_argument("--output", default="nu", help="output name, as in summary.json (nu)")
    p.add_argument("--level", default="0.95", help="coverage level, as in summary.json (0.95)")
    p.add_argument("--png", help="also draw the coverage intervals into this PNG file")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON list")


@command("compare", _add_compare)
def _compare(args: argparse.Namespace) -> int:
    from ..study import compare_runs

    rows = compare_runs(args.dirs, output=args.output, level=args.level)
    if args.json:
        print(json.dumps(rows, allow_nan=False))
    else:
        def g(v: object, digits: int = 4) -> str:
            return "-" if v is None else f"{v:.{digits}g}"

        print(f"| run | point | trials | nominal | mean | std | {float(args.level) * 100:g} % "
              "interval | Lambda [%] |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            iv = r["coverage"]
            interval = "-" if iv is None else f"[{g(iv[0])}, {g(iv[1])}]"
            print(f"| {r['study']} | {r['point']} | {r['n_ok']} | {g(r['nominal'])} | "
                  f"{g(r['mean'])} | {g(r['std'], 3)} | {interval} | "
                  f"{g(r['lambda_percent'], 3)} |")
    if args.png:
        from ..report.figures import close, coverage_figure

        fig = coverage_figure(
            [f"{r['study']} ({r['point']})" for r in rows], [r["coverage"] for r in rows],
            [r["mean"] for r in rows], [r["nominal"] for r in rows], name=args.output,
            level=args.level)
        try:
            fig.savefig(args.png, dpi=150)
        except OSError as exc:
            raise InputError(f"--png: cannot write {args.png}: {exc.strerror}") from None
        finally:
            close(fig)
    return EXIT_OK


# --- size --------------------------------------------------------------------------------

def _add_size(p: argparse.ArgumentParser) -> None:
    """Number of trials for a target accuracy of the mean (Eq. 6) or variance (Eq. 8)."""
    sub = p.add_subparsers(dest="target", required=True)
    m = sub.add_parser("mean", help="Eq. 6: N = z^2 sigma^2 / d^2")
    m.add_argument("--sigma", type=float, required=True, help="standard deviation of the output")
    m.add_argument("--d", type=float, required=True, help="admissible error of the mean")
    m.add_argument("--alpha", type=float, default=0.05, help="significance level (0.05)")
    m.add_argument("--sided", choices=("one", "two"), default="two")
    v = sub.add_parser("variance", help="Eq. 8: N = z^2 (gamma - 1) / e^2")
    v.add_argument("--kurtosis", type=float, required=True, help="Pearson kurtosis gamma (3 "
                   "for a normal law)")
    v.add_argument("--rel-error", type=float, required=True,
                   help="admissible relative error e of the variance")
    v.add_argument("--alpha", type=float, default=0.05, help="significance level (0.05)")
    v.add_argument("--sided", choices=("one", "two"), default="two")


@command("size", _add_size)
def _size(args: argparse.Namespace) -> int:
    from ..uq.sizing import trials_for_mean, trials_for_variance, z_value

    if not 0 < args.alpha < 1:
        raise InputError(f"--alpha: must lie strictly between 0 and 1, got {args.alpha!r}")
    z = z_value(args.alpha, args.sided)
    if args.target == "mean":
        if not 0 <= args.sigma < math.inf:
            raise InputError(f"--sigma: must be a finite number, not negative, got "
                             f"{args.sigma!r}")
        if not 0 < args.d < math.inf:
            raise InputError(f"--d: must be positive and finite, got {args.d!r}")
        try:
            n = trials_for_mean(args.sigma, args.d, args.alpha, sided=args.sided)
        except ValueError:
            raise InputError(f"--sigma {args.sigma:g} / --d {args.d:g}: the number of trials "
                             "(z sigma / d)^2 is beyond any count") from None
        print(f"N = {n}  (Eq. 6: z = {z:.6f}, sigma = {args.sigma:g}, d = {args.d:g}, "
              f"alpha = {args.alpha:g}, {args.sided}-sided)")
    else:
        if not 1 <= args.kurtosis < math.inf:
            raise InputError(f"--kurtosis: a Pearson kurtosis is a finite number of at least "
                             f"1, got {args.kurtosis!r}")
        if not 0 < args.rel_error < math.inf:
            raise InputError(f"--rel-error: must be a positive finite number, got "
                             f"{args.rel_error!r}")
        try:
            n = trials_for_variance(args.kurtosis, args.rel_error, args.alpha,
                                    sided=args.sided)
        except ValueError:
            raise InputError(f"--kurtosis {args.kurtosis:g} / --rel-error {args.rel_error:g}: "
                             "the number of trials is beyond any count") from None
        print(f"N = {n}  (Eq. 8: z = {z:.6f}, gamma = {args.kurtosis:g}, "
              f"e = {args.rel_error:g}, alpha = {args.alpha:g}, {args.sided}-sided)")
    return EXIT_OK


__all__ = ["EXIT_FAILED", "EXIT_INPUT", "EXIT_INTERRUPTED", "EXIT_OK"]
