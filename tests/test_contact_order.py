"""The contact torque's convergence for a prescribed periodic yaw history, as the mesh (and with
it the tips' spacing V T / N) is refined: second order, with and without sliding. Linear
interpolation between tips limits the torque, and so the collocation of degree 3, to second
order; the first order seen on some orbits' trivial multiplier comes from the orbits'
non-smooth instants, not from the patch. Caster not the paper's: a = 0.06 m."""

from dataclasses import replace

import numpy as np
import pytest

from shimmy_cli.model import contact

V, L, T = 0.8, 0.12, 0.13  # m/s, m, s
MESHES = (40, 80, 160, 320)


@pytest.fixture(scope="module")
def caster(damped):
    return replace(damped.model, a=0.06)


def _torque(p, N, amplitude, sliding):
    t = np.arange(N) / N * T
    psi = amplitude * (np.cos(2 * np.pi * t / T) + 0.3 * np.sin(4 * np.pi * t / T + 0.4))
    return contact.periodic_integrals(p, V, L, psi, T, sliding=sliding)[0]


def _orders(errors):
    return np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))


def test_the_linear_contact_converges_at_second_order_to_the_characteristic_functions_torque(caster):
    """Without sliding, at 1e-5 rad (the exact kinematics' nonlinearity ~1e-10 relative), the
    torque of each harmonic ψ = Re(A e^{iωt}) is Re(A H(iω) e^{iωt}) with H = J λ² + b_t λ - D(λ),
    D the closed-form characteristic function."""
    p, A = caster, 1e-5
    errors = []
    for N in MESHES:
        t = np.arange(N) / N * T
        exact = 0.0
        for amp, k, phase in ((1.0, 1, 0.0), (-0.3j, 2, 0.4)):  # cos and 0.3 sin(2 ω t + 0.4)
            lam = 2j * np.pi * k / T
            H = p.inertia(L) * lam**2 + p.b_t * lam - p.characteristic(lam, V, L)
            exact = exact + np.real(A * amp * np.exp(1j * phase) * H * np.exp(lam * t))
        M = _torque(p, N, A, sliding=False)
        errors.append(np.max(np.abs(M - exact)) / np.max(np.abs(exact)))
    assert errors[-1] < 1e-5
    assert np.all((_orders(errors) > 1.8) & (_orders(errors) < 2.3)), errors


def test_the_sliding_contact_converges_at_second_order(caster):
    """With sliding (0.02 rad: a rear sliding zone over much of the period), against the same
    history on 8 times the finest mesh (its error a 64th of the finest mesh's)."""
    p, A = caster, 0.02
    reference = _torque(p, 8 * MESHES[-1], A, sliding=True)
    assert np.mean(np.abs(reference)) > 0  # the contact carries torque
    lin = _torque(p, 8 * MESHES[-1], A, sliding=False)
    assert np.max(np.abs(reference - lin)) > 0.05 * np.max(np.abs(lin))  # sliding matters here
    errors = []
    for N in MESHES:
        M = _torque(p, N, A, sliding=True)
        errors.append(np.max(np.abs(M - reference[:: 8 * MESHES[-1] // N])) / np.max(np.abs(reference)))
    assert np.all(_orders(errors) > 1.8), errors
