"""A second tyre model for the tests of the model interface: a single-point relaxation tyre.

The lateral deflection q1 of the contact's leading point (x = a) relaxes over the length σ,

    q1' = V ψ - (a - l) ψ' - (V / σ) q1,

and its force k_F q1 acts there, arm a - l about the joint:

    J_A ψ'' + b_t ψ' = k_F (a - l) q1.

So D(λ) = J_A λ² + b_t λ - k_F (a - l) (V - (a - l) λ) / (λ + V/σ). For the semi-discretisation
its memory is written as a distributed delay of ψ alone (q1 integrated, the ψ' term by parts):
k_F (a - l) q1 = -k_F (a - l)² ψ(t) + k_F (a - l) V (1 + (a - l)/σ) ∫_0^∞ e^{-Vθ/σ} ψ(t - θ) dθ,
cut at 25 σ/V (the kernel is down to 1.4e-11 there). Written here, from these equations only:
it shares no code with the brush tyre.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

MEMORY = 25.0  # relaxation lengths of memory the semi-discretisation keeps


@dataclass(frozen=True)
class RelaxationCaster:
    mass: float
    J_C: float
    lC_over_l: float
    a: float
    b_t: float
    sigma: float  # relaxation length [m]
    k_F: float  # lateral stiffness of the leading point [N/m]

    tyre = "relaxation (test)"

    def as_dict(self) -> dict:
        return asdict(self)

    def inertia(self, l):
        return self.J_C + self.mass * (self.lC_over_l * l) ** 2

    def delay(self, V):
        return MEMORY * self.sigma / V

    @property
    def phase_length(self) -> float:
        return self.sigma  # φ = σ ω / V

    def is_neutral(self, l) -> bool:
        return abs(self.a - l) < 1e-15

    def characteristic(self, lam, V, l):
        lam = np.asarray(lam, dtype=complex)
        d = self.a - l
        return self.inertia(l) * lam**2 + self.b_t * lam - self.k_F * d * (V - d * lam) / (lam + V / self.sigma)

    def characteristic_derivatives(self, lam, V, l):
        lam = np.asarray(lam, dtype=complex)
        d, alpha = self.a - l, V / self.sigma
        dD_dlam = 2 * self.inertia(l) * lam + self.b_t + self.k_F * d * (d * alpha + V) / (lam + alpha) ** 2
        dQ_dV = ((lam + alpha) - (V - d * lam) / self.sigma) / (lam + alpha) ** 2
        return dD_dlam, -self.k_F * d * dQ_dV

    def axis_residual(self, phi, l):
        """On λ = iω with V = σω/φ, q1 per unit ψ is Q(φ) = ((σ - dφ²) - iφ(σ + d)) / (1 + φ²),
        independent of ω: Im D = 0 gives ω (b_t > 0 here), Re D the residual."""
        phi = np.asarray(phi, dtype=float)
        d, s, J = self.a - l, self.sigma, self.inertia(l)
        re_q, im_q = (s - d * phi**2) / (1 + phi**2), -phi * (s + d) / (1 + phi**2)
        omega = self.k_F * d * im_q / self.b_t
        residual = (-J * omega**2 - self.k_F * d * re_q) / (self.k_F * (d * d + s * s))
        return (float(omega), float(residual)) if phi.ndim == 0 else (omega, residual)

    def frequency_bound(self, l) -> float:
        """|λ| of every root with Re λ ≥ 0: there |(V - dλ)/(λ + V/σ)| ≤ σ + |d|."""
        d, J = abs(self.a - l), self.inertia(l)
        return math.sqrt(self.k_F * d * (self.sigma + d) / J) + self.b_t / J + 1.0

    def reference_frequency(self, l):
        d = self.a - l
        return np.sqrt(self.k_F * (d * d + self.sigma**2) / self.inertia(l))

    def linear_system(self, V, l):
        J, d = self.inertia(l), self.a - l
        A = np.array([[0.0, 1.0], [-self.k_F * d * d / J, -self.b_t / J]])
        gain = self.k_F * d * V * (1 + d / self.sigma) / J
        rate = V / self.sigma
        return A, (0.0, 1.0), (1.0, 0.0), lambda theta: gain * np.exp(-rate * np.asarray(theta)), self.delay(V)


def hurwitz_stable(p: RelaxationCaster, V, l) -> bool:
    """Routh-Hurwitz on (λ + V/σ) D(λ) = J λ³ + (J V/σ + b) λ² + (b V/σ + k_F d²) λ - k_F d V."""
    J, d, s, b = p.inertia(l), p.a - l, p.sigma, p.b_t
    a3, a2, a1, a0 = J, J * V / s + b, b * V / s + p.k_F * d * d, -p.k_F * d * V
    return a2 > 0 and a1 > 0 and a0 > 0 and a2 * a1 > a3 * a0


def hurwitz_crossings(p: RelaxationCaster, l) -> list[float]:
    """The speeds [m/s] where a2 a1 = a3 a0 (a root pair on the imaginary axis) at caster length l."""
    J, d, s, b = p.inertia(l), p.a - l, p.sigma, p.b_t
    roots = np.roots([J * b / s**2, J * p.k_F * d * d / s + b * b / s + J * p.k_F * d, b * p.k_F * d * d])
    return sorted(float(r.real) for r in roots if abs(r.imag) < 1e-12 and r.real > 0)


@dataclass(frozen=True)
class SofteningRelaxationCaster(RelaxationCaster):
    """The relaxation tyre with a softening force k_F (q1 - κ q1 |q1|): non-smooth at q1 = 0, so
    its Hopf bifurcations follow ṙ = μ r + δ r² like the brush's. On a periodic orbit q1 is the
    periodic solution of its equation, q1_k = Q(i k ω0) ψ_k harmonic by harmonic (ω0 = 2π/T,
    the orbit's mesh points equidistant), Q(λ) = (V - (a - l) λ) / (λ + V/σ)."""

    kappa: float = 300.0  # 1/m

    def _Q(self, lam, V, l):
        return (V - (self.a - l) * lam) / (lam + V / self.sigma)

    def harmonic_excess(self, V, l, omega, amplitude, tips_per_patch=None, n=None):
        """First harmonic of -(a - l) k_F κ q1|q1| for ψ = r cos ωt: q1 = r |Q| cos(ωt + arg Q),
        and c|c| of c = A cos x has the first harmonic 8 A² / (3π)."""
        Q = complex(self._Q(1j * omega, V, l))
        return -(self.a - l) * self.k_F * self.kappa * 8.0 / (3.0 * math.pi) * abs(Q) * Q * amplitude**2

    def _harmonics(self, V, l, N, T):
        k = np.fft.fftfreq(N, 1.0 / N)  # harmonic numbers
        lam = 2j * math.pi * k / T
        return k, lam, self._Q(lam, V, l)

    def _q1(self, V, l, psi, T):
        _, _, Q = self._harmonics(V, l, psi.size, T)
        return np.fft.ifft(Q * np.fft.fft(psi)).real

    def periodic_torque(self, V, l, psi, T):
        q1 = self._q1(V, l, np.asarray(psi, float), T)
        return (self.a - l) * self.k_F * (q1 - self.kappa * q1 * np.abs(q1))

    def periodic_torque_derivatives(self, V, l, psi, T):
        psi = np.asarray(psi, float)
        N, d = psi.size, self.a - l
        k, lam, Q = self._harmonics(V, l, N, T)
        q1 = np.fft.ifft(Q * np.fft.fft(psi)).real
        slope = d * self.k_F * (1.0 - 2.0 * self.kappa * np.abs(q1))
        column = np.fft.ifft(Q).real  # q1 = circulant(column) ψ
        circ = np.array([np.roll(column, j) for j in range(N)]).T
        alpha = V / self.sigma
        dQ_dlam = (-d * (lam + alpha) - (V - d * lam)) / (lam + alpha) ** 2
        dQ_dV = ((lam + alpha) - (V - d * lam) / self.sigma) / (lam + alpha) ** 2
        psi_hat = np.fft.fft(psi)
        dq1_dT = np.fft.ifft(dQ_dlam * (-lam / T) * psi_hat).real
        dq1_dV = np.fft.ifft(dQ_dV * psi_hat).real
        return slope[:, None] * circ, slope * dq1_dT, slope * dq1_dV

    def torque_delay_jacobian(self, V, l, psi, T):
        """∂M_i/∂ψ(t_i - j h), h = T/N: δq1 = -(a - l) δψ(t) + V (1 + (a - l)/σ) ∫ e^{-Vθ/σ} δψ(t - θ) dθ,
        the integral by hat functions on the mesh step (closed form), cut at MEMORY σ/V."""
        psi = np.asarray(psi, float)
        N, d = psi.size, self.a - l
        q1 = self._q1(V, l, psi, T)
        slope = d * self.k_F * (1.0 - 2.0 * self.kappa * np.abs(q1))
        h, alpha = T / N, V / self.sigma
        R = int(math.ceil(self.delay(V) / h))
        j = np.arange(R + 1)
        E = math.exp(-alpha * h)
        w = np.exp(-alpha * j * h) * (1.0 / E - 2.0 + E) / (alpha**2 * h)
        w[0] = 1.0 / alpha - (1.0 - E) / (alpha**2 * h)
        g = V * (1.0 + d / self.sigma) * w
        g[0] -= d
        return slope[:, None] * g[None, :]


@dataclass
class ToyState:
    """The simulator's state of the toy: time, yaw, yaw rate and the leading point's deflection."""

    t: float
    psi: float
    Omega: float
    q1: float


class SimulatedSofteningCaster(SofteningRelaxationCaster):
    """The softening toy with a simulator of its own: classical Runge-Kutta on (ψ, Ω, q1)."""

    def default_time_step(self, V, l, steps_per_period=64, min_steps_per_delay=40):
        period = 2 * math.pi / float(self.reference_frequency(l))
        return float(min(period / steps_per_period, self.sigma / V / 8))

    def rest_state(self, psi0, omega0, spacing):
        return ToyState(0.0, float(psi0), float(omega0), 0.0)

    def state_on_orbit(self, V, l, psi, Omega, period, states=None):
        q1 = self._q1(V, l, np.asarray(psi, float), period)
        return ToyState(0.0, float(psi[0]), float(Omega[0]), float(q1[0]))

    def _rate(self, V, l, x):
        psi, om, q1 = x
        d, J = self.a - l, self.inertia(l)
        force = self.k_F * (q1 - self.kappa * q1 * abs(q1))
        return np.array([om, (-self.b_t * om + d * force) / J, V * psi - d * om - V / self.sigma * q1])

    def simulate(self, V, l, t_end, dt=None, state=None, psi0=0.0, omega0=0.0, record_every=1, on_step=None):
        from shimmy_cli.model.simulate import Simulation

        dt = dt or self.default_time_step(V, l)
        n = max(1, int(round(t_end / dt)))
        dt = t_end / n
        st = state or self.rest_state(psi0, omega0, V * dt)
        x = np.array([st.psi, st.Omega, st.q1])
        rows = [x]
        for _ in range(n):
            k1 = self._rate(V, l, x)
            k2 = self._rate(V, l, x + 0.5 * dt * k1)
            k3 = self._rate(V, l, x + 0.5 * dt * k2)
            k4 = self._rate(V, l, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            rows.append(x)
        rows = np.array(rows)[::record_every]
        t = st.t + dt * record_every * np.arange(len(rows))
        final = ToyState(st.t + n * dt, float(x[0]), float(x[1]), float(x[2]))
        return Simulation(t, rows[:, 0], rows[:, 1], np.zeros(len(rows)), final)


class StatefulSofteningCaster(SimulatedSofteningCaster):
    """The softening toy with its deflection q1 as a collocation unknown of its own: the orbit's
    equations carry q1' = V ψ - (a - l) ψ' - (V/σ) q1 beside the caster's, and the torque is
    (a - l) k_F (q1 - κ q1 |q1|) of the unknown q1 (no delays). Its eliminated form (q1 as a
    functional of ψ) is refused, so the stages can only use the states."""

    tyre = "relaxation, q1 an unknown (test)"
    state_names = ("q1",)
    state_units = {"q1": "m"}

    def periodic_torque(self, *args, **kwargs):
        raise AssertionError("the stateful toy keeps q1 as an unknown")

    periodic_torque_derivatives = torque_delay_jacobian = periodic_torque

    def _slope(self, l, q1):
        return (self.a - l) * self.k_F * (1.0 - 2.0 * self.kappa * np.abs(q1))

    def periodic_rhs(self, V, l, psi, Omega, states, T):
        q1, d = states[0], self.a - l
        M = d * self.k_F * (q1 - self.kappa * q1 * np.abs(q1))
        return M, (V * psi - d * Omega - V / self.sigma * q1)[None, :]

    def periodic_rhs_derivatives(self, V, l, psi, Omega, states, T):
        q1, d, N = states[0], self.a - l, psi.size
        eye = np.eye(N)
        d_x = np.zeros((2 * N, 3 * N))
        d_x[:N, 2 * N :] = np.diag(self._slope(l, q1))
        d_x[N:, :N], d_x[N:, N : 2 * N], d_x[N:, 2 * N :] = -d * eye, V * eye, -V / self.sigma * eye
        d_V = np.concatenate([np.zeros(N), psi - q1 / self.sigma])
        return d_x, np.zeros(2 * N), d_V

    def rhs_delay_blocks(self, V, l, psi, Omega, states, T):
        G = np.zeros((psi.size, 1, 2, 3))
        G[:, 0, 0, 2] = self._slope(l, states[0])
        G[:, 0, 1, :] = [-(self.a - l), V, -V / self.sigma]
        return G

    def state_on_orbit(self, V, l, psi, Omega, period, states=None):
        return ToyState(0.0, float(psi[0]), float(Omega[0]), float(states[0][0]))
