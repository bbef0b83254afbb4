"""The base samples of a Sobol' study's groupings: one count for all, or one per grouping.

``analysis.samples`` (and the low-fidelity partner's ``samples``) is an integer, every
grouping's base samples, or a table ``{type = 64, dropper = 8, span = 8}``: a grouping of
``k`` groups costs ``k + 2`` runs a base sample, so a grouping of many groups may take fewer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def parse_sobol_samples(t: Any, groups: Sequence[str], minimum: int | Mapping[str, int] = 2
                        ) -> int | dict[str, int]:
    """``samples`` of a catenary Sobol' study's table ``t``: the base samples of each grouping.

    One integer for every grouping, or a table of one integer per grouping of ``groups``
    (``{type = 60, dropper = 12, span = 8}``: a grouping of ``k`` groups costs ``k + 2`` runs
    a base sample). Each at least ``minimum``: an integer, or base samples by grouping (the
    exact model's, for its low-fidelity partner).
    """
    if not isinstance(t.data.get("samples"), dict):
        return t.integer("samples", minimum=max(sobol_samples(minimum, g) for g in groups))
    table = t.table("samples")
    out: dict[str, int] = {}
    for g in list(table.data):
        if g not in groups:
            raise table.error(g, f"expected one of the study's groups ({', '.join(groups)})")
        out[g] = table.integer(g, minimum=sobol_samples(minimum, g))
    table.finish()
    missing = [g for g in groups if g not in out]
    if missing:
        raise t.error("samples", f"give the base samples of every grouping "
                                 f"({', '.join(groups)}): {', '.join(missing)} missing")
    return {g: out[g] for g in groups}


def sobol_samples(samples: int | Mapping[str, int], grouping: str) -> int:
    """The base samples of ``grouping``: ``samples`` itself, or its entry by grouping."""
    return int(samples) if isinstance(samples, int) else int(samples[grouping])
