"""The registration and messenger support options: form-finding, statics, elasticity."""

from pathlib import Path

import numpy as np
import pytest

from uqcat.catenary import ancf
from uqcat.catenary.assembly import build_model
from uqcat.catenary.installation import Deviations, apply_deviations
from uqcat.catenary.mesh import CONTACT, MESSENGER
from uqcat.catenary.spec import GRAVITY, SteadyArm, vary
from uqcat.catenary.statics import form_find
from uqcat.dynamics.linearisation import static_elasticity

CATENARY_FILE = Path(__file__).resolve().parents[2] / "models" / "catenary" / "benchmark.toml"


@pytest.fixture(scope="module")
def sprung(small_catenary):
    return form_find(build_model(vary(small_catenary, steady_arm_kind="spring",
                                      steady_arm_stiffness=300.0)))


def test_sprung_registration_holds_the_wire_at_design_height_and_stagger(sprung):
    cat, mesh = sprung.model.catenary, sprung.model.mesh
    np.testing.assert_allclose(sprung.contact_height_supports, cat.layout.contact_height,
                               atol=1e-12)
    y = sprung.q[mesh.node_dofs[CONTACT, mesh.arm_cols, 1]]
    np.testing.assert_allclose(np.abs(y), cat.layout.stagger, atol=1e-12)
    # the spring carries the wire's support load: half of each bay to the first dropper
    # on either side (4.5 m in all) and the arm's weight; its foot sits load / k above
    z_wire = sprung.q[mesh.node_dofs[CONTACT, mesh.arm_cols, 2]]
    z_foot = sprung.q[mesh.hinge_dofs[:, 2]]
    load = (z_foot - z_wire) * 300.0  # spring force on the wire [N], up when positive
    first = cat.layout.dropper_positions[0]
    expected = (cat.contact.mass_per_length * first + cat.steady_arm.mass) * GRAVITY
    np.testing.assert_allclose(load, expected, rtol=0.02)


def test_sprung_registration_elasticity_follows_the_spring(small_catenary):
    soft = form_find(build_model(vary(small_catenary, steady_arm_kind="spring",
                                      steady_arm_stiffness=300.0)))
    stiff = form_find(build_model(vary(small_catenary, steady_arm_kind="spring",
                                       steady_arm_stiffness=1e5)))
    x = np.array([2 * small_catenary.layout.span_length])  # the central support
    e_soft, e_stiff = static_elasticity(soft, x)[0], static_elasticity(stiff, x)[0]
    assert e_soft > e_stiff > 0
    # the spring acts in parallel with the wires at that node (the wires' form-found shape
    # is the same): the support stiffness 1/e grows by the difference of the springs
    # (measured: 99,705.9 N/m against 99,700)
    assert 1 / e_stiff - 1 / e_soft == pytest.approx(1e5 - 300.0, rel=1e-4)


def test_support_height_error_moves_the_sprung_registration(sprung):
    cat = sprung.model.catenary
    dev = Deviations.zeros(cat)
    dev.steady_arm[1] = 0.02
    moved = apply_deviations(sprung, dev)
    dz = moved.contact_height_supports - sprung.contact_height_supports
    assert 0 < dz[2] < 0.02  # the wire follows its registration, less the wire's own pull


def test_messenger_free_along_track_carries_one_tension(small_catenary):
    cat = vary(small_catenary, messenger_along_track="free")
    state = form_find(build_model(cat))
    model, mesh = state.model, state.model.mesh
    n_el = mesh.n_elements
    t = ancf.mean_axial_force(state.q[model.wire_dofs], state.p[model.params.wires],
                              model.wire_ea)[:n_el]
    lengths = state.p[model.params.messenger]
    span_of = np.searchsorted(mesh.support_cols, mesh.element_cols[:, 0], side="right") - 1
    per_span = np.bincount(span_of, weights=t * lengths) / np.bincount(span_of, weights=lengths)
    # the supports' along-track balance makes the spans' tensions agree without a
    # constraint per span (the spans are alike, so they agree with the design value too)
    np.testing.assert_allclose(per_span, cat.messenger.tension, rtol=1e-3)
    x_sup = state.q[mesh.node_dofs[MESSENGER, mesh.support_cols, 0]]
    np.testing.assert_allclose(x_sup, mesh.x[mesh.support_cols], atol=1e-9)


def test_messenger_free_along_track_is_softer_at_mid_span(small_catenary):
    held = form_find(build_model(vary(small_catenary, messenger_along_track="fixed")))
    free = form_find(build_model(vary(small_catenary, messenger_along_track="free")))
    mid = np.array([1.5 * small_catenary.layout.span_length])
    # held, the sagging messenger span stretches when pushed up (Irvine's stiffening)
    assert static_elasticity(free, mid)[0] > 1.05 * static_elasticity(held, mid)[0]


def test_registration_kind_is_checked():
    with pytest.raises(ValueError, match="kind"):
        SteadyArm(mass=1.0, length=1.0, ea=2e7, kind="bracket")
    with pytest.raises(ValueError, match="stiffness"):
        SteadyArm(mass=1.0, length=1.0, ea=2e7, kind="spring")


def test_mid_span_elasticity_hangs_on_messenger_ea_only_when_held_along_track(
        benchmark_catenary):
    """A sagging messenger held along the track at every support is stiffened span by span
    by its own axial strain (Irvine's parameter about 5 on the benchmark), so the catenary's
    elasticity depends on the messenger's EA, a value of low confidence. Sliding at the
    supports, only the anchors 20 spans apart resist the strain and EA hardly matters: the
    linear tensioned-wire model of the benchmark data assumes exactly that."""
    from dataclasses import replace

    x = np.array([10.5 * benchmark_catenary.layout.span_length])

    def mid(cat, factor):
        m = replace(cat, messenger=replace(cat.messenger, ea=factor * cat.messenger.ea))
        return static_elasticity(form_find(build_model(m)), x)[0]

    held = vary(benchmark_catenary, messenger_along_track="fixed")
    free = vary(benchmark_catenary, messenger_along_track="free")
    change_held = mid(held, 2.0) / mid(held, 1.0) - 1
    change_free = mid(free, 2.0) / mid(free, 1.0) - 1
    assert change_held < -0.03
    assert abs(change_free) < 0.01


@pytest.mark.parametrize("old,new,key", [
    ('\nkind = "hinged"\n', '\nkind = "bracket"\n', "steady_arm.kind"),
    ('\nkind = "hinged"\n', '\nkind = "spring"\n', None),  # valid: the file's 300 N/m
    ('stiffness_n_per_m = 300.0', 'stiffness_n_per_m = 300.0\narm_kind = 1',
     "steady_arm.arm_kind"),
    ('\nalong_track = "free"', '\nalong_track = "sliding"', "messenger_support.along_track"),
])
def test_model_file_registration_keys(tmp_path, old, new, key):
    from uqcat.model.files import ModelFileError, load_catenary

    text = CATENARY_FILE.read_text()
    assert old in text
    path = tmp_path / "cat.toml"
    path.write_text(text.replace(old, new, 1))
    if key is None:
        assert load_catenary(path).steady_arm.kind == "spring"
        return
    with pytest.raises(ModelFileError, match=key.replace(".", r"\.")) as err:
        load_catenary(path)
    assert str(path) in str(err.value)


def test_sprung_registration_needs_a_stiffness(tmp_path):
    from uqcat.model.files import ModelFileError, load_catenary

    text = CATENARY_FILE.read_text().replace('\nkind = "hinged"\n', '\nkind = "spring"\n', 1)
    path = tmp_path / "cat.toml"
    path.write_text(text.replace("\nstiffness_n_per_m = 300.0", "\nstiffness_n_per_m = 0.0"))
    with pytest.raises(ModelFileError, match=r"steady_arm\.stiffness_n_per_m.*positive"):
        load_catenary(path)
