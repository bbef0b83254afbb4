"""Study files: one TOML file describes one experiment; :func:`run_study` carries it out.

A study names its model (a catenary and a pantograph model file, or a built-in analytic
function), the operation (speeds and uplift forces), the sweep points, the installation errors,
the solver, the analysis (Monte Carlo, sequential Monte Carlo, Sobol' indices or a PCE
surrogate, with trial sizing, bootstrap and M-sets), the outputs and coverage levels, the seed
and the execution defaults. The schema, every key with its type, default and unit, is in
``docs/studies.md``.

Every problem in a study file is a :class:`StudyError` (a ``ValueError``) naming the file, the
key path and what was expected.

Seeding: the study seed makes every random number through :func:`uqcat.uq.sampling.spawn`
with a fixed name per consumer (``"design"``, ``"sobol/design/<groups>"``, ``"bootstrap"``,
``"msets"``, ...). Every sweep point uses the same design (common random numbers: the same
installation errors at every speed and pre-sag), so differences between points are not blurred
by sampling noise. Same seed, same numbers, whatever the workers or the backend.

Results: one ledger per sweep point and part of the analysis
(``ledger-p000-mc.sqlite``, ``ledger-p000-sobol-type.sqlite``, ``ledger-p000-msets.sqlite``,
...), each holding the resolved study in its definition; :func:`summarize` rebuilds every
statistic from the ledgers alone.
"""

from .cost import CostEstimate, estimate_cost, runs_per_point
from .definition import (
    ANALYSIS_METHODS,
    ANALYTIC_KINDS,
    SOLVER_SECONDS,
    SOLVERS,
    Point,
    Study,
    StudyError,
    load_study,
    with_trials,
)
from .execution import StudyRun, analysis_problems, run_study
from .folder import RunFailed, ledger_path
from .summary import RunData, Summary, compare_runs, read_run, summarize, write_outputs

__all__ = [
    "ANALYSIS_METHODS",
    "ANALYTIC_KINDS",
    "SOLVERS",
    "SOLVER_SECONDS",
    "CostEstimate",
    "Point",
    "RunData",
    "RunFailed",
    "Study",
    "StudyError",
    "StudyRun",
    "Summary",
    "analysis_problems",
    "compare_runs",
    "estimate_cost",
    "ledger_path",
    "load_study",
    "read_run",
    "run_study",
    "runs_per_point",
    "summarize",
    "with_trials",
    "write_outputs",
]
