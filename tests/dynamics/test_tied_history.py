"""The history operator as ``K_eff`` and one mass product (Rayleigh damping)."""

import dataclasses

import numpy as np
import pytest
from small_systems import two_wire_catenary

from uqcat.dynamics import Pantograph
from uqcat.dynamics.coupled import build_coupled
from uqcat.dynamics.kernels import BlockFactor, block_backward, history_forward


def model_of(cat):
    return build_coupled(cat, Pantograph.benchmark(), dt=1e-3, uplift=150.0,
                         contact_stiffness=5e4)


def test_one_step_equals_the_full_history_product():
    model = model_of(two_wire_catenary(n_spans=4, h_contact=0.5, h_messenger=1.5))
    tied = model.tied_history
    N = model.N
    rng = np.random.default_rng(7)
    state = rng.standard_normal(2 * N)
    extra = rng.standard_normal(N)
    r = model.keff_product(state[:N])
    U = BlockFactor.from_band(model.factor.ab)
    y = np.empty(N)
    history_forward(*tied.m_csr, *tied.tail_csr, tied.keff, tied.mass, model.coef.dt,
                    tied.reach, False, state.copy(), r, extra, U.start, U.lo, U.fptr, U.fwd, U.inv,
                    y)
    block_backward(U.start, U.hi, U.bptr, U.bwd, U.inv, y)
    rhs = model.H @ state + extra
    # r is the step's right-hand side, and y its solution
    assert np.max(np.abs(r - rhs)) <= 1e-13 * np.max(np.abs(rhs))
    x = model.factor.solve(rhs)
    assert np.max(np.abs(y - x)) <= 1e-12 * np.max(np.abs(x))


def test_the_advance_fused_with_the_step_is_newmarks():
    model = model_of(two_wire_catenary(n_spans=4, h_contact=0.5, h_messenger=1.5))
    tied = model.tied_history
    N, dt = model.N, model.coef.dt
    rng = np.random.default_rng(8)
    old = rng.standard_normal(2 * N)
    u_new = rng.standard_normal(N)
    extra = np.zeros(N)
    advanced = np.concatenate([u_new, (2.0 / dt) * (u_new - old[:N]) - old[N:]])
    U = BlockFactor.from_band(model.factor.ab)
    state, y = old.copy(), u_new.copy()
    r = model.keff_product(u_new)
    history_forward(*tied.m_csr, *tied.tail_csr, tied.keff, tied.mass, dt, tied.reach, True,
                    state, r, extra, U.start, U.lo, U.fptr, U.fwd, U.inv, y)
    assert np.array_equal(state, advanced)


def test_damping_that_is_not_rayleighs_is_refused():
    cat = two_wire_catenary(n_spans=3, h_contact=0.5, h_messenger=1.5)
    model = model_of(cat)
    # a history operator that no Rayleigh damping gives: one catenary entry changed
    H = model.H.tolil()
    H[0, 0] *= 1.01
    bad = dataclasses.replace(model, H=H.tocsr())
    with pytest.raises(ValueError, match="alpha_r M \\+ beta_r K"):
        _ = bad.tied_history
