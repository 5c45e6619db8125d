"""The closed-form characteristic function and the semi-discretisation against it."""

import numpy as np
import pytest
from oracles import count_roots_right_of

from shimmy_cli.model import brush_linear, linear
from shimmy_cli.numerics import semidiscretisation as sd


@pytest.mark.parametrize("l", [0.0, 0.03, 0.05, 0.15, 0.3])
def test_static_stiffness_closed_form(undamped, l):
    p = undamped.model
    expected = 2 * p.k * p.a**2 * (l + p.a / 3)  # D(0), docs/theory.md
    assert linear.characteristic_function(p, 0.0, 1.0, l).real == pytest.approx(expected, rel=1e-12)
    # the series branch near z = 0 joins the closed form continuously
    assert linear.characteristic_function(p, 1e-3, 1.0, l).real == pytest.approx(expected, rel=1e-3)


def test_characteristic_function_against_direct_quadrature(damped):
    """D(λ) from the closed form equals J λ² + b λ + k I2 - ∫ w(θ) e^{-λθ} dθ done numerically."""
    p = damped.model
    V, l, lam = 0.7, 0.15, complex(-2.0, 40.0)
    theta = np.linspace(0.0, 2 * p.a / V, 200_001)
    w = p.k * (p.a - l) * V * (p.a - l - V * theta)
    integrand = w * np.exp(-lam * theta)
    integral = np.sum((integrand[1:] + integrand[:-1]) / 2 * np.diff(theta))
    J = p.inertia(l)
    direct = J * lam**2 + p.b_t * lam + p.k * (2 * p.a * l**2 + 2 * p.a**3 / 3) - integral
    assert complex(linear.characteristic_function(p, lam, V, l)) == pytest.approx(direct, rel=1e-8)


def test_derivatives_match_finite_differences(damped):
    p, V, l, lam = damped.model, 0.7, 0.15, complex(-1.0, 35.0)
    dlam, dV = linear.characteristic_derivatives(p, lam, V, l)
    e = 1e-6
    fd_lam = (linear.characteristic_function(p, lam + e, V, l) - linear.characteristic_function(p, lam - e, V, l)) / (2 * e)
    fd_V = (linear.characteristic_function(p, lam, V + e, l) - linear.characteristic_function(p, lam, V - e, l)) / (2 * e)
    assert complex(dlam) == pytest.approx(complex(fd_lam), rel=1e-6)
    assert complex(dV) == pytest.approx(complex(fd_V), rel=1e-6)


@pytest.mark.parametrize("cfg", ["undamped", "damped"])
def test_exact_boundaries_are_roots_on_the_imaginary_axis(cfg, request):
    p = request.getfixturevalue(cfg).model
    points = linear.exact_boundaries(p, 0.2, 0.1, 3.0)
    assert points
    for V, w in points:
        scale = p.k * brush_linear.second_moment(p, 0.2)
        assert abs(linear.characteristic_function(p, 1j * w, V, 0.2)) < 1e-9 * scale


@pytest.mark.parametrize("cfg, V, l", [("undamped", 0.5, 0.15), ("damped", 2.0, 0.1), ("damped", 0.9, 0.25)])
def test_growth_rate_converges_at_second_order(cfg, V, l, request):
    """ln ρ / h of the semi-discretised map → Re λ of the rightmost root of D, error ∝ h²."""
    p = request.getfixturevalue(cfg).model
    roots = linear.characteristic_roots(p, V, l)
    rightmost = roots[0]
    assert len(roots) == 1 or roots[1].real < rightmost.real - 0.3  # a clear rightmost mode
    # the oracle's rightmost root really is rightmost: no root of D right of it (argument principle)
    assert count_roots_right_of(p, V, l, re_min=rightmost.real + 1e-3) == 0
    errors = []
    for r in (20, 40, 80, 160):
        Phi, h = linear.semi_discretised_map(p, V, l, r)
        rho, lam = sd.rightmost_exponent(Phi, h)
        assert rho == pytest.approx(np.exp(lam.real * h))
        errors.append(abs(lam - rightmost))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.8) & (orders < 2.2)), orders
    assert errors[-1] < 1e-4 * abs(rightmost)


def test_characteristic_value_vanishes_at_eigenvalues(damped):
    p, V, l, r = damped.model, 0.8, 0.2, 30
    Phi, h = linear.semi_discretised_map(p, V, l, r)
    system = linear._state_space(p, V, l)
    z = np.linalg.eigvals(Phi)
    for zk in z[np.argsort(-np.abs(z))][:6]:
        assert abs(sd.characteristic_value(*system, r, zk)) < 1e-10
    assert abs(sd.characteristic_value(*system, r, 1.05 * z[0])) > 1e-4


@pytest.mark.parametrize("steps", [1, 2, 7, 400])
def test_closed_form_hat_weights_of_a_linear_kernel_equal_the_quadrature(steps):
    w0, w1, delay = 3.0e4, -2.5e5, 0.07
    quadrature = sd.hat_weights(lambda theta: w0 + w1 * theta, delay, steps)
    closed = sd.hat_weights((w0, w1), delay, steps)
    assert np.allclose(closed, quadrature, rtol=1e-13, atol=1e-13 * np.max(np.abs(quadrature)))
    assert np.isclose(closed.sum(), w0 * delay + w1 * delay**2 / 2, rtol=1e-13)  # the hats sum to 1


def test_maps_built_as_a_stack_equal_the_maps_built_one_by_one(damped):
    p, V, r = damped.model, 0.9, 40
    ls = np.linspace(0.0, 0.3, 7)
    single = np.stack([linear.semi_discretised_map(p, V, l, r)[0] for l in ls])
    assert np.array_equal(linear.semi_discretised_maps(p, V, ls, r), single)


def test_line_l_equals_a_is_neutral_without_damping(undamped):
    p = undamped.model
    for V in (0.2, 0.9, 2.5):
        Phi, h = linear.semi_discretised_map(p, V, p.a, 40)
        _, lam = sd.rightmost_exponent(Phi, h)
        assert abs(lam.real) < 1e-9
        assert lam.imag == pytest.approx(np.sqrt(p.k * brush_linear.second_moment(p, p.a) / p.inertia(p.a)), rel=1e-9)
        # off the line the motion is not neutral: the check above can fail
        Phi, h = linear.semi_discretised_map(p, V, p.a + 0.01, 40)
        assert abs(sd.rightmost_exponent(Phi, h)[1].real) > 1e-3


def test_step_blocks_against_scipy_expm(damped):
    """The compiled step blocks (Taylor scaling and squaring) against scipy's Padé expm of the
    augmented matrix [[A' h, b h, 0], [0, 0, 1], [0, 0, 0]], over steps from tiny to large."""
    from scipy.linalg import expm

    from shimmy_cli.numerics import characteristic_kernels as kernels

    A, b, c, (w0, _), _ = linear._state_space(damped.model, 0.3, 0.2)
    b, c = np.array(b), np.array(c)
    for h in (1e-6, 1e-3, 0.05, 1.0):
        P, gs, ge = kernels.step_blocks(A[None], b, c, np.array([w0 * 1e-3]), np.array([h]))
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2], M[2, 3] = (A + w0 * 1e-3 * np.outer(b, c)) * h, b * h, 1.0
        E = expm(M)
        scale = np.max(np.abs(E))
        assert np.max(np.abs(P[0] - E[:2, :2])) <= 1e-13 * scale
        assert np.max(np.abs(ge[0] - E[:2, 3])) <= 1e-13 * scale
        assert np.max(np.abs(gs[0] - (E[:2, 2] - E[:2, 3]))) <= 1e-13 * scale


def test_compiled_fft_equals_numpy():
    from shimmy_cli.numerics.characteristic_kernels import _fft

    rng = np.random.default_rng(3)
    for n in (64, 1024):
        x = rng.normal(size=n) + 1j * rng.normal(size=n)
        y = x.copy()
        _fft(y)
        np.testing.assert_allclose(y, np.fft.fft(x), rtol=0, atol=1e-12 * np.max(np.abs(y)))
