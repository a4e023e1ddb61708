"""CMDParams: validation (typed errors naming field and range), presets, derived matrices.

Known answers: the prototype's published values (m_p = 3.22 - 4 * 0.145, h from the combined
CoM, r_w = 0.02975), Table I of the paper (h = 0.072, r_w = 0.030), the paper's closed form
``Lambda = -(1/r_w) [cot(alpha); 1; l]`` and ``Lambda = B_hat^+ B``, and the identity
``B = B_hat @ Lambda`` (B is built from the virtual power of the torques, B_hat and Lambda from
the paper's printed form, so the identity is a real cross-check).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cmd_env.errors import ParameterError
from cmd_env.model import CMDParams

POSITIVE_FIELDS = ("m_p", "m_w", "h", "I_wx", "I_wyz", "r_w", "r_r", "g", "tau_max")
FRICTION_FIELDS = ("k_vw", "k_vr", "k_rw")
BAD_POSITIVE = (0.0, -1.0, math.nan, math.inf, -math.inf)
BAD_NONNEGATIVE = (-1e-6, -1.0, math.nan, math.inf)


def _raises_param_error(field: str, allowed_fragment: str, **changes) -> ParameterError:
    """Build CMDParams.paper(**changes); expect a ParameterError naming field and range."""
    with pytest.raises(ParameterError) as info:
        CMDParams.paper(**changes)
    err = info.value
    assert isinstance(err, ValueError)
    msg = str(err)
    assert err.field == field, msg
    assert f"parameter {field}=" in msg, msg
    assert allowed_fragment in msg, msg
    return err


def random_design(n_w: int, rng: np.random.Generator, **changes) -> CMDParams:
    """A random valid n_w-wheel design: distinct l, roller angles of random sign in 20..70 deg."""
    l = np.sort(rng.uniform(-0.25, 0.25, n_w))
    alpha = rng.choice([-1.0, 1.0], n_w) * np.radians(rng.uniform(20.0, 70.0, n_w))
    alpha[0], alpha[1] = abs(alpha[0]), -abs(alpha[1])  # guarantee mixed signs
    kw = dict(l=tuple(l), alpha=tuple(alpha), name=f"random{n_w}")
    kw.update(changes)
    return CMDParams.paper(**kw)


# ------------------------------------------------------------------------ validation


@pytest.mark.parametrize("field", POSITIVE_FIELDS)
@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_positive_fields_reject_nonpositive_and_nonfinite(field, value):
    _raises_param_error(field, "> 0", **{field: value})


@pytest.mark.parametrize("k", range(3))
@pytest.mark.parametrize("value", BAD_POSITIVE)
def test_pendulum_inertia_entries_must_be_positive_and_finite(k, value):
    I_p = list(CMDParams.paper().I_p)
    I_p[k] = value
    _raises_param_error(f"I_p[{k}]", "> 0", I_p=tuple(I_p))


@pytest.mark.parametrize("I_p", [(0.03, 0.05), (0.03, 0.05, 0.03, 0.01)])
def test_pendulum_inertia_needs_three_entries(I_p):
    _raises_param_error("I_p", "three", I_p=I_p)


@pytest.mark.parametrize("field", FRICTION_FIELDS)
@pytest.mark.parametrize("value", BAD_NONNEGATIVE)
def test_friction_coefficients_reject_negative_and_nonfinite(field, value):
    _raises_param_error(field, ">= 0", **{field: value})


@pytest.mark.parametrize("field", FRICTION_FIELDS)
def test_zero_friction_is_allowed(field):
    assert getattr(CMDParams.paper(**{field: 0.0}), field) == 0.0
    frictionless = CMDParams.paper().frictionless()
    assert (frictionless.k_vw, frictionless.k_vr, frictionless.k_rw) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("field", POSITIVE_FIELDS + FRICTION_FIELDS)
def test_non_numeric_scalar_is_a_parameter_error(field):
    _raises_param_error(field, "real number", **{field: "abc"})


def test_h_zero_only_with_explicit_opt_in():
    _raises_param_error("h", "> 0", h=0.0)
    p = CMDParams.paper(h=0.0, h_zero_ok=True)
    assert p.h == 0.0
    _raises_param_error("h", "> 0", h=-0.01, h_zero_ok=True)


@pytest.mark.parametrize("n_w", [0, 1, 2])
def test_fewer_than_three_wheels_rejected(n_w):
    l = tuple(np.linspace(-0.1, 0.1, n_w)) if n_w else ()
    alpha = tuple([math.pi / 4, -math.pi / 4][:n_w]) if n_w else ()
    _raises_param_error("l", "n_w >= 3", l=l, alpha=alpha)


@pytest.mark.parametrize(
    "l, alpha",
    [
        ((-0.1, 0.0, 0.1), (math.pi / 4, -math.pi / 4)),
        ((-0.1, 0.0, 0.1, 0.2), (math.pi / 4, -math.pi / 4, math.pi / 4)),
        ((-0.1, 0.0, 0.1), (math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4)),
    ],
)
def test_alpha_and_l_lengths_must_match(l, alpha):
    _raises_param_error("alpha", f"({len(l)} values", l=l, alpha=alpha)


@pytest.mark.parametrize("bad", [0.0, math.pi, -math.pi, 2 * math.pi])
def test_sin_alpha_zero_rejected(bad):
    alpha = (math.pi / 4, bad, math.pi / 4, -math.pi / 4)
    _raises_param_error("alpha[1]", "sin(alpha) != 0", alpha=alpha)


@pytest.mark.parametrize("bad", [math.pi / 2, -math.pi / 2, 3 * math.pi / 2])
def test_cos_alpha_zero_rejected(bad):
    alpha = (math.pi / 4, -math.pi / 4, bad, -math.pi / 4)
    _raises_param_error("alpha[2]", "cos(alpha) != 0", alpha=alpha)


@pytest.mark.parametrize("field", ["l", "alpha"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_nonfinite_wheel_geometry_rejected(field, value):
    base = list(getattr(CMDParams.paper(), field))
    base[3] = value
    _raises_param_error(f"{field}[3]", "finite", **{field: tuple(base)})


@pytest.mark.parametrize(
    "l, alpha, why",
    [
        # all rows identical: rank 1
        ((0.05, 0.05, 0.05), (math.pi / 4,) * 3, "3 wheels, same alpha and same l"),
        # equal roller angles: the cot(alpha) column is a multiple of the ones column
        ((-0.1, -0.03, 0.03, 0.1), (math.pi / 4,) * 4, "4 wheels, same alpha"),
        # equal positions: the l column is a multiple of the ones column
        ((0.02,) * 4, (math.pi / 4, -math.pi / 4) * 2, "4 wheels, same l"),
    ],
)
def test_rank_deficient_kinematics_rejected(l, alpha, why):
    err = _raises_param_error("alpha/l", "rank 3", l=l, alpha=alpha)
    assert "rank is" in str(err), why


@pytest.mark.parametrize("r_r", [0.030, 0.031, 1.0])
def test_roller_radius_must_be_below_wheel_radius(r_r):
    _raises_param_error("r_r", "r_r < r_w", r_r=r_r)


@pytest.mark.parametrize("model", ["coulomb", "", "Rayleigh", None])
def test_unknown_friction_model_rejected(model):
    err = _raises_param_error("friction", "one of", friction=model)
    assert "rayleigh" in str(err) and "eq23" in str(err)


@pytest.mark.parametrize("name", ["papr", "", "Paper", "watson"])
def test_unknown_preset_rejected(name):
    with pytest.raises(ParameterError) as info:
        CMDParams.preset(name)
    assert isinstance(info.value, ValueError)
    assert info.value.field == "preset"
    msg = str(info.value)
    assert "paper" in msg and "prototype" in msg


def test_replace_validates_again():
    with pytest.raises(ParameterError):
        CMDParams.paper().replace(m_p=-2.0)
    with pytest.raises(ParameterError):
        CMDParams.paper().replace(alpha=(0.0,) * 4)


# ------------------------------------------------------------------------ presets


def test_prototype_known_values():
    p = CMDParams.prototype()
    assert p.name == "prototype"
    assert p.n_w == 4
    assert p.m_p == pytest.approx(2.64, abs=1e-12)
    assert p.m_w == 0.145
    assert p.h == pytest.approx(4 * 0.145 * 0.07 / 2.64 + 0.07, rel=1e-12)
    assert p.h == pytest.approx(0.0854, abs=5e-5)
    assert p.r_w == 0.02975
    assert p.l == (-0.105, -0.063, 0.063, 0.105)
    np.testing.assert_allclose(np.degrees(p.alpha), [45, -45, 45, -45], atol=1e-12)
    # total mass of body plus wheels is the prototype's 3.22 kg
    assert p.m_p + p.n_w * p.m_w == pytest.approx(3.22, abs=1e-12)


def test_paper_known_values():
    p = CMDParams.paper()
    assert p.name == "paper"
    assert p.n_w == 4
    assert p.m_p == 2.64
    assert p.m_w == 0.145
    assert p.h == 0.072
    assert p.r_w == 0.030
    assert p.r_r < p.r_w
    assert p.l == (-0.105, -0.063, 0.063, 0.105)
    np.testing.assert_allclose(np.degrees(p.alpha), [45, -45, 45, -45], atol=1e-12)
    assert p.friction == "rayleigh"


@pytest.mark.parametrize("name", ["paper", "prototype"])
def test_preset_by_name_and_with_changes(name):
    assert CMDParams.preset(name) == getattr(CMDParams, name)()
    changed = CMDParams.preset(name, m_p=3.0)
    assert changed.m_p == 3.0
    assert changed.replace(m_p=CMDParams.preset(name).m_p) == CMDParams.preset(name)


@pytest.mark.parametrize("name", ["paper", "prototype"])
def test_presets_are_hashable_and_equal_by_value(name):
    a, b = CMDParams.preset(name), CMDParams.preset(name)
    assert a is not b
    assert a == b and hash(a) == hash(b)
    _ = a.Lambda, a.B, a.Lambda_pinv  # filling the cached properties must not change identity
    assert a == b and hash(a) == hash(b)
    assert len({a, b, CMDParams.preset(name, m_p=3.0)}) == 2
    assert {a: 1}[b] == 1


def test_sequences_are_normalised_to_float_tuples():
    p = CMDParams.paper(l=np.array([-0.1, -0.05, 0.05, 0.1]), alpha=[0.5, -0.5, 0.5, -0.5])
    assert isinstance(p.l, tuple) and isinstance(p.alpha, tuple) and isinstance(p.I_p, tuple)
    assert all(type(x) is float for x in p.l + p.alpha + p.I_p)
    hash(p)


@pytest.mark.parametrize("field", ["m_p", "h", "l", "alpha", "friction"])
def test_frozen(field):
    p = CMDParams.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(p, field, getattr(p, field))


@pytest.mark.parametrize("attr", ["Lambda", "Lambda_pinv", "B_hat", "B", "kinematic_matrix"])
def test_derived_arrays_cannot_be_mutated_in_place(attr):
    """A frozen parameter set must not be corruptible through its cached derived arrays."""
    p = CMDParams.paper()
    fresh = getattr(CMDParams.paper(), attr).copy()
    arr = getattr(p, attr)
    try:
        arr[0, 0] = 123.0
    except ValueError:
        pass  # read-only array: the intended behaviour
    np.testing.assert_array_equal(getattr(p, attr), fresh)


# ------------------------------------------------------------------------ derived matrices

DESIGNS = [
    pytest.param(lambda: CMDParams.paper(), id="paper"),
    pytest.param(lambda: CMDParams.prototype(), id="prototype"),
    *[
        pytest.param(lambda n=n, s=s: random_design(n, np.random.default_rng(s)), id=f"rand{n}-{s}")
        for n in (3, 5, 6)
        for s in (0, 1, 2)
    ],
]


@pytest.mark.parametrize("make", DESIGNS)
def test_B_equals_B_hat_Lambda(make):
    p = make()
    assert p.B.shape == (4, p.n_w)
    assert p.B_hat.shape == (4, 3)
    assert p.Lambda.shape == (3, p.n_w)
    scale = np.max(np.abs(p.B))
    atol = 4 * np.finfo(float).eps * scale
    np.testing.assert_allclose(p.B, p.B_hat @ p.Lambda, rtol=0, atol=atol)


@pytest.mark.parametrize("make", DESIGNS)
def test_Lambda_closed_form_and_paper_definition(make):
    p = make()
    a, l = np.asarray(p.alpha), np.asarray(p.l)
    expected = -np.vstack([1 / np.tan(a), np.ones_like(a), l]) / p.r_w
    np.testing.assert_allclose(p.Lambda, expected, rtol=1e-14, atol=0)
    np.testing.assert_allclose(p.kinematic_matrix, p.Lambda.T, rtol=0, atol=0)
    # the paper's construction: Lambda = B_hat^+ B
    np.testing.assert_allclose(np.linalg.pinv(p.B_hat) @ p.B, p.Lambda, rtol=1e-12, atol=1e-12)
    # B_hat's last row: the reaction torque on the pendulum is r_w times the b_y force
    np.testing.assert_allclose(p.B_hat[3], [0.0, p.r_w, 0.0], rtol=0, atol=0)
    # the pendulum row of B: every motor torque reacts on the pendulum with -1
    np.testing.assert_allclose(p.B[3], -np.ones(p.n_w), rtol=0, atol=1e-15)


@pytest.mark.parametrize("make", DESIGNS)
def test_Lambda_pinv_is_the_minimum_norm_right_inverse(make):
    p = make()
    np.testing.assert_allclose(p.Lambda @ p.Lambda_pinv, np.eye(3), atol=1e-12)
    # minimum norm: tau = Lambda^+ u lies in the row space of Lambda
    u = np.array([0.3, -1.2, 0.05])
    tau = p.Lambda_pinv @ u
    coeff, *_ = np.linalg.lstsq(p.Lambda.T, tau, rcond=None)
    np.testing.assert_allclose(p.Lambda.T @ coeff, tau, atol=1e-14)
    assert np.linalg.matrix_rank(p.kinematic_matrix) == 3
