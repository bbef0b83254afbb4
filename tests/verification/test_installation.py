"""The paper's installation-error procedures (sections 4.1-4.3) on the static catenary."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from uqcat.catenary.assembly import build_model
from uqcat.catenary.installation import Deviations, apply_deviations
from uqcat.catenary.mesh import CONTACT, MESSENGER, nominal_dropper_x
from uqcat.catenary.statics import form_find, static_fixed


@pytest.fixture(scope="module")
def nominal(benchmark_catenary):
    return form_find(build_model(benchmark_catenary))


def _with(cat, **kw):
    d = Deviations.zeros(cat)
    for k, v in kw.items():
        getattr(d, k)[:] = v
    return d


def test_zero_deviations_reproduce_the_nominal_state(nominal):
    cat = nominal.model.catenary
    installed = apply_deviations(nominal, Deviations.zeros(cat))
    np.testing.assert_array_equal(installed.q, nominal.q)
    np.testing.assert_array_equal(installed.p, nominal.p)


def test_a_longer_dropper_lowers_the_contact_wire_there(nominal):
    cat = nominal.model.catenary
    per = len(cat.layout.dropper_positions)
    j = 9 * per + 4  # the mid-span dropper of span 10
    delta = 0.01
    dev = Deviations.zeros(cat)
    dev.dropper_length[j] = delta
    installed = apply_deviations(nominal, dev)
    dz = installed.contact_height_droppers - nominal.contact_height_droppers
    # the dropper pair splits delta between the two wires in proportion to their local
    # stiffness, about T_m / (T_m + T_c) = 0.44 of it goes to the contact wire
    split = cat.messenger.tension / (cat.messenger.tension + cat.contact.tension)
    assert -dz[j] == pytest.approx(split * delta, rel=0.1)
    mess = installed.q[nominal.model.mesh.node_dofs[MESSENGER, nominal.model.mesh.dropper_cols,
                                                      2]]
    mess0 = nominal.q[nominal.model.mesh.node_dofs[MESSENGER, nominal.model.mesh.dropper_cols,
                                                     2]]
    # the dropper got longer by delta (less its tension change over EA)
    assert (mess - mess0)[j] - dz[j] == pytest.approx(delta, rel=1e-2)
    # the effect fades within the span; beyond it, the messenger sliding along the track
    # (the model file's nominal) spreads a small change of its length over the spans
    far = np.abs(dz[[j - 1, j - 3, j - per, j - 2 * per]])
    assert far[0] > far[1]
    assert np.all(far[1:] < 0.01 * abs(dz[j]))


def test_dropper_sensitivity_matches_the_linearised_static_solution(nominal):
    """Finite differences of the static solution against K^-1 dr/dL (first order)."""
    model = nominal.model
    cat = model.catenary
    j = 5 * len(cat.layout.dropper_positions) + 2
    free = np.flatnonzero(~static_fixed(model))
    _, k = model.residual(nominal.q, nominal.p)
    dr = model.param_jacobian(nominal.q, nominal.p)[:, model.params.droppers.start + j]
    du = np.zeros(model.n_dofs)
    du[free] = -spla.spsolve(k[free][:, free].tocsc(), dr.toarray().ravel()[free])
    zc = model.mesh.node_dofs[CONTACT, model.mesh.dropper_cols, 2]
    h = 1e-4
    res = []
    for s in (+1, -1):
        dev = Deviations.zeros(cat)
        dev.dropper_length[j] = s * h
        res.append(apply_deviations(nominal, dev).q[zc])
    fd = (res[0] - res[1]) / (2 * h)
    np.testing.assert_allclose(fd, du[zc], atol=1e-4 * np.max(np.abs(fd)))
    assert fd[j] < 0


def test_common_support_shift_moves_the_wire_at_that_support(nominal):
    cat = nominal.model.catenary
    dev = Deviations.zeros(cat)
    k = 9  # cantilever at the end of span 10
    dev.messenger_support[k] = dev.steady_arm[k] = 0.02
    installed = apply_deviations(nominal, dev)
    dz = installed.contact_height_supports - nominal.contact_height_supports
    assert dz[k + 1] == pytest.approx(0.02, rel=0.2)
    mesh = nominal.model.mesh
    zm = mesh.node_dofs[MESSENGER, mesh.support_cols, 2]
    assert installed.q[zm][k + 1] - nominal.q[zm][k + 1] == pytest.approx(0.02, abs=1e-15)
    assert abs(dz[k - 2]) < 0.05 * dz[k + 1]


def test_steady_arm_only_leaves_the_messenger_support(nominal):
    cat = nominal.model.catenary
    dev = Deviations.zeros(cat)
    dev.steady_arm[4] = 0.02
    installed = apply_deviations(nominal, dev)
    mesh = nominal.model.mesh
    zm = mesh.node_dofs[MESSENGER, mesh.support_cols, 2]
    np.testing.assert_array_equal(installed.q[zm], nominal.q[zm])
    hz = mesh.hinge_dofs[:, 2]
    np.testing.assert_allclose(installed.q[hz] - nominal.q[hz], dev.steady_arm, atol=1e-15)
    # the hinged arm is soft against the wire: the wire follows the hinge only a little
    dz = installed.contact_height_supports - nominal.contact_height_supports
    assert 0 < dz[5] < 0.5 * 0.02


def test_spacing_procedure_keeps_nominal_lengths_at_moved_positions(small_catenary):
    nominal = form_find(build_model(small_catenary))
    rng = np.random.default_rng(5)
    dev = Deviations.zeros(small_catenary)
    dev.dropper_spacing[:] = rng.normal(0, 0.02, len(dev.dropper_spacing))
    installed = apply_deviations(nominal, dev)
    model = installed.model
    assert model is not nominal.model  # a new mesh
    xd = installed.q[model.mesh.node_dofs[CONTACT, model.mesh.dropper_cols, 0]]
    np.testing.assert_allclose(xd, nominal_dropper_x(small_catenary.layout) + dev.dropper_spacing,
                               atol=1e-4)
    np.testing.assert_array_equal(installed.dropper_lengths, nominal.dropper_lengths)
    # the moved droppers put the contact wire off its design height, by millimetres at most
    dz = installed.contact_height_droppers - nominal.contact_height_droppers
    assert 1e-6 < np.max(np.abs(dz)) < 5e-3


def test_bad_deviation_shapes_are_refused(small_catenary):
    nominal = form_find(build_model(small_catenary))
    dev = Deviations.zeros(small_catenary)
    bad = Deviations(dev.dropper_length[:-1], dev.dropper_spacing, dev.messenger_support,
                     dev.steady_arm)
    with pytest.raises(ValueError, match="dropper_length"):
        apply_deviations(nominal, bad)


def test_an_overshooting_newton_step_is_damped(nominal):
    """Trial 82 of studies/combined.toml (seed 15): support shifts up to 41 mm with the
    dropper errors. The full Newton step from the nominal state overshoots (the residual
    grew to 1.9e9 N before backtracking was added); the damped one converges."""
    from uqcat.model.error_space import error_space
    from uqcat.uq.sampling import design, spawn

    cat = nominal.model.catenary
    space = error_space(cat, {"dropper_length": 6.6e-3, "support_height": 0.02})
    x = design(space.distribution, 83, rng=spawn(15, "design"))[82]
    assert np.max(np.abs(x)) > 0.04
    installed = apply_deviations(nominal, space.deviations(x))
    assert installed.residual < 1e-4
    assert installed.iterations > 5  # the damped steps were needed


def test_the_line_search_does_not_stall_on_a_coarse_mesh(benchmark_catenary):
    """Trials 50 and 79 of studies/combined.toml on 1.2 m elements (the coarse model of
    the multifidelity study): backtracking judged by the largest residual entry stalled at
    steps of 1/64 (1.6e3 and 8.5e2 N left after 40 iterations); judged by the Euclidean
    norm, along which Newton's direction descends, both converge."""
    from uqcat.catenary.spec import vary
    from uqcat.model.error_space import error_space
    from uqcat.model.simulation import nominal_state
    from uqcat.uq.sampling import design, spawn

    cat = vary(benchmark_catenary, element_length=1.2)
    space = error_space(cat, {"dropper_length": 6.6e-3, "support_height": 0.02})
    X = design(space.distribution, 80, rng=spawn(15, "design"))
    nominal = nominal_state(cat)
    for i in (50, 79):
        installed = apply_deviations(nominal, space.deviations(X[i]))
        assert installed.residual < 1e-4
        assert installed.iterations < 30


def test_load_steps_reach_the_equilibrium_newton_misses(benchmark_catenary):
    """Trial 128 of studies/combined.toml on 1.2 m elements, the messenger held along the
    track (the nominal when the case was found; sliding, Newton solves it directly): from
    the nominal state, Newton stalls at 827 N with three droppers slack (their force law's
    kink within the step); the deviations applied in load steps reach the equilibrium, and
    on a trial Newton solves directly the load steps give the same state."""
    from uqcat.catenary.installation import installed_problem, solve_in_load_steps
    from uqcat.catenary.spec import vary
    from uqcat.catenary.statics import ConvergenceError, solve_static
    from uqcat.model.error_space import error_space
    from uqcat.model.simulation import nominal_state
    from uqcat.uq.sampling import design, spawn

    cat = vary(benchmark_catenary, element_length=1.2, messenger_along_track="fixed")
    space = error_space(cat, {"dropper_length": 6.6e-3, "support_height": 0.02})
    X = design(space.distribution, 129, rng=spawn(15, "design"))
    nominal = nominal_state(cat)
    hard = space.deviations(X[128])
    installed = apply_deviations(nominal, hard)
    assert installed.residual < 1e-4
    # the direct solve alone does fail on it
    model, start, end = installed_problem(nominal, hard)
    with pytest.raises(ConvergenceError):
        solve_static(model, *end)
    # an easy trial: one solve and four load steps agree
    easy = space.deviations(X[3])
    direct = apply_deviations(nominal, easy)
    model, start, end = installed_problem(nominal, easy)
    stepped = solve_in_load_steps(model, start, end, steps=(4,))
    assert np.max(np.abs(stepped.q - direct.q)) < 1e-8
