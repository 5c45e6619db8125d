"""The brush tyre's simulator: J_A Ω' + b_t Ω = k ∫ (x - l) q dx, ψ' = Ω, with the contact of
`contact.py`. Each step of length dt integrates (ψ, Ω) by the classical Runge-Kutta scheme with
the tips' anchors frozen (the clamp applied to every stage's deformation), then advances the
tips: sliding tips are re-anchored on the limit and a new tip enters at x = a. Tips are spaced
V dt apart. Before t = 0 the wheel rolls straight (ψ ≡ 0, no deformation); at t = 0 it is
kicked to ψ(0) = psi0, Ω(0) = omega0 while the tips stick. Units: s, rad, rad/s, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import contact_kernels as kernels
from .brush_linear import reference_frequency
from .contact import REAR_RAMP, TipState, periodic_contact
from .simulate import Simulation


def default_time_step(p, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=40):
    """dt [s]: at least min_steps_per_delay steps per delay 2a/V and steps_per_period per
    natural period 2π/ω_ref."""
    delay = 2.0 * p.a / towing_speed
    period = 2.0 * np.pi / reference_frequency(p, caster_length)
    return float(min(delay / min_steps_per_delay, period / steps_per_period))


@dataclass
class CasterState:
    """Everything the simulator carries from one run (or treadmill speed step) to the next."""

    t: float
    psi: float
    Omega: float
    tips: TipState


def initial_state(p, psi0: float, omega0: float, spacing: float) -> CasterState:
    return CasterState(t=0.0, psi=float(psi0), Omega=float(omega0), tips=TipState.straight_rolling(p, spacing))


def simulate(
    p,
    towing_speed: float,
    caster_length: float,
    t_end: float,
    dt: float | None = None,
    state: CasterState | None = None,
    psi0: float = 0.0,
    omega0: float = 0.0,
    record_every: int = 1,
    on_step=None,
) -> Simulation:
    """Integrate for t_end seconds from `state` (default: straight rolling kicked to psi0, omega0).

    on_step(done_fraction) is called now and then (progress bars).
    """
    V, l = float(towing_speed), float(caster_length)
    dt = dt or default_time_step(p, V, l)
    n_steps = max(1, int(round(t_end / dt)))
    dt = t_end / n_steps
    st = state or initial_state(p, psi0, omega0, V * dt)
    J = p.inertia(l)
    x0, q0, psi0_, s = st.tips.x0, st.tips.q0, st.tips.psi0, st.tips.s
    psi, Om = float(st.psi), float(st.Omega)
    # the compiled loop runs in chunks (a multiple of record_every) so that progress can be told
    chunk = n_steps if on_step is None else max(record_every, (n_steps // 100) // record_every * record_every)
    pieces, done = [], 0
    while done < n_steps:
        m = min(chunk, n_steps - done)
        x0, q0, psi0_, s, psi, Om, psi_r, om_r, sl_r, x, q, sliding = kernels.rk4_run(
            p.a, p.sliding_coefficient, p.k, p.b_t, J, l, dt, V * dt, x0, q0, psi0_, s, psi, Om, m, record_every, REAR_RAMP
        )
        first = 0 if done == 0 else 1  # a chunk's row 0 is the previous chunk's last
        pieces.append((psi_r[first:], om_r[first:], sl_r[first:]))
        done += m
        if on_step is not None:
            on_step(done / n_steps)
    psi_rec, om_rec, sl_rec = (np.concatenate(col) for col in zip(*pieces, strict=True))
    t_rec = st.t + dt * record_every * np.arange(psi_rec.size)
    tips = TipState(x0=x0, q0=q0, psi0=psi0_, s=s)
    final = CasterState(t=st.t + n_steps * dt, psi=psi, Omega=Om, tips=tips)
    snapshot = dict(x=x, q=q, sliding=sliding)
    return Simulation(t_rec, psi_rec, om_rec, sl_rec, final, snapshot)


def state_on_orbit(p, towing_speed, caster_length, psi, Omega, period) -> CasterState:
    """The simulator's state at t = 0 on a periodic orbit given on a uniform mesh (ψ, Ω at
    t_i = i T/N): the tips of the periodic contact at t_0 (the patch and the last tip behind
    it), each anchored where it is now."""
    f = periodic_contact(p, towing_speed, caster_length, psi, period)
    keep = f.x[:, 0] >= -p.a
    keep[max(int(np.argmax(keep)) - 1, 0)] = True
    x = f.x[keep, 0].copy()
    q = np.where(x < -p.a, f.q_trial[keep, 0], f.q[keep, 0])  # behind the patch: unclamped
    tips = TipState(x0=x, q0=q, psi0=np.full(x.size, float(psi[0])), s=np.zeros(x.size))
    return CasterState(t=0.0, psi=float(psi[0]), Omega=float(Omega[0]), tips=tips)
