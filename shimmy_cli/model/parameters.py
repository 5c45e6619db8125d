"""Model parameters of the towed caster wheel with a brush tyre (SI units)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from . import brush_linear
from .closed_form import ClosedFormLinear


@dataclass(frozen=True)
class ModelParameters(ClosedFormLinear):
    """Parameters of seed Table 1 plus the contact half-length and joint damping.

    mass [kg], J_C [kg m^2] (yaw inertia about the centre of gravity), lC_over_l [-]
    (distance joint-to-centre-of-gravity over caster length), k [N/m^2] (lateral
    stiffness per unit length of the brush), Fz [N], mu [-], a [m] (contact
    half-length), b_t [N m s] (torsional damping in the joint).
    """

    mass: float
    J_C: float
    lC_over_l: float
    k: float
    Fz: float
    mu: float
    a: float
    b_t: float

    @property
    def sliding_coefficient(self) -> float:
        """N of the sliding limits s±(x) = ±N (a² - x²) [1/m] (seed eq. 9)."""
        return 3.0 * self.Fz * self.mu / (4.0 * self.a**3 * self.k)

    def as_dict(self) -> dict:
        return asdict(self)

    # The linear part (`model.interface.LinearCaster`), in closed form (`brush_linear`).
    tyre = "brush"
    LINEAR = brush_linear
    # What a [model] table must hold: positive and non-negative keys, and physical ranges
    # [lo, hi] with their units and why (values outside them are typos or unit mistakes, and
    # they overflow the numerics).
    POSITIVE = ("mass", "J_C", "k", "Fz", "mu", "a")
    NON_NEGATIVE = ("lC_over_l", "b_t")
    RANGES = {
        "mass": (1e-3, 1e4, "kg: from a gram to ten tonnes"),
        "J_C": (1e-8, 1e4, "kg m^2"),
        "lC_over_l": (0.0, 10.0, "the centre of gravity within ten caster lengths of the joint"),
        "k": (1.0, 1e10, "N/m^2"),
        "Fz": (1e-3, 1e7, "N"),
        "mu": (1e-3, 10.0, "a friction coefficient"),
        "a": (1e-4, 1.0, "m: a contact patch from 0.1 mm to 1 m long"),
        "b_t": (0.0, 1e5, "N m s"),
    }
    NONLINEAR_ONLY = ("Fz", "mu")  # they set the sliding limits only: the linear part is free of them
    UNITS = {"mass": "kg", "J_C": "kg m^2", "lC_over_l": "1", "k": "N/m^2", "Fz": "N", "mu": "1", "a": "m", "b_t": "N m s"}

    @property
    def neutral_line(self) -> tuple[float, str]:
        """(l [m], its name): the caster length without delayed torque, l = a."""
        return self.a, "a"

    def is_neutral(self, caster_length) -> bool:
        """At l = a the delayed term vanishes (without damping every V is neutral there)."""
        return abs(self.a - caster_length) < 1e-15

    # The nonlinear part (`model.interface.NonlinearCaster`): the brush's contact model.

    def harmonic_excess(self, towing_speed, caster_length, omega, amplitude, tips_per_patch=200, n=None):
        """ΔM̂ [N m]: the first harmonic of the contact torque for ψ = r cos ωt minus that of the
        same tips without sliding, on one mesh (its discretisation error cancels)."""
        from .hopf import harmonic_mesh, torque_first_harmonic

        n = n or harmonic_mesh(self, towing_speed, omega, tips_per_patch=tips_per_patch)
        args = (self, towing_speed, caster_length, omega, amplitude, n)
        return torque_first_harmonic(*args) - torque_first_harmonic(*args, sliding=False)

    def periodic_torque(self, towing_speed, caster_length, psi, period):
        """The contact torque M [N m] on the mesh of the periodic history ψ."""
        from .contact import periodic_integrals

        return periodic_integrals(self, towing_speed, caster_length, psi, period)[0]

    def contact_kind(self, towing_speed, caster_length, psi, period) -> str:
        """How the patch slides over the period of the history ψ (`contact.contact_kind`)."""
        from .contact import contact_kind

        return contact_kind(self, towing_speed, caster_length, psi, period)

    def periodic_torque_derivatives(self, towing_speed, caster_length, psi, period):
        """(∂M/∂ψ [N m/rad] (N × N), ∂M/∂T [N m/s], ∂M/∂V [N s]) on the periodic history."""
        from .contact_jacobian import torque_jacobian

        _, dM_dpsi, dM_dds = torque_jacobian(self, towing_speed, caster_length, psi, period)
        N = len(psi)
        return dM_dpsi, dM_dds * towing_speed / N, dM_dds * period / N

    def default_time_step(self, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=40):
        """The simulator's step: at least min_steps_per_delay per delay 2a/V and steps_per_period per
        natural period."""
        from .brush_simulate import default_time_step

        return default_time_step(self, towing_speed, caster_length, steps_per_period, min_steps_per_delay)

    def rest_state(self, psi0, omega0, spacing):
        from .brush_simulate import initial_state

        return initial_state(self, psi0, omega0, spacing)

    def simulate(self, towing_speed, caster_length, t_end, **options):
        from .brush_simulate import simulate

        return simulate(self, towing_speed, caster_length, t_end, **options)

    def state_on_orbit(self, towing_speed, caster_length, psi, Omega, period, states=None):
        from .brush_simulate import state_on_orbit

        return state_on_orbit(self, towing_speed, caster_length, psi, Omega, period)

    def torque_delay_jacobian(self, towing_speed, caster_length, psi, period):
        """G [N m/rad], G[i, k] = ∂M_i/∂ψ(t_i - k T/N), k = 0..R: the torque's derivative by
        delay on the orbit, not wrapped round the period (the variational equation's)."""
        from .contact_jacobian import torque_delay_jacobian

        return torque_delay_jacobian(self, towing_speed, caster_length, psi, period)[1]
