"""The results folder's small vocabulary: ledger names, metadata and JSON values.

The parts of a study run (execution, the multifidelity part, the summary) all name ledgers,
store metadata in them and write JSON; they share these few definitions from here, below
all of them, so that none needs another's module for them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunFailed", "jsonable", "ledger_path", "set_meta"]


class RunFailed(RuntimeError):
    """A study could not produce its results (no successful trial, nominal run failed...)."""


def ledger_path(out: Path, point: int, part: str) -> Path:
    """Path of the ledger of one sweep point and part in a results folder."""
    return out / f"ledger-p{point:03d}-{part}.sqlite"


def set_meta(path: Path, key: str, value: Any) -> None:
    """Store an extra JSON value in a ledger (e.g. the nominal outputs)."""
    from ..uq.ledger import annotate_ledger

    annotate_ledger(path, key, json.dumps(jsonable(value), allow_nan=False))


def jsonable(value: Any) -> Any:
    """The value in plain JSON types, NaN and infinities as null.

    Parameters
    ----------
    value : any
        Nested dicts, lists, tuples, numpy arrays and scalars, floats, strings.

    Returns
    -------
    any
        The same structure with dict keys as strings and arrays as lists.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value
