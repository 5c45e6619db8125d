"""Model parameters of the towed caster wheel with a stretched-string tyre (SI units): the brush
config's keys plus the relaxation length sigma. Its linear part (`string_linear`) is what the
chart, the Hopf curves and the onset speeds need; the nonlinear stages (sliding) need a
nonlinear string model, which this model does not have (`nonlinear_missing`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from . import string_linear, tread_linear
from .closed_form import ClosedFormLinear
from .parameters import ModelParameters


@dataclass(frozen=True)
class StretchedStringParameters(ClosedFormLinear):
    """mass [kg], J_C [kg m^2], lC_over_l [-], k [N/m^2] (lateral stiffness of the string per
    unit length), Fz [N], mu [-] (kept for the sliding model), a [m] (contact half-length),
    b_t [N m s], sigma [m] (relaxation length: the free tails decay as e^{-|x ∓ a|/σ}).
    Cornering stiffness 2 k (a + σ)² [N/rad]; the brush's is 2 k a²."""

    mass: float
    J_C: float
    lC_over_l: float
    k: float
    Fz: float
    mu: float
    a: float
    b_t: float
    sigma: float

    tyre = "stretched_string"
    LINEAR = string_linear
    POSITIVE = (*ModelParameters.POSITIVE, "sigma")
    NON_NEGATIVE = ModelParameters.NON_NEGATIVE
    RANGES = {**ModelParameters.RANGES, "sigma": (1e-5, 1.0, "m: a relaxation length from 0.01 mm to 1 m")}
    NONLINEAR_ONLY = ModelParameters.NONLINEAR_ONLY
    UNITS = {**ModelParameters.UNITS, "sigma": "m"}
    # what this model cannot do yet: the stages that need the sliding contact
    nonlinear_missing = (
        "the stretched-string tyre has no sliding model yet: "
        "chart, hopf (criticality unknown) and curves (Hopf curves) work with it"
    )

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def cornering_stiffness(self) -> float:
        """2 k (a + σ)² [N/rad]: the steady side force per slip angle."""
        return 2.0 * self.k * (self.a + self.sigma) ** 2

    @property
    def neutral_line(self) -> tuple[float, str]:
        """(l [m], its name): at l = a + σ the point entering the patch stays on the joint's path
        (q1 = σ ψ for every mode), so no delayed torque acts: D = J λ² + b_t λ + k (I2 + 2σ (a + σ)(2a + σ))."""
        return self.a + self.sigma, "a + σ"

    def is_neutral(self, caster_length) -> bool:
        """On the neutral line l = a + σ the characteristic function does not depend on V."""
        return abs(self.a + self.sigma - caster_length) < 1e-15

    @classmethod
    def variant(cls, keys):
        """The class a [model] table with these keys builds: with `k_tread` the string with a
        brush tread (`StringTreadParameters`), else the glued string."""
        return StringTreadParameters if "k_tread" in keys else cls


@dataclass(frozen=True)
class StringTreadParameters(StretchedStringParameters):
    """The stretched string as a carcass with a brush tread (docs/theory.md, "String carcass
    with a brush tread"): the string's fields plus k_tread [N/m²], the tread's lateral stiffness
    per unit length between carcass and ground. Tread elements enter the patch undeformed and
    stick while their ground force stays inside the seed's parabolic limit μ p(x), else slide
    on it. k_tread → ∞ is the glued string (`StretchedStringParameters`, config without
    k_tread); σ → 0 the brush with the series stiffness k k_t / (k + k_t)."""

    k_tread: float = float("inf")

    LINEAR = tread_linear
    state_space_form = False  # the chart counts the exact roots (`analysis.chart_exact`)
    POSITIVE = (*StretchedStringParameters.POSITIVE, "k_tread")
    RANGES = {**StretchedStringParameters.RANGES, "k_tread": (1.0, 1e12, "N/m^2")}
    UNITS = {**StretchedStringParameters.UNITS, "k_tread": "N/m^2"}

    @property
    def cornering_stiffness(self) -> float:
        """-M(0) per unit slip [N/rad]: the steady side force per slip angle (`tread_linear`)."""
        return float(tread_linear.side_force(self))

    def polish_roots(self, lam0, towing_speed, caster_length, tol=1e-12, max_iter=50):
        """Newton on D from every start, compiled (`tread_linear.polish_roots`)."""
        return tread_linear.polish_roots(self, lam0, towing_speed, caster_length, tol, max_iter)

    # no neutral line: with a finite tread the point entering the patch moves with the mode at
    # every caster length, so D depends on V everywhere
    neutral_line = None

    def is_neutral(self, caster_length) -> bool:
        return False

    deformation_label = "tread deflection q = f / k_tread [mm]"  # what the simulator's snapshot holds

    def sliding_limit(self, x):
        """The tread's deflection limit μ p(x) / k_t [m] (p the parabolic pressure)."""
        return 3.0 * self.mu * self.Fz / (4.0 * self.a * self.k_tread) * np.maximum(1.0 - (np.asarray(x) / self.a) ** 2, 0.0)

    # The nonlinear part: δ from the rear edge's sliding zone, and the simulator.
    def harmonic_excess(self, towing_speed, caster_length, omega, amplitude, tips_per_patch=None, n=None):
        """ΔM̂ [N m]: the first harmonic of the torque for ψ = r cos ωt beyond its linear part,
        to leading order r² (`tread_linear.sliding_excess`: the rear edge's sliding zone)."""
        return tread_linear.sliding_excess(self, towing_speed, caster_length, omega, amplitude)

    def default_time_step(self, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=None):
        """The simulator's step (`tread_simulate.default_time_step`: 80 tips per patch by default)."""
        from .tread_simulate import MIN_STEPS_PER_DELAY, default_time_step

        steps = MIN_STEPS_PER_DELAY if min_steps_per_delay is None else min_steps_per_delay
        return default_time_step(self, towing_speed, caster_length, steps_per_period, steps)

    def rest_state(self, psi0, omega0, spacing):
        from .tread_simulate import initial_state

        return initial_state(self, psi0, omega0, spacing)

    def simulate(self, towing_speed, caster_length, t_end, **options):
        from .tread_simulate import simulate

        return simulate(self, towing_speed, caster_length, t_end, **options)

    # The periodic orbits' contact (`tread_periodic`): the torque on the mesh of a periodic
    # history, its exact derivatives, and the orbit's monodromy on the tips' state.
    def periodic_torque(self, towing_speed, caster_length, psi, period):
        """M [N m] on the mesh of the periodic history ψ."""
        from .tread_periodic import contact

        return contact(self, towing_speed, caster_length, psi, period).M

    def periodic_torque_derivatives(self, towing_speed, caster_length, psi, period):
        """(∂M/∂ψ [N m/rad] (N × N), ∂M/∂T [N m/s], ∂M/∂V [N s]) on the periodic history."""
        from .tread_periodic import torque_derivatives

        return torque_derivatives(self, towing_speed, caster_length, psi, period)

    def orbit_monodromy(self, towing_speed, caster_length, psi, Omega, period, mesh):
        """The orbit's monodromy matrix on (δΩ, δψ, δψ_{-1}, δG) (`tread_periodic.monodromy`)."""
        from .tread_periodic import contact, linearise, monodromy

        lin = linearise(contact(self, towing_speed, caster_length, psi, period), psi)
        return monodromy(lin, mesh, period, self.inertia(caster_length), self.b_t)

    def state_on_orbit(self, towing_speed, caster_length, psi, Omega, period, states=None):
        """The simulator's state on the orbit at t = 0: ψ, Ω there and the periodic contact's
        tips (`tread_periodic.state_on_orbit`)."""
        from .tread_periodic import state_on_orbit

        return state_on_orbit(self, towing_speed, caster_length, psi, Omega, period)
