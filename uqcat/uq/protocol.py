"""The black-box protocol: what the UQ side knows of a model.

A model is any picklable callable with

* ``input_names: tuple[str, ...]`` — one name per column of ``X``;
* ``output_names: tuple[str, ...]`` — one name per column of the result;
* ``__call__(X)`` with ``X`` of shape ``(n, n_inputs)`` returning ``(n, n_outputs)``.

The runner calls it on a whole chunk of trials at once. A model that evaluates many rows
together for less than their separate cost (a batched engine) may say how many it wants per
call with an optional ``preferred_chunk_size: int | None``; the runner's chunks are then
that large, whatever the number of workers, so that the rows evaluated together (and so the
last bits of a batched computation) depend on the design alone. A heavy model (a catenary mesh, its
factorisations, the offline stage) should pickle lightly — hold its *specification* only —
and build the expensive state lazily, once per worker process, through
:func:`uqcat.worker_cache.worker_cache`; an optional ``prepare()`` builds it ahead of the
first call, and the runner calls it before it starts a chunk's clock, so that the trials'
wall times (the cost ratios a multifidelity pilot allocates by) are those of the trials, not
of a worker's set-up.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["BlackBoxModel", "check_model"]

@runtime_checkable
class BlackBoxModel(Protocol):
    """The black-box protocol every model of uqcat satisfies (see the module docstring)."""

    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def __call__(self, X: np.ndarray) -> np.ndarray:  # pragma: no cover - protocol
        """Outputs ``(n, n_outputs)`` of the inputs ``X (n, n_inputs)``."""
        ...


def check_model(model: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Check that ``model`` satisfies the seam; return its ``(input_names, output_names)``."""
    if not callable(model):
        raise TypeError(f"model {model!r} is not callable")
    try:
        inputs = tuple(str(n) for n in model.input_names)
        outputs = tuple(str(n) for n in model.output_names)
    except AttributeError as exc:
        raise TypeError("a model needs input_names and output_names attributes") from exc
    if not inputs or not outputs:
        raise TypeError("a model needs at least one input and one output name")
    return inputs, outputs
