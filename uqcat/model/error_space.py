"""The error space: the one source of the black box's input and output facts.

:class:`ErrorSpace` describes the random installation errors (section 4 of the paper) as one
named variable per dropper and per cantilever and error type, with their joint chaospy
distribution and a SALib problem with groups. The module also holds the facts that the
study, the cost model, the command line and the report read: the error types, their default
standard deviations, the support modes, and the output names with their units.

Variable names, in this order (spans, droppers and supports numbered from 1; support ``k`` is
the cantilever at the end of span ``k``, the anchors at both ends carry no error):

- ``dropper_length[span=s][dropper=d]``    [m]
- ``dropper_spacing[span=s][dropper=d]``   [m]
- ``support_height[support=k]``            [m] (mode ``common``: 3a and 3b together), or
  ``messenger_support_height[support=k]`` and ``steady_arm_height[support=k]`` (mode
  ``independent``), or ``steady_arm_height[support=k]`` (mode ``steady_arm_only``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..catenary.spec import Catenary

if TYPE_CHECKING:
    import chaospy

    from ..catenary.installation import Deviations

ERROR_TYPES = ("dropper_length", "dropper_spacing", "support_height")
SUPPORT_MODES = ("common", "independent", "steady_arm_only")
# The paper, sections 4.1-4.3: zero-mean normal errors.
DEFAULT_SIGMA = {"dropper_length": 6.6e-3, "dropper_spacing": 0.02, "support_height": 0.02}

DYNAMIC_OUTPUTS = (
    "nu",
    "t_cl_percent",
    "dz_max_mm",
    "f_max_n",
    "f_mean_n",
    "f_std_n",
    "f_stat_max_n",
    "f_stat_min_n",
    "ss_max_permille",
    "dss_max_permille",
    "nu_h",
    "nu_hhat",
)
STATIC_OUTPUTS = ("cw_height_std_mm", "cw_height_maxdev_mm")
OUTPUTS = DYNAMIC_OUTPUTS + STATIC_OUTPUTS
#: The unit of each output ("" for a ratio); the name's suffix says the same.
OUTPUT_UNITS = {
    "nu": "",
    "t_cl_percent": "%",
    "dz_max_mm": "mm",
    "f_max_n": "N",
    "f_mean_n": "N",
    "f_std_n": "N",
    "f_stat_max_n": "N",
    "f_stat_min_n": "N",
    "ss_max_permille": "‰",
    "dss_max_permille": "‰",
    "nu_h": "",
    "nu_hhat": "",
    "cw_height_std_mm": "mm",
    "cw_height_maxdev_mm": "mm",
}
GROUPINGS = ("type", "dropper", "span")


def group_labels(names: Sequence[str], by: str = "type") -> list[str]:
    """The group of each input name, for grouped Sobol' indices.

    Parameters
    ----------
    names : sequence of str
        Input names of an error space (see the module docstring).
    by : {"type", "dropper", "span"}
        ``"type"``: the error type (``dropper_length``, ``dropper_spacing``,
        ``support_height``, or ``messenger_support_height`` and ``steady_arm_height``);
        ``"dropper"``: the dropper's position in the span (``dropper=3``: that dropper in
        every span, both error types), the supports in one group ``support``; ``"span"``: the
        span (``span=7``), a support counted with the span it ends.

    Returns
    -------
    list of str
        One label per name.
    """
    if by not in GROUPINGS:
        raise ValueError(f"groups: expected 'type', 'dropper' or 'span', got {by!r}")
    out = []
    for name in names:
        if by == "type":
            out.append(name.split("[", 1)[0])
            continue
        dropper = re.search(r"\[dropper=(\d+)\]", name)
        if by == "dropper":
            out.append(f"dropper={dropper.group(1)}" if dropper else "support")
        else:
            span = re.search(r"\[(?:span|support)=(\d+)\]", name)
            out.append(f"span={span.group(1)}" if span else name)
    return out


def _factory(kind: str, value: Any) -> Callable[[], chaospy.Distribution]:
    """A maker of fresh marginals for one error type.

    chaospy tells variables apart by object identity, so every input needs its own
    distribution object: from a sigma [m] (a zero-mean normal), from a zero-argument callable
    returning a chaospy distribution, or from a univariate chaospy distribution (rebuilt from
    its ``repr``, which chaospy's univariate distributions support).
    """
    import chaospy

    if isinstance(value, chaospy.Distribution):
        text = repr(value)

        def rebuild() -> chaospy.Distribution:
            fresh = eval("chaospy." + text, {"chaospy": chaospy})
            return fresh

        try:
            probe = rebuild()
            ok = np.allclose([probe.mom(1), probe.mom(2)], [value.mom(1), value.mom(2)])
        except Exception:
            ok = False
        if not ok:
            raise ValueError(f"{kind}: cannot copy the distribution {text}; pass a callable "
                             "that makes a new one instead")
        return rebuild
    if callable(value):
        return value
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{kind}: expected a standard deviation in metres or a chaospy "
                         f"distribution, got {value!r}")
    if value < 0:
        raise ValueError(f"{kind}: the standard deviation must not be negative, got {value!r}")
    sigma = float(value)
    return lambda: chaospy.Normal(0.0, sigma)


@dataclass(frozen=True, eq=False)
class ErrorSpace:
    """The random installation errors of one catenary layout.

    Build it with :func:`error_space`.

    Attributes
    ----------
    names : tuple of str
        One name per random variable, in the documented order.
    kinds : tuple of str
        The deviation each variable drives: ``dropper_length``, ``dropper_spacing``,
        ``messenger_support``, ``steady_arm`` or ``support_height`` (both of the last two).
    index : ndarray of int
        Dropper or cantilever index (0-based) of each variable.
    span, slot : ndarray of int
        Span (1-based) and position within the span (1-based; 0 for supports).
    marginals : tuple of chaospy.Distribution
    fixed : dict of str to float
        Variables held at a value and left out of the random space.
    support_mode : str
    """

    catenary: Catenary
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    index: np.ndarray
    span: np.ndarray
    slot: np.ndarray
    marginals: tuple[chaospy.Distribution, ...]
    fixed: dict[str, float]
    fixed_kinds: dict[str, tuple[str, int]]
    support_mode: str
    description: dict[str, Any] = field(default_factory=dict)

    @property
    def n_inputs(self) -> int:
        """Number of random inputs."""
        return len(self.names)

    @property
    def distribution(self) -> chaospy.Distribution:
        """Joint distribution of the independent errors (chaospy ``J``)."""
        import chaospy

        return chaospy.J(*self.marginals)

    def group_names(self, by: str = "type") -> list[str]:
        """The group of each variable, for grouped Sobol indices (see :func:`group_labels`)."""
        return group_labels(self.names, by)

    def describe(self) -> dict[str, Any]:
        """The error space as plain JSON values, as a study's ledgers keep it.

        Returns
        -------
        dict
            ``names``, ``kinds``, ``span`` and ``slot`` (one per input), ``groups`` (the
            labels of every grouping of :data:`GROUPINGS`, one per input),
            ``support_mode``, ``fixed`` and ``distributions`` (the law of each error type).
        """
        return {"names": list(self.names), "kinds": list(self.kinds),
                "span": self.span.tolist(), "slot": self.slot.tolist(),
                "groups": {by: group_labels(self.names, by) for by in GROUPINGS},
                "support_mode": self.support_mode, "fixed": dict(self.fixed),
                "distributions": dict(self.description)}

    def salib_problem(self, groups: str | None = "type") -> dict[str, Any]:
        """A SALib problem for this space (bounds of the unit cube; see ``uq.sobol``).

        The design is drawn on the unit cube and mapped through the marginals' inverse CDFs,
        so any chaospy marginal works; ``dists``-free problems with unit bounds make that
        explicit.
        """
        problem: dict[str, Any] = {
            "num_vars": self.n_inputs,
            "names": list(self.names),
            "bounds": [[0.0, 1.0]] * self.n_inputs,
        }
        if groups:
            problem["groups"] = self.group_names(groups)
        return problem

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map unit-cube points ``(n, n_inputs)`` through the marginals' inverse CDFs."""
        u = np.atleast_2d(u)
        return np.column_stack([m.inv(u[:, j]) for j, m in enumerate(self.marginals)])

    def deviations(self, x: np.ndarray) -> Deviations:
        """The deviations of one sample ``x`` (n_inputs,) [m]."""
        from ..catenary.installation import Deviations

        d = Deviations.zeros(self.catenary)
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_inputs,):
            raise ValueError(f"expected {self.n_inputs} inputs, got shape {x.shape}")
        pairs = list(zip(self.kinds, self.index, x, strict=True))
        pairs += [(k, i, self.fixed[name]) for name, (k, i) in self.fixed_kinds.items()]
        for kind, i, v in pairs:
            if kind == "support_height":
                d.messenger_support[i] += v
                d.steady_arm[i] += v
            else:
                getattr(d, kind)[i] += v
        return d


def _variables(catenary: Catenary, kind: str, mode: str) -> list[tuple[str, str, int, int, int]]:
    """(name, deviation kind, index, span, slot) of every variable of one error type."""
    lay = catenary.layout
    out = []
    if kind in ("dropper_length", "dropper_spacing"):
        per = len(lay.dropper_positions)
        for i in range(lay.n_droppers):
            s, d = i // per + 1, i % per + 1
            out.append((f"{kind}[span={s}][dropper={d}]", kind, i, s, d))
        return out
    parts = {
        "common": [("support_height", "support_height")],
        "independent": [("messenger_support_height", "messenger_support"),
                        ("steady_arm_height", "steady_arm")],
        "steady_arm_only": [("steady_arm_height", "steady_arm")],
    }[mode]
    for name, dev in parts:
        for k in range(1, lay.n_spans):
            out.append((f"{name}[support={k}]", dev, k - 1, k, 0))
    return out


def error_space(
    catenary: Catenary,
    errors: Mapping[str, Any],
    *,
    support_mode: str = "common",
    fixed: Mapping[str, float] | None = None,
) -> ErrorSpace:
    """The random input space of a catenary's installation errors.

    Parameters
    ----------
    catenary : Catenary
    errors : mapping
        Error type (``dropper_length``, ``dropper_spacing``, ``support_height``) to a
        standard deviation [m] of a zero-mean normal, a chaospy distribution, or ``True`` for
        the paper's default (6.6 mm, 20 mm, 20 mm).
    support_mode : {"common", "independent", "steady_arm_only"}
        How a support height error moves the cantilever (section 4.3).
    fixed : mapping, optional
        Variable name to a fixed value [m]: those errors are held, not sampled.

    Raises
    ------
    ValueError
        For an unknown error type or support mode, a negative sigma, or a fixed variable
        that does not exist.
    """
    if support_mode not in SUPPORT_MODES:
        raise ValueError(f"support_mode: expected one of {', '.join(SUPPORT_MODES)}, "
                         f"got {support_mode!r}")
    fixed = dict(fixed or {})
    names, kinds, index, span, slot, marginals = [], [], [], [], [], []
    all_vars: dict[str, tuple[str, int]] = {}
    description = {}
    for kind, value in errors.items():
        if kind not in ERROR_TYPES:
            raise ValueError(f"errors: unknown error type {kind!r} "
                             f"(expected one of {', '.join(ERROR_TYPES)})")
        if value is True:
            value = DEFAULT_SIGMA[kind]
        make = _factory(kind, value)
        description[kind] = value if isinstance(value, float | int) else repr(make())
        for name, dev, i, s, d in _variables(catenary, kind, support_mode):
            all_vars[name] = (dev, i)
            if name in fixed:
                continue
            names.append(name)
            kinds.append(dev)
            index.append(i)
            span.append(s)
            slot.append(d)
            marginals.append(make())
    for name, value in fixed.items():
        if name not in all_vars:
            raise ValueError(f"fixed: no variable {name!r} in this error space")
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"fixed: {name} must be a number of metres, got {value!r}")
    return ErrorSpace(
        catenary=catenary,
        names=tuple(names),
        kinds=tuple(kinds),
        index=np.array(index, int),
        span=np.array(span, int),
        slot=np.array(slot, int),
        marginals=tuple(marginals),
        fixed={k: float(v) for k, v in fixed.items()},
        fixed_kinds={k: all_vars[k] for k in fixed},
        support_mode=support_mode,
        description=description,
    )
