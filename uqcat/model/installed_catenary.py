"""The installed catenary as a black box: :class:`InstalledCatenaryModel`.

A picklable callable ``X (n_trials, n_inputs) -> Y (n_trials, n_outputs)`` built from the
catenary, the pantograph, the errors (an :class:`~uqcat.model.error_space.ErrorSpace`), the
operation and the solver: what chaospy, SALib and the runner expect.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..catenary.installation import Deviations, apply_deviations
from ..catenary.spec import Catenary
from ..dynamics.linearisation import linearise
from ..worker_cache import worker_cache
from .error_space import OUTPUTS, ErrorSpace, error_space
from .files import PantographModel

if TYPE_CHECKING:
    import chaospy

    from .batched_engine import BatchedEngine
from .simulation import (
    SOLVERS,
    Operation,
    nominal_state,
    run_dynamics,
    static_geometry,
)

#: where a model hangs the droppers (:class:`InstalledCatenaryModel`'s ``spacing``)
SPACINGS = ("moved", "nominal")


@dataclass(eq=False)
class InstalledCatenaryModel:
    """The installed catenary as a black box for chaospy, SALib and the runner.

    Calling it on ``X`` of shape ``(n_trials, n_inputs)`` (the errors in metres, in the order
    of ``input_names``) returns ``(n_trials, n_outputs)`` in the order of ``output_names``.
    chaospy users pass ``(n_inputs, n_trials)`` samples through :meth:`from_chaospy`.

    The nominal form-finding (and what the solver can reuse) is built once per process and
    shared by every trial; the object pickles as its specification only.

    Parameters
    ----------
    catenary : Catenary
    pantograph : PantographModel
    errors : mapping
        See :func:`error_space`.
    speed_kmh, uplift_n : float
        Operation.
    solver : {"offline-online", "direct", "batched"}
        The exact solvers, or a low-fidelity engine that runs the trials of one call
        together on the nominal operator (``"batched"``, :mod:`uqcat.model.batched_engine`;
        it cannot move droppers: see ``spacing``).
    support_mode : str
    fixed : mapping, optional
    dt : float
        Time step [s].
    state_dtype : {"float64", "float32"}
        The batched engine's state arrays (``BatchedEngine``'s ``state_dtype``); the exact
        solvers ignore it.
    sum_dtype : {"float64", "float32"}
        The type the batched engine's catenary sweeps sum in (``BatchedEngine``'s
        ``sum_dtype``; float32 with a float32 state only); the exact solvers ignore it.
    spacing : {"moved", "nominal"}
        Where the droppers hang: ``"moved"`` by their dropper spacing errors, or every one
        at its ``"nominal"`` place, the spacing errors left out (still inputs, their values
        unused). The batched engine needs ``"nominal"`` for spacing errors; such a model is
        a low-fidelity model of a study whose exact trials carry them (a control variate
        stays one whatever it leaves out: the estimates remain the exact model's).
    """

    catenary: Catenary
    pantograph: PantographModel
    errors: Mapping[str, Any]
    speed_kmh: float
    uplift_n: float
    solver: str = "offline-online"
    support_mode: str = "common"
    fixed: Mapping[str, float] | None = None
    dt: float = 1e-3
    state_dtype: str = "float64"
    sum_dtype: str = "float64"
    spacing: str = "moved"
    space: ErrorSpace = field(init=False, repr=False)
    timings: dict[str, float] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        if self.solver not in (*SOLVERS, "batched"):
            raise ValueError(f"solver: expected one of "
                             f"{', '.join((*SOLVERS, 'batched'))}, got {self.solver!r}")
        if self.state_dtype not in ("float64", "float32"):
            raise ValueError(f"state_dtype: expected 'float64' or 'float32', got "
                             f"{self.state_dtype!r}")
        if self.sum_dtype not in ("float64", self.state_dtype):
            raise ValueError(f"sum_dtype: expected 'float64', or 'float32' with state_dtype "
                             f"'float32', got {self.sum_dtype!r}")
        self.operation = Operation(speed_kmh=self.speed_kmh, uplift_n=self.uplift_n)
        self.space = error_space(self.catenary, self.errors, support_mode=self.support_mode,
                                 fixed=self.fixed)
        if self.spacing not in SPACINGS:
            raise ValueError(f"spacing: expected one of {', '.join(map(repr, SPACINGS))}, got "
                             f"{self.spacing!r}")
        if (self.solver == "batched" and self.spacing == "moved"
                and "dropper_spacing" in self.errors):
            raise ValueError(f"solver: {self.solver!r} keeps the nominal mesh and cannot move "
                             "droppers; use solver = 'offline-online' (the exact solver) for "
                             "dropper spacing errors, or spacing = 'nominal' for a "
                             "low-fidelity model that leaves them out")

    # the seam --------------------------------------------------------------------------
    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs, one per column of ``X`` (the error space's order)."""
        return self.space.names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs, one per column of the result (``error_space.OUTPUTS``)."""
        return OUTPUTS

    @property
    def preferred_chunk_size(self) -> int | None:
        """Rows per call the model evaluates best: the batched engine's batch, else None."""
        if self.solver == "batched":
            from .batched_engine import DEFAULT_BATCH_SIZE

            return DEFAULT_BATCH_SIZE
        return None

    @property
    def distribution(self) -> chaospy.Distribution:
        """Joint chaospy distribution of the inputs."""
        return self.space.distribution

    def salib_problem(self, groups: str | None = "type") -> dict[str, Any]:
        """The SALib problem of the inputs, with groups (see :meth:`ErrorSpace.salib_problem`)."""
        return self.space.salib_problem(groups)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("space", None)
        state["timings"] = {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.space = error_space(self.catenary, self.errors, support_mode=self.support_mode,
                                 fixed=self.fixed)

    def deviations(self, x: np.ndarray) -> Deviations:
        """The installation deviations [m] this model builds from one sample ``x (n_inputs,)``.

        The error space's (:meth:`ErrorSpace.deviations`), the dropper spacing ones set to
        zero when ``spacing`` is ``"nominal"``.
        """
        dev = self.space.deviations(x)
        if self.spacing == "nominal":
            return dataclasses.replace(dev, dropper_spacing=np.zeros_like(dev.dropper_spacing))
        return dev

    def evaluate_one(self, x: np.ndarray) -> dict[str, float]:
        """All outputs of one trial, by name, and the per-trial cost in ``timings``."""
        nominal = nominal_state(self.catenary)
        t0 = time.perf_counter()
        installed = apply_deviations(nominal, self.deviations(x))
        t_static = time.perf_counter() - t0
        t0 = time.perf_counter()
        system = linearise(installed)
        t_lin = time.perf_counter() - t0
        result = run_dynamics(installed, self.pantograph, self.operation, solver=self.solver,
                              dt=self.dt, system=system)
        out = dict(result.metrics)
        out.update(static_geometry(installed, nominal))
        self.timings = {"static_s": t_static, "linearise_s": t_lin, **result.timings}
        return out

    def prepare(self) -> None:
        """Build this process's set-up ahead of the first trial (:mod:`uqcat.uq.protocol`).

        The nominal form-finding; on the batched engine, its Offline stage and static
        sensitivities too. Measured in a pilot of 64 trials of ``support-height-eq8``
        (``docs/reproduction.md``), that set-up made a batched trial look 22 % dearer than
        in the rest of the run.
        """
        nominal_state(self.catenary)
        if self.solver == "batched":
            self.engine().prepare()

    def engine(self) -> BatchedEngine:
        """The batched engine of this model (built once per process)."""
        from .batched_engine import BatchedEngine

        key = ("batched_engine", self.catenary, self.pantograph, self.operation, self.dt,
               self.state_dtype, self.sum_dtype)
        return worker_cache(key, lambda: BatchedEngine.build(
            self.catenary, self.pantograph, speed_kmh=self.speed_kmh,
            uplift_n=self.uplift_n, dt=self.dt, state_dtype=self.state_dtype,
            sum_dtype=self.sum_dtype))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``(n_trials, n_outputs)`` of the errors ``X (n_trials, n_inputs)`` [m]."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.space.n_inputs:
            raise ValueError(f"expected X of shape (n_trials, {self.space.n_inputs}), "
                             f"got {X.shape}")
        if self.solver == "batched":
            t0 = time.perf_counter()
            out = self.engine().run([self.deviations(x) for x in X])
            self.timings = {f"{self.solver}_s": time.perf_counter() - t0}
            return np.column_stack([out[name] for name in OUTPUTS])
        Y = np.empty((len(X), len(OUTPUTS)))
        for i, x in enumerate(X):
            out = self.evaluate_one(x)
            Y[i] = [out[name] for name in OUTPUTS]
        return Y

    def from_chaospy(self, samples: np.ndarray) -> np.ndarray:
        """Evaluate chaospy's ``(n_inputs, n_trials)`` samples; returns ``(n_trials, n_out)``."""
        return self(np.asarray(samples).T)

    def nominal_outputs(self) -> dict[str, float]:
        """Outputs of the nominal catenary (no errors at all), computed once per process."""
        key = ("nominal_outputs", self.catenary, self.pantograph, self.operation, self.solver,
               self.dt, self.state_dtype, self.sum_dtype)

        def build() -> dict[str, float]:
            if self.solver == "batched":
                out = self.engine().run([Deviations.zeros(self.catenary)])
                return {name: float(v[0]) for name, v in out.items()}
            nominal = nominal_state(self.catenary)
            result = run_dynamics(nominal, self.pantograph, self.operation, solver=self.solver,
                                  dt=self.dt)
            return {**result.metrics, **static_geometry(nominal, nominal)}

        return worker_cache(key, build)
