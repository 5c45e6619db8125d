"""The simulator of the caster on the string with a brush tread: J_A Ω' + b_t Ω = M, ψ' = Ω,
M from the tread's contact (`tread_contact`). Each step of length dt integrates (ψ, Ω) by the
classical Runge-Kutta scheme with the tips' ground positions frozen (the contact solved at
every stage), then re-anchors the sliding tips on their limits and moves every tip one
spacing V dt back; a tip enters at the leading edge where the carcass is. Before t = 0 the
wheel rolls straight (no deformation); at t = 0 it is kicked to ψ(0) = psi0, Ω(0) = omega0
while the tips stick. Units: s, rad, rad/s, m/s.

The same stepping with ψ(t) prescribed gives the torque's first harmonic for δ
(`torque_first_harmonic`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import tread_kernels as kernels
from .simulate import Simulation
from .tread_contact import TreadPatch, stations

MIN_STEPS_PER_DELAY = 80  # tips per patch by default: twice the brush's


def default_time_step(p, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=MIN_STEPS_PER_DELAY):
    """dt [s]: at least min_steps_per_delay steps per delay 2a/V (tips per patch) and
    steps_per_period per natural period 2π/ω_ref. The tread's cycles converge at second order
    in dt, but a sliding zone spans few tips: two cycles of paper-damped-tread were 1.2 % and 7 %
    from their amplitudes at 320 tips per patch with 40, 0.3 % and 3 % with 80."""
    period = 2.0 * np.pi / p.reference_frequency(caster_length)
    return float(min(p.delay(towing_speed) / min_steps_per_delay, period / steps_per_period))


@dataclass
class TreadState:
    """Everything a run carries to the next: the caster's state and the tips' ground positions
    G [m] at distances s [m] behind the leading edge."""

    t: float
    psi: float
    Omega: float
    s: np.ndarray
    G: np.ndarray


def initial_state(p, psi0: float, omega0: float, spacing: float) -> TreadState:
    """Straight rolling (every tip on the joint's path) kicked to psi0, omega0; the tips at the
    stations of `tread_contact.TreadPatch`."""
    s = stations(p, spacing)
    return TreadState(t=0.0, psi=float(psi0), Omega=float(omega0), s=s, G=np.zeros(s.size))


def _anchors_on(patch: TreadPatch, p, state: TreadState) -> np.ndarray:
    """The state's ground positions at the patch's tips (interpolated where a run changes the
    spacing, e.g. the treadmill's next belt speed)."""
    s = p.a - patch.x
    if state.s.size == s.size and np.allclose(state.s, s, rtol=0, atol=1e-12):
        return state.G.copy()
    return np.interp(s, state.s, state.G)


class _Stepper:
    """The contact stepped along the patch: ground positions G, the sliding set and its
    directions, one step at a time (`tread_kernels.advance`)."""

    def __init__(self, patch: TreadPatch, G):
        self.patch, self.G = patch, np.ascontiguousarray(G, dtype=float)
        self.slip = np.zeros(G.size, dtype=bool)
        self.sign = np.zeros(G.size)
        self.lead = (np.ascontiguousarray(patch.lead[0]), float(patch.lead[1]), float(patch.lead_arm))

    def deflection(self, psi):
        return self.G - self.patch.arm * psi

    def torque(self, psi):
        """M [N m] at yaw ψ with the tips at their stations (the sliding set carried on)."""
        f, self.slip, rear = self.patch.forces(self.deflection(psi), self.slip, self.sign)
        return self.patch.torque(f, rear)

    def advance(self, psi):
        """End of a step at yaw ψ: the tips are then half a spacing behind their stations (the
        contact solved there); the sliding ones are re-anchored on their limits, every tip
        moves one spacing back, and a new tip enters at the leading edge where the carcass is
        (its ground position (a - l) ψ + v(a)). Returns the sliding fraction."""
        return kernels.advance(self.G, self.slip, self.sign, float(psi), self.patch.operators, *self.lead)

    def run(self, psi, Om, dt, n_steps, record_every, J, b):
        """n_steps Runge-Kutta steps of J Ω' + b Ω = M, ψ' = Ω (`tread_kernels.run`)."""
        return kernels.run(
            self.G,
            self.slip,
            self.sign,
            float(psi),
            float(Om),
            float(dt),
            int(n_steps),
            int(record_every),
            float(J),
            float(b),
            self.patch.operators,
            self.patch.weight_arm,
            float(self.patch.rear_arm),
            *self.lead,
        )


def simulate(
    p,
    towing_speed: float,
    caster_length: float,
    t_end: float,
    dt: float | None = None,
    state: TreadState | None = None,
    psi0: float = 0.0,
    omega0: float = 0.0,
    record_every: int = 1,
    on_step=None,
) -> Simulation:
    """Integrate for t_end seconds from `state` (default: straight rolling kicked to psi0,
    omega0); on_step(done_fraction) now and then (progress bars)."""
    V, l = float(towing_speed), float(caster_length)
    dt = dt or default_time_step(p, V, l)
    n_steps = max(1, int(round(t_end / dt)))
    dt = t_end / n_steps
    st = state or initial_state(p, psi0, omega0, V * dt)
    patch = TreadPatch.build(p, V * dt, l)
    stepper = _Stepper(patch, _anchors_on(patch, p, st))
    psi, Om = float(st.psi), float(st.Omega)
    # the compiled loop runs in chunks (a multiple of record_every) so that progress can be told
    chunk = n_steps if on_step is None else max(record_every, (n_steps // 100) // record_every * record_every)
    pieces, done = [], 0
    while done < n_steps:
        m = min(chunk, n_steps - done)
        psi, Om, rec = stepper.run(psi, Om, dt, m, record_every, p.inertia(l), p.b_t)
        pieces.append(rec if done == 0 else rec[1:])  # a chunk's row 0 is the previous chunk's last
        done += m
        if on_step is not None:
            on_step(done / n_steps)
    rec = np.concatenate(pieces)
    t_rec = st.t + dt * record_every * np.arange(rec.shape[0])
    final = TreadState(t=st.t + n_steps * dt, psi=psi, Omega=Om, s=p.a - patch.x, G=stepper.G.copy())
    f, slip, _ = patch.forces(stepper.deflection(psi), stepper.slip, stepper.sign)
    snapshot = dict(x=patch.x.copy(), q=f / p.k_tread, sliding=slip.copy())  # the tread's deflection
    return Simulation(t_rec, rec[:, 0], rec[:, 1], rec[:, 2], final, snapshot)


def torque_first_harmonic(p, towing_speed, caster_length, omega, amplitude, steps_per_period, periods=4, sliding=True):
    """M̂ = (2/T) ∫ M e^{-iωt} dt [N m] of the torque for the prescribed ψ = r cos ωt, over the
    last of `periods` periods, at least three patch transits 2a/V after the start (the tips have
    renewed and the carcass's memory has decayed by then), on tips V T / steps_per_period apart."""
    V, l = float(towing_speed), float(caster_length)
    T = 2.0 * np.pi / omega
    periods = max(int(periods), int(np.ceil(3.0 * p.delay(V) / T)) + 1)
    dt = T / steps_per_period
    patch = TreadPatch.build(p, V * dt, l, sliding=sliding)
    t = np.arange(steps_per_period) * dt
    psi = amplitude * np.cos(omega * t)
    # a step's torque is that of its middle (the tips' stations, `tread_contact`)
    middle = amplitude * np.cos(omega * (t + dt / 2))
    stepper = _Stepper(patch, np.zeros(patch.size))
    M = np.empty(steps_per_period)
    for _ in range(periods):
        for i in range(steps_per_period):
            M[i] = stepper.torque(middle[i])
            stepper.advance(psi[(i + 1) % steps_per_period])
    return 2.0 / steps_per_period * np.sum(M * np.exp(-1j * omega * (t + dt / 2)))
