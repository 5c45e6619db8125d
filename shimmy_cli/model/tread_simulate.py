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

from .simulate import Simulation
from .tread_contact import TreadPatch


def default_time_step(p, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=40):
    """dt [s]: at least min_steps_per_delay steps per delay 2a/V (tips per patch) and
    steps_per_period per natural period 2π/ω_ref."""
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
    """Straight rolling (every tip on the joint's path) kicked to psi0, omega0."""
    s = np.arange(int(np.ceil(2.0 * p.a / spacing - 1e-9))) * spacing
    return TreadState(t=0.0, psi=float(psi0), Omega=float(omega0), s=s, G=np.zeros(s.size))


def _anchors_on(patch: TreadPatch, p, state: TreadState) -> np.ndarray:
    """The state's ground positions at the patch's tips (interpolated where a run changes the
    spacing, e.g. the treadmill's next belt speed)."""
    s = p.a - patch.x
    if state.s.size == s.size and np.allclose(state.s, s, rtol=0, atol=1e-12):
        return state.G.copy()
    return np.interp(s, state.s, state.G)


class _Stepper:
    """The contact stepped along the patch: ground positions G, the sliding set, one step."""

    def __init__(self, p, patch: TreadPatch, G):
        self.p, self.patch, self.G = p, patch, G
        self.slip = None

    def deflection(self, psi):
        return self.G - self.patch.arm * psi

    def torque(self, psi):
        f, self.slip, rear = self.patch.forces(self.deflection(psi), self.slip)
        return self.patch.torque(f, rear), f

    def advance(self, psi):
        """End of a step at yaw ψ: the tips are then half a spacing behind their stations (the
        contact solved there); the sliding ones are re-anchored on their limits, every tip
        moves one spacing back, and a new tip enters at the leading edge where the carcass is
        (its ground position (a - l) ψ + v(a)). Returns the sliding fraction."""
        arm = self.patch.arm - self.patch.spacing / 2
        y = self.G - arm * psi
        f, slip, rear = self.patch.forces(y, self.slip)
        v = self.patch.carcass(f, rear)
        G = np.where(slip, v + f / self.patch.k_tread + arm * psi, self.G)
        entering = self.patch.leading_carcass(f, rear) + self.patch.lead_arm * psi
        self.G = np.concatenate([[entering], G[:-1]])
        self.slip = np.concatenate([[False], slip[:-1]])
        return float(slip.mean())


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
    stepper = _Stepper(p, patch, _anchors_on(patch, p, st))
    J, b = p.inertia(l), p.b_t
    psi, Om = float(st.psi), float(st.Omega)

    def rate(ps, om):
        return om, (stepper.torque(ps)[0] - b * om) / J

    n_rec = n_steps // record_every + 1
    rec = np.empty((n_rec, 3))
    rec[0] = psi, Om, 0.0
    tell = max(1, n_steps // 100)
    for i in range(1, n_steps + 1):
        k1 = rate(psi, Om)
        k2 = rate(psi + dt / 2 * k1[0], Om + dt / 2 * k1[1])
        k3 = rate(psi + dt / 2 * k2[0], Om + dt / 2 * k2[1])
        k4 = rate(psi + dt * k3[0], Om + dt * k3[1])
        psi += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        Om += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        sliding = stepper.advance(psi)
        if i % record_every == 0:
            rec[i // record_every] = psi, Om, sliding
        if on_step is not None and i % tell == 0:
            on_step(i / n_steps)
    t_rec = st.t + dt * record_every * np.arange(n_rec)
    final = TreadState(t=st.t + n_steps * dt, psi=psi, Omega=Om, s=p.a - patch.x, G=stepper.G.copy())
    f, slip, _ = patch.forces(stepper.deflection(psi), stepper.slip)
    snapshot = dict(x=patch.x.copy(), q=stepper.deflection(psi), sliding=slip.copy())
    return Simulation(t_rec, rec[:, 0], rec[:, 1], rec[:, 2], final, snapshot)


def torque_first_harmonic(p, towing_speed, caster_length, omega, amplitude, steps_per_period, periods=4, sliding=True):
    """M̂ = (2/T) ∫ M e^{-iωt} dt [N m] of the torque for the prescribed ψ = r cos ωt, over the
    last of `periods` periods (the tips have renewed and the carcass's memory decayed by then),
    on tips V T / steps_per_period apart."""
    V, l = float(towing_speed), float(caster_length)
    T = 2.0 * np.pi / omega
    dt = T / steps_per_period
    patch = TreadPatch.build(p, V * dt, l, sliding=sliding)
    t = np.arange(steps_per_period) * dt
    psi = amplitude * np.cos(omega * t)
    # a step's torque is that of its middle (the tips' stations, `tread_contact`)
    middle = amplitude * np.cos(omega * (t + dt / 2))
    stepper = _Stepper(p, patch, np.zeros(patch.size))
    M = np.empty(steps_per_period)
    for _ in range(periods):
        for i in range(steps_per_period):
            M[i] = stepper.torque(middle[i])[0]
            stepper.advance(psi[(i + 1) % steps_per_period])
    return 2.0 / steps_per_period * np.sum(M * np.exp(-1j * omega * (t + dt / 2)))
