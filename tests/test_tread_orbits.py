"""Periodic orbits of the caster on the string with a brush tread (`model.tread_periodic`): the
periodic contact's exact Jacobian against its difference quotients, collocation cycles against
the simulator's (a different discretisation: Runge-Kutta steps, tips a step apart), and the
multipliers against what the simulator does near the cycles. The caster is not the paper's."""

from __future__ import annotations

import numpy as np
import pytest

from shimmy_cli.model import linear
from shimmy_cli.model import tread_periodic as tp
from shimmy_cli.model.hopf import hopf_quantities
from shimmy_cli.model.orbit import OrbitProblem
from shimmy_cli.model.parameters import ModelParameters
from shimmy_cli.model.simulate import late_amplitude
from shimmy_cli.model.stretched_string import StringTreadParameters
from shimmy_cli.numerics.collocation import PeriodicMesh
from shimmy_cli.numerics.floquet import multipliers

BRUSH = ModelParameters(mass=4.0, J_C=0.12, lC_over_l=0.8, k=200000.0, Fz=60.0, mu=0.9, a=0.06, b_t=0.3)
TREAD = StringTreadParameters(**BRUSH.as_dict(), sigma=0.03, k_tread=5.0e5)
L = 0.15


def _crossings():
    """((V_sub, ω_sub), (V_super, ω_super)) at L: the subcritical crossing first."""
    return linear.exact_boundaries(TREAD, L, 0.2, 3.0)


def _cycle_of_simulator(V, t_end, kick, **options):
    """(amplitude, period) of the cycle a kicked run settles on (its last quarter)."""
    run = TREAD.simulate(V, L, t_end, psi0=kick, **options)
    tail = run.t > 0.75 * t_end
    up = np.flatnonzero((run.psi[:-1] < 0) & (run.psi[1:] >= 0) & tail[:-1])
    # the period from interpolated upward zero crossings
    times = run.t[up] - run.psi[up] * (run.t[up + 1] - run.t[up]) / (run.psi[up + 1] - run.psi[up])
    return late_amplitude(run.t, run.psi, 0.25), float(np.mean(np.diff(times)))


@pytest.mark.parametrize("amplitude", [0.004, 0.03])
def test_the_periodic_contacts_jacobian_is_its_difference_quotient(amplitude):
    """∂M/∂ψ (the periodic closure of the one-pass linearisation) and ∂M/∂T against central
    differences of the periodic torque, with sliding at the rear edge (the smaller amplitude)
    and over most of the patch (the larger)."""
    N, V, T = 60, 1.2, 0.12
    th = np.arange(N) / N
    psi = amplitude * (np.sin(2 * np.pi * th) + 0.3 * np.cos(4 * np.pi * th + 0.4))
    jac, dT, dV = TREAD.periodic_torque_derivatives(V, L, psi, T)
    sliding = tp.periodic_contact(TREAD, V, L, psi, T).records[4].sum(axis=1)
    assert sliding.max() > (0 if amplitude < 0.01 else tp.periodic_contact(TREAD, V, L, psi, T).patch.size // 3)
    eps = 1e-7 * amplitude
    fd = np.empty((N, N))
    for j in range(N):
        e = np.zeros(N)
        e[j] = eps
        fd[:, j] = (TREAD.periodic_torque(V, L, psi + e, T) - TREAD.periodic_torque(V, L, psi - e, T)) / (2 * eps)
    assert np.max(np.abs(jac - fd)) < 1e-5 * np.max(np.abs(fd))
    hT = 1e-6 * T
    fd_T = (TREAD.periodic_torque(V, L, psi, T + hT) - TREAD.periodic_torque(V, L, psi, T - hT)) / (2 * hT)
    assert np.max(np.abs(dT - fd_T)) < 1e-3 * np.max(np.abs(fd_T))
    assert np.allclose(dV, dT * T / V)  # M depends on V and T through the spacing V T / N only


def test_a_collocation_cycle_is_the_simulators_cycle_and_its_multiplier_its_decay():
    """Below the supercritical crossing the simulator settles on a stable cycle: the collocation
    cycle from a rough guess agrees with it (amplitude and period within 0.5 %, the simulator on
    160 tips per patch); its trivial multiplier is within 2e-2 of 1 on two meshes (the sliding
    zones' edges jump from tip to tip: the error does not fall steadily with the mesh), the
    leading multiplier (real) agrees between them, and it is the rate at which the simulator's
    peaks approach the cycle."""
    _, (V_super, _) = _crossings()
    V = 0.9 * V_super
    amp, period = _cycle_of_simulator(V, 12.0, 0.01, dt=TREAD.default_time_step(V, L, min_steps_per_delay=160))
    coarse = OrbitProblem(TREAD, L, PeriodicMesh(20, 3))
    u, ok = coarse.solve(V, coarse.guess(1.3 * amp, 2 * np.pi / (1.1 * period)))
    assert ok
    problem = OrbitProblem(TREAD, L, PeriodicMesh(40, 3))
    theta = problem.mesh.points
    guess = problem.vector({k: coarse.mesh.evaluate(v, theta) for k, v in coarse.columns(u).items()}, u[-1])
    u_fine, ok = problem.solve(V, guess)
    assert ok
    assert problem.amplitude(u_fine) == pytest.approx(amp, rel=5e-3)
    assert u_fine[-1] == pytest.approx(period, rel=5e-3)
    m_coarse, m = multipliers(coarse.monodromy(u, V)), multipliers(problem.monodromy(u_fine, V))
    assert max(m_coarse.trivial_error, m.trivial_error) < 0.02
    mu = m.values[np.argsort(-np.abs(m.values))]
    leading = mu[np.abs(mu - 1) > 2 * m.trivial_error][0]
    assert abs(leading.imag) < 1e-9 and 0.5 < leading.real < 1.0
    assert m_coarse.mu_max == pytest.approx(m.mu_max, abs=0.02)
    # the simulator from the cycle, kicked: its peaks approach the cycle by the leading multiplier
    T = u_fine[-1]
    cols = problem.columns(u_fine)
    state = TREAD.state_on_orbit(V, L, cols["psi"], cols["Omega"], T)
    state.Omega *= 1.05
    run = TREAD.simulate(V, L, 32 * T, state=state)
    k = (run.t / T).astype(int)
    peaks = np.zeros(k.max() + 1)
    np.maximum.at(peaks, k, np.abs(run.psi))
    steps = np.abs(np.diff(peaks[:-1]))[4:28]
    rate = np.exp(np.polyfit(np.arange(steps.size), np.log(steps), 1)[0])
    assert rate == pytest.approx(leading.real, abs=0.03)


def test_the_cone_cycle_below_a_subcritical_crossing_is_unstable_and_separates():
    """Just below the subcritical crossing the collocation cycle from the Hopf cone has a
    multiplier outside the unit circle, and the simulator started inside it (ψ and Ω scaled by
    0.8) decays, outside it (1.2) grows: the cycle is the threshold between the two."""
    (V_sub, w_sub), _ = _crossings()
    V = 0.98 * V_sub
    _, delta, cone = hopf_quantities(TREAD, V_sub, L, w_sub)
    assert delta > 0
    r0 = cone * (V - V_sub)
    problem = OrbitProblem(TREAD, L, PeriodicMesh(40, 3))
    u, ok = problem.solve(V, problem.guess(r0, w_sub))
    assert ok and 0.5 * r0 < problem.amplitude(u) < 2 * r0
    assert multipliers(problem.monodromy(u, V)).mu_max > 1.0
    cols, T = problem.columns(u), u[-1]
    late = []
    for scale in (0.8, 1.2):
        state = TREAD.state_on_orbit(V, L, scale * cols["psi"], scale * cols["Omega"], T)
        run = TREAD.simulate(V, L, 16.0, state=state)
        late.append([late_amplitude(run.t[run.t <= t], run.psi[run.t <= t], 0.1) for t in (8.0, 16.0)])
    r = problem.amplitude(u)
    (inside_8, inside_16), (_, outside) = late
    assert inside_16 < inside_8 < 0.8 * r and outside > 3 * r


def test_a_branch_leaves_its_subcritical_hopf_point_towards_larger_cycles():
    """At σ = 10 mm the first cycle on the cone of the subcritical crossing differs in shape
    from a sinusoid enough that the old choice of the first step (towards a sinusoid of a
    larger amplitude) went back to the Hopf point. The branch's first steps must grow the
    cycle with V moving away from the crossing (below it: subcritical), as the cone says."""
    from dataclasses import replace

    from shimmy_cli.analysis.branches import follow_branch
    from shimmy_cli.config import ContinuationSettings

    p = replace(TREAD, sigma=0.01)
    (V_sub, w_sub), _ = linear.exact_boundaries(p, L, 0.3, 0.6)[:2]
    _, delta, cone = hopf_quantities(p, V_sub, L, w_sub)
    assert delta > 0 and cone < 0
    s = ContinuationSettings(caster_lengths=(L,), v_min=0.3, v_max=0.6, max_points=4)
    branch = follow_branch(OrbitProblem(p, L, PeriodicMesh(40, 3)), V_sub, w_sub, cone, s)
    V = np.array([pt.p for pt in branch.points])
    psi_max = np.array([pt.data["psi_max"] for pt in branch.points])
    assert len(V) == 4 and np.all(np.diff(V) < 0) and np.all(np.diff(psi_max) > 0) and V[-1] < V_sub
