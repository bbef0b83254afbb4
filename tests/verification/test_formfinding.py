"""Form-finding (Eq. 2) meets every constraint; static equilibrium (Eq. 1) agrees with it."""

import numpy as np
import pytest

from uqcat.catenary import ancf
from uqcat.catenary.assembly import build_model
from uqcat.catenary.mesh import CONTACT, MESSENGER
from uqcat.catenary.spec import GRAVITY, vary
from uqcat.catenary.statics import form_find, solve_static, static_fixed


@pytest.fixture(scope="module")
def found(small_catenary):
    model = build_model(small_catenary)
    return form_find(model)


def test_contact_wire_at_design_height_and_positions(found):
    cat = found.model.catenary
    mesh = found.model.mesh
    np.testing.assert_allclose(found.contact_height_droppers, cat.layout.contact_height,
                               atol=1e-12)
    np.testing.assert_allclose(found.contact_height_supports, cat.layout.contact_height,
                               atol=1e-12)
    for wire in (MESSENGER, CONTACT):
        np.testing.assert_allclose(found.q[mesh.node_dofs[wire, :, 0]], mesh.x, atol=1e-12)
    # stagger at the steady arms
    y = found.q[mesh.node_dofs[CONTACT, mesh.support_cols, 1]]
    np.testing.assert_allclose(np.abs(y), cat.layout.stagger, atol=1e-12)
    assert np.all(np.sign(y[:-1]) != np.sign(y[1:]))


@pytest.mark.parametrize("along_track", ["fixed", "free"])
def test_wire_tensions_meet_their_design_values(found, along_track):
    """Held along the track, each span of the messenger is form-found to the design tension;
    sliding (the model file's nominal), the messenger as a whole is, and the supports'
    along-track balance spreads it over the spans."""
    if found.model.catenary.messenger_support.along_track != along_track:
        found = form_find(build_model(vary(found.model.catenary,
                                           messenger_along_track=along_track)))
    model = found.model
    cat, mesh = model.catenary, model.mesh
    n_el = mesh.n_elements
    t = ancf.mean_axial_force(found.q[model.wire_dofs], found.p[model.params.wires],
                              model.wire_ea)
    lengths = found.p[model.params.wires]
    c_mean = np.average(t[n_el:], weights=lengths[n_el:])
    assert c_mean == pytest.approx(cat.contact.tension, rel=1e-10)
    m_whole = np.average(t[:n_el], weights=lengths[:n_el])
    assert m_whole == pytest.approx(cat.messenger.tension, rel=1e-10)
    per_span_rel = 1e-10 if along_track == "fixed" else 1e-6
    for k in range(cat.layout.n_spans):
        sl = slice(mesh.support_cols[k], mesh.support_cols[k + 1])
        m_mean = np.average(t[:n_el][sl], weights=lengths[:n_el][sl])
        assert m_mean == pytest.approx(cat.messenger.tension, rel=per_span_rel)


def test_form_found_shape_is_a_static_equilibrium(found):
    r, _ = found.model.residual(found.q, found.p, tangent=False)
    free = ~static_fixed(found.model)
    assert np.max(np.abs(r[free])) < 1e-4  # N, against wire tensions of 2e4 N
    again = solve_static(found.model, found.q, found.p)
    assert np.max(np.abs(again.q - found.q)) < 1e-9


def test_droppers_in_tension_carrying_the_contact_wire(found):
    model = found.model
    cat = model.catenary
    n = found.dropper_tension
    assert np.all(n > 0)
    # vertical balance of one interior span: droppers + steady arms carry the contact wire
    per_span = len(cat.layout.dropper_positions)
    span_load = n[per_span:2 * per_span].sum()
    weight = (cat.contact.mass_per_length * cat.layout.span_length
              + per_span * (cat.droppers.clamp_mass_contact
                            + 0.5 * cat.droppers.mass_per_length * cat.layout.encumbrance)
              ) * GRAVITY
    # the arms at either end carry roughly half of the 4.5 m end bays, so the droppers carry
    # between 80 % and 100 % of the span's contact wire weight
    assert 0.8 * weight < span_load < weight


def test_messenger_agrees_with_a_string_polygon(found):
    """An independent check: a string under the dropper loads and its own weight.

    With horizontal tension H, the height below the chord is M(x) / H, M the bending moment
    of a simply supported beam under the same loads.
    """
    model = found.model
    cat, mesh = model.catenary, model.mesh
    lay = cat.layout
    span = 1
    per = len(lay.dropper_positions)
    n = found.dropper_tension[span * per:(span + 1) * per]
    loads = n + (cat.droppers.clamp_mass_messenger
                 + 0.5 * cat.droppers.mass_per_length * lay.encumbrance) * GRAVITY
    a = np.array(lay.dropper_positions)
    length = lay.span_length
    w = cat.messenger.mass_per_length * GRAVITY
    # horizontal tension of the span from the model: mean tension times mean cos(theta)
    cols = np.arange(mesh.support_cols[span], mesh.support_cols[span + 1] + 1)
    z = found.q[mesh.node_dofs[MESSENGER, cols, 2]]
    x = mesh.x[cols]
    cos = np.diff(x) / np.hypot(np.diff(x), np.diff(z))
    h = cat.messenger.tension * np.mean(cos)

    def moment(s):
        m = w * s * (length - s) / 2
        for p_i, a_i in zip(loads, a, strict=True):
            m += p_i * np.where(s <= a_i, s * (length - a_i), a_i * (length - s)) / length
        return m

    z_string = lay.contact_height + lay.encumbrance - moment(a) / h
    z_model = found.q[mesh.node_dofs[MESSENGER, mesh.dropper_cols[span * per:(span + 1) * per],
                                      2]]
    np.testing.assert_allclose(z_model, z_string, atol=2e-3)
    # the dropper lengths are the distance between the clamps, less the dropper stretch
    sl = slice(span * per, (span + 1) * per)
    dd = model.dropper_dofs[sl]
    distance = np.linalg.norm(found.q[dd[:, :3]] - found.q[dd[:, 3:]], axis=1)
    stretch = n / cat.droppers.ea * found.dropper_lengths[sl]
    np.testing.assert_allclose(found.dropper_lengths[sl] + stretch, distance, atol=1e-12)
    np.testing.assert_allclose(distance, z_model - lay.contact_height, atol=1e-5)


def test_presag_profile(small_catenary):
    cat = vary(small_catenary, presag=0.055)
    state = form_find(build_model(cat))
    lay = cat.layout
    s = np.array(lay.dropper_positions)
    expected = lay.contact_height - np.array([lay.presag_at(v) for v in s])
    np.testing.assert_allclose(state.contact_height_droppers[:len(s)], expected, atol=1e-12)
    assert state.contact_height_droppers[4] == pytest.approx(lay.contact_height - 0.055)


def test_sprung_messenger_support(small_catenary):
    cat = vary(small_catenary, messenger_support="spring")
    state = form_find(build_model(cat))
    mesh = state.model.mesh
    z = state.q[mesh.node_dofs[MESSENGER, mesh.support_cols, 2]]
    np.testing.assert_allclose(z, cat.layout.contact_height + cat.layout.encumbrance, atol=1e-12)
    # the spring's ground point sits below the support by the support load over the stiffness
    ground = state.q[state.model.spring_dofs[1:-1, 0]]
    assert np.all(ground > z[1:-1] + 1e-4)  # the spring is compressed: the support pushes up


def test_form_finding_reports_its_iterations(found):
    assert 1 <= found.iterations <= 10
    assert found.wall_s > 0
