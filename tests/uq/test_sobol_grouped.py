"""Grouped and multifidelity Sobol' indices on an analytic model with a multi-span layout.

``GroupedQuadratic.layered()`` has 208 inputs laid out as a catenary's errors are: two kinds
at 9 positions in each of 11 blocks (198) and a boundary input between neighbouring blocks
(10), with three groupings (kind: 99, 99, 10 inputs; position: 9 groups of 22 and the 10
boundaries; block: 10 of 19 and one of 18), an additive part weighted towards a central
window, quadratic terms, and interactions within and across the groups. Its grouped indices
are exact (orthogonal Hermite terms). The tests repeat the estimators over independently
scrambled designs and count how often the reported intervals hold the exact indices.
"""

from __future__ import annotations

import warnings
from collections import Counter

import numpy as np
import pytest

from uqcat.uq.analytic import GroupedQuadratic
from uqcat.uq.sobol import (
    MULTIFIDELITY,
    MULTIFIDELITY_COMBINED,
    SALTELLI_JANSEN,
    SobolResult,
    sobol_analyze,
    sobol_analyze_mf,
    sobol_design,
)

MODEL = GroupedQuadratic.layered(unit_inputs=True)
LOW = MODEL.perturbed(rng=3)  # the cheap model: correlation 0.976 with MODEL
GROUPINGS = ("kind", "position", "block")
REPS = 12
N_SINGLE = 256  # base samples of the single-fidelity estimator
N_HI, M_LO = 32, 256  # expensive and cheap base samples of the multifidelity estimator
RESAMPLES = 300


def test_the_layout_has_the_catenary_group_sizes():
    assert len(MODEL.input_names) == 208
    sizes = {by: Counter(MODEL.groups(by)) for by in GROUPINGS}
    assert sorted(sizes["kind"].values()) == [10, 99, 99]
    assert sizes["position"]["boundary"] == 10
    assert {v for k, v in sizes["position"].items() if k != "boundary"} == {22}
    assert sorted(sizes["block"].values()) == [18] + [19] * 10
    # interactions cross the groups of every grouping: first-order < total somewhere
    for by in GROUPINGS:
        _, first, total = MODEL.grouped_indices(by)
        assert np.all(first <= total + 1e-15) and np.any(total - first > 0.005)
        assert first.sum() < 1.0 <= total.sum()
    assert 0.97 < MODEL.correlation(LOW) < 0.98


def test_closed_form_variance_and_indices_against_a_large_sample():
    X, plan = sobol_design(None, 4096, groups=MODEL.groups("kind"), names=MODEL.input_names,
                           rng=11)
    Y = MODEL(X)
    y_ab = np.r_[Y[0::plan.step, 0], Y[plan.step - 1::plan.step, 0]]
    assert y_ab.var() == pytest.approx(MODEL.variance(), rel=0.06)
    res = sobol_analyze(plan, Y, rng=12, n_resamples=200)
    _, first, total = MODEL.grouped_indices("kind")
    assert np.abs(res.S1[0] - first).max() < 0.03
    assert np.abs(res.ST[0] - total).max() < 0.03


@pytest.mark.parametrize("groups", [None, ("a", "b", "a", "c", "b")])
@pytest.mark.parametrize("second_order", [False, True])
def test_the_design_is_salib_s_row_for_row(groups, second_order):
    from SALib.sample import sobol as salib_sample

    names = tuple(f"x{i + 1}" for i in range(5))
    ours, plan = sobol_design(None, 16, groups=groups, names=names,
                              calc_second_order=second_order, rng=np.random.default_rng(3))
    theirs = salib_sample.sample(plan.problem(), 16, calc_second_order=second_order,
                                 scramble=True, seed=np.random.default_rng(3))
    # the design on the open unit cube: SALib's rows, clipped off the faces
    theirs = np.clip(theirs, np.nextafter(0.0, 1.0), np.nextafter(1.0, 0.0))
    assert np.array_equal(ours, theirs)


def test_multifidelity_without_extra_cheap_runs_is_salib():
    X, plan = sobol_design(None, 64, groups=MODEL.groups("position"), names=MODEL.input_names,
                           rng=5)
    Y = MODEL(X)
    ref = sobol_analyze(plan, Y, rng=6, n_resamples=100)
    same = sobol_analyze_mf(plan, Y, Y, rng=6, n_resamples=100, first_order="saltelli2010")
    np.testing.assert_allclose(same.S1, ref.S1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(same.ST, ref.ST, rtol=0, atol=1e-12)
    # with more cheap runs, the expensive-only indices stay SALib's on the first N
    more = sobol_analyze_mf(plan, Y[: 16 * plan.step], LOW(X), rng=6, n_resamples=100,
                            first_order="saltelli2010")
    ref16 = sobol_analyze(plan, Y[: 16 * plan.step], rng=6, n_resamples=100)
    np.testing.assert_allclose(more.S1_hi, ref16.S1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(more.ST_hi, ref16.ST, rtol=0, atol=1e-12)
    assert more.estimator == MULTIFIDELITY and ref.estimator == SALTELLI_JANSEN
    # the combined first order (the default): its totals are the same, its first order a
    # weighted mean of Saltelli's and Janon's, so it moves off Saltelli's
    comb = sobol_analyze_mf(plan, Y[: 16 * plan.step], LOW(X), rng=6, n_resamples=100)
    assert comb.estimator == MULTIFIDELITY_COMBINED
    np.testing.assert_allclose(comb.ST, more.ST, rtol=0, atol=1e-12)
    assert not np.allclose(comb.S1, more.S1, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="first_order: expected one of combined"):
        sobol_analyze_mf(plan, Y, Y, first_order="janon")
    assert (more.n_base, more.n_base_lo) == (16, 64)
    assert more.n_evaluations_lo == 64 * plan.step
    back = SobolResult.from_json(more.to_json())
    assert np.array_equal(back.S1_hi, more.S1_hi) and back.n_base_lo == 64


@pytest.fixture(scope="module")
def repeated():
    """Every estimator over REPS independently scrambled designs, for each grouping."""
    out = {}
    for by in GROUPINGS:
        _, first, total = MODEL.grouped_indices(by)
        exact = np.r_[first, total]
        rows = {"single": [], "mf": [], "hi": [], "saltelli": []}
        for r in range(REPS):
            X, plan = sobol_design(None, M_LO, groups=MODEL.groups(by),
                                   names=MODEL.input_names, rng=1000 + r)
            Y = MODEL(X[: N_SINGLE * plan.step])
            s = sobol_analyze(plan, Y, rng=r + 1, n_resamples=RESAMPLES)
            mf = sobol_analyze_mf(plan, Y[: N_HI * plan.step], LOW(X[: M_LO * plan.step]),
                                  rng=r + 1, n_resamples=RESAMPLES)
            rows["single"].append((np.r_[s.S1[0], s.ST[0]], np.r_[s.S1_conf[0], s.ST_conf[0]]))
            rows["mf"].append((np.r_[mf.S1[0], mf.ST[0]], np.r_[mf.S1_conf[0], mf.ST_conf[0]]))
            rows["hi"].append((np.r_[mf.S1_hi[0], mf.ST_hi[0]],
                               np.r_[mf.S1_hi_conf[0], mf.ST_hi_conf[0]]))
            sa = sobol_analyze_mf(plan, Y[: N_HI * plan.step], LOW(X[: M_LO * plan.step]),
                                  rng=r + 1, n_resamples=RESAMPLES, first_order="saltelli2010")
            rows["saltelli"].append((np.r_[sa.S1[0], sa.ST[0]],
                                     np.r_[sa.S1_conf[0], sa.ST_conf[0]]))
        out[by] = {"exact": exact, **{k: (np.array([e for e, _ in v]), np.array([c for _, c in v]))
                                      for k, v in rows.items()}}
    return out


def _coverage(repeated, kind):
    hits = [np.abs(d[kind][0] - d["exact"]) <= d[kind][1] for d in repeated.values()]
    return float(np.mean(np.concatenate([h.ravel() for h in hits])))


def test_intervals_cover_the_exact_grouped_indices(repeated):
    # 95 % intervals, 12 designs x (6 + 20 + 22) indices of the three groupings:
    # measured 0.936 (single fidelity, N = 256) and 0.946 (multifidelity, N = 32, M = 256,
    # Saltelli's first order); over 40 designs (benchmarks/sobol_grouped.py) 0.949 and 0.939
    single = _coverage(repeated, "single")
    mf = _coverage(repeated, "mf")
    assert 0.90 <= single <= 0.99, single
    assert 0.88 <= mf <= 0.99, mf


def test_multifidelity_estimates_are_unbiased_and_reduce_the_variance(repeated):
    ratios = []
    for d in repeated.values():
        mf, hi = d["mf"][0], d["hi"][0]
        # the mean over the designs is the exact index within its sampling error
        se = mf.std(axis=0, ddof=1) / np.sqrt(REPS)
        assert np.all(np.abs(mf.mean(axis=0) - d["exact"]) <= 4 * se + 0.005)
        ratios.append(mf.var(axis=0).sum() / hi.var(axis=0).sum())
    # correlation 0.976, 8x the cheap base samples: 1 - (1 - 1/8) 0.976^2 = 0.17 for a mean
    # of the outputs; the index terms are less correlated (measured 0.11, 0.19, 0.20 by kind,
    # position, block)
    assert max(ratios) < 0.4, ratios
    # the bootstrap half-widths shrink with the variance
    for d in repeated.values():
        assert d["mf"][1].mean() < 0.7 * d["hi"][1].mean()


def test_the_combined_first_order_shrinks_a_large_index_s_error(repeated):
    """Saltelli's first-order estimator has a large variance for a large index (about
    S^2 + 2 S a base sample), Janon's a small one ((1 - S^2)^2); their combination keeps the
    better of the two. On the kind grouping's 0.784 index the standard deviation over 40
    designs went from 0.108 to 0.035 (``benchmarks/sobol_grouped.py``), on the small
    indices it stays as it was."""
    for by, d in repeated.items():
        k = len(MODEL.grouped_indices(by)[1])
        comb, salt = d["mf"][0][:, :k].var(axis=0), d["saltelli"][0][:, :k].var(axis=0)
        assert comb.sum() <= 1.15 * salt.sum(), (by, comb.sum() / salt.sum())
        if by == "kind":
            big = int(np.argmax(d["exact"][:k]))
            assert d["exact"][big] > 0.7 and comb[big] < 0.4 * salt[big]
        # the totals are the same estimator either way
        np.testing.assert_allclose(d["mf"][0][:, k:], d["saltelli"][0][:, k:], atol=1e-12)


def test_a_constant_output_has_no_indices_and_no_warnings():
    X, plan = sobol_design(None, 16, groups=MODEL.groups("kind"), names=MODEL.input_names,
                           rng=2)
    Y = np.column_stack([MODEL(X)[:, 0], np.zeros(len(X))])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = sobol_analyze(plan, Y, rng=3, n_resamples=50)
        mf = sobol_analyze_mf(plan, Y[: 8 * plan.step], Y, rng=3, n_resamples=50)
    for r in (res, mf):
        assert r.constant == (False, True)
        assert np.isfinite(r.S1[0]).all() and np.isnan(r.S1[1]).all()
        assert np.isnan(r.ST_conf[1]).all()


def test_multifidelity_refuses_what_it_cannot_use():
    X, plan = sobol_design(None, 16, groups=MODEL.groups("kind"), names=MODEL.input_names,
                           rng=2)
    Y = MODEL(X)
    with pytest.raises(ValueError, match="fewer than"):
        sobol_analyze_mf(plan, Y, Y[: 8 * plan.step])
    with pytest.raises(ValueError, match="multiple of the design step"):
        sobol_analyze_mf(plan, Y[:-1], Y)
    bad = Y.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="1 trials failed"):
        sobol_analyze_mf(plan, Y, bad)
