"""What a caster model gives the linear algorithms (`model.linear`), whatever its tyre.

The brush tyre's `ModelParameters` is one such model; a model with another tyre (a
relaxation or stretched-string tyre) implements the same methods over its own parameters.
The caster's mechanics (inertia, joint damping) stay the model's fields `mass`, `J_C`,
`lC_over_l`, `b_t`; the contact half-length `a` sets the caster's geometry (l = a is the
contact patch's leading edge).
"""

from __future__ import annotations

from typing import Protocol

from ..errors import ShimmyInputError


class LinearCaster(Protocol):
    """The linear part of a caster model around rectilinear rolling. Units: V [m/s], l [m],
    λ [1/s], ω [rad/s], D [N m]."""

    tyre: str  # the tyre model's name ("brush", ...)
    a: float  # contact half-length [m]
    b_t: float  # joint damping [N m s]

    def as_dict(self) -> dict: ...

    def inertia(self, caster_length):
        """Yaw inertia about the joint J_A [kg m²]."""

    def delay(self, towing_speed):
        """The length [s] of the memory the linear equation has at speed V (its distributed
        delay; the semi-discretisation resolves it with its steps per delay)."""

    @property
    def phase_length(self) -> float:
        """L [m] of the delay phase φ = ω L / V that parametrises the imaginary axis."""

    def is_neutral(self, caster_length) -> bool:
        """Whether every V is neutral at this l (no crossings to look for)."""

    def characteristic(self, lam, towing_speed, caster_length):
        """D(λ): a mode e^{λt} exists where D(λ) = 0 (arrays of λ allowed)."""

    def characteristic_derivatives(self, lam, towing_speed, caster_length):
        """(∂D/∂λ, ∂D/∂V) at fixed l."""

    def axis_residual(self, phi, caster_length):
        """(ω(φ), R(φ)): D(iω; V = ωL/φ) = 0 exactly where R = 0 and ω > 0 (nan ω: none)."""

    def frequency_bound(self, caster_length) -> float:
        """An upper bound on |λ| of every root of D with Re λ ≥ 0 (the exact root count's
        contour, `linear.unstable_root_count`, and the crossings' frequency range)."""

    def reference_frequency(self, caster_length):
        """A natural frequency to size time steps by."""

    # Optional: neutral_line -> (l [m], its name), the caster length where no delayed torque acts
    # (`neutral_line` below: l = a where a model has none).
    # Optional: polish_roots(lam0, towing_speed, caster_length, tol, max_iter) -> the roots Newton
    # reaches from each start (nan where it fails), a compiled form of `linear.polish_roots`.
    # Optional: characteristic_parameter_derivative(name, lam, towing_speed, caster_length) -> ∂D/∂θ
    # for the parameters with a closed form, None for the others (`linear.parameter_derivative`
    # takes a central difference there).

    def linear_system(self, towing_speed, caster_length):
        """(A, b, c, kernel, delay): y' = A y + b ∫_0^delay w(θ) c·y(t - θ) dθ, kernel w a
        callable or the coefficients (w0, w1) of w0 + w1 θ (`numerics.semidiscretisation`)."""


class NonlinearCaster(LinearCaster, Protocol):
    """What the Hopf stage (δ), the continuation (the orbit's zero problem), the Floquet stage
    (the variational equation) and the simulator (the labels' judge, the treadmill) ask of a
    model beyond its linear part. The torque M
    [N m] about the joint is a functional of the yaw history ψ: a tyre with states of its own
    (the relaxation toy of the tests, a string) gives them as functionals of ψ on the orbit."""

    def harmonic_excess(self, towing_speed, caster_length, omega, amplitude, tips_per_patch=200, n=None):
        """ΔM̂: the first harmonic of M for ψ = r cos ωt beyond its linear part (O(r²) where
        the model is non-smooth at rest), for δ = Re(ΔM̂ / (r² D_λ))."""

    def periodic_torque(self, towing_speed, caster_length, psi, period):
        """M on the equidistant mesh of one period of the periodic history ψ (N values)."""

    def periodic_torque_derivatives(self, towing_speed, caster_length, psi, period):
        """(∂M/∂ψ (N × N), ∂M/∂T (N), ∂M/∂V (N)) of `periodic_torque`."""

    def torque_delay_jacobian(self, towing_speed, caster_length, psi, period):
        """G (N, R + 1): G[i, k] = ∂M(t_i)/∂ψ(t_i - k T/N) for perturbations that need not be
        periodic (the variational equation's delayed terms), R steps of memory."""

    # Optional, in place of torque_delay_jacobian: orbit_monodromy(towing_speed, caster_length,
    # psi, Omega, period, mesh) -> the monodromy matrix of the orbit's variational equation on a
    # state of the model's choosing (the tread: δΩ, δψ, δψ_{-1} and its tips' ground positions,
    # a contact whose memory is a state rather than a delay; `OrbitProblem.monodromy`).

    def default_time_step(self, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=40) -> float:
        """The simulator's time step dt [s] at (V, l)."""

    def rest_state(self, psi0, omega0, spacing):
        """The simulator's state of straight rolling kicked to ψ(0) = psi0, Ω(0) = omega0
        (spacing V dt [m]): any object with t, psi, Omega (Omega may be changed before a run)."""

    def state_on_orbit(self, towing_speed, caster_length, psi, Omega, period, states=None):
        """The simulator's state at t = 0 on a periodic orbit given on a uniform mesh (states:
        the tyre's own, q (n, N), for a `StatefulCaster`; None for a model without)."""

    def simulate(
        self, towing_speed, caster_length, t_end, dt=None, state=None, psi0=0.0, omega0=0.0, record_every=1, on_step=None
    ):
        """A `simulate.Simulation` of t_end seconds from `state` (default: rest_state(psi0, omega0))."""


class StatefulCaster(NonlinearCaster, Protocol):
    """A model whose tyre has states of its own (deflections q_j with rate equations, e.g. a
    relaxation or stretched-string tyre), which the collocation keeps as unknowns beside Ω and
    ψ (`model.orbit`) instead of writing them as functionals of ψ. In place of
    `periodic_torque`, `periodic_torque_derivatives` and `torque_delay_jacobian` it gives the
    right-hand side (M, f_1, ..., f_n) of the orbit's equations on the periodic mesh: the torque
    M [N m] and the rates q_j' = f_j, from the periodic histories of Ω, ψ and q (N values each),
    with delayed terms where the tyre has memory. Arrays are component-major: the rows (M,
    f_1, ...), the columns (Ω, ψ, q_1, ...), N mesh values each."""

    state_names: tuple  # the states' names, which are their columns in the orbits table
    state_units: dict  # their units, by name

    def periodic_rhs(self, towing_speed, caster_length, psi, Omega, states, period):
        """(M (N), f (n, N)) on the mesh; states: q (n, N)."""

    def periodic_rhs_derivatives(self, towing_speed, caster_length, psi, Omega, states, period):
        """(∂(M, f)/∂(Ω, ψ, q) ((1 + n) N × (2 + n) N), ∂(M, f)/∂T ((1 + n) N), ∂(M, f)/∂V)."""

    def rhs_delay_blocks(self, towing_speed, caster_length, psi, Omega, states, period):
        """G (N, R + 1, 1 + n, 2 + n): G[i, k, r, c] = ∂(M, f)_r(t_i) / ∂(Ω, ψ, q)_c(t_i - k T/N) for
        perturbations that need not be periodic (the variational equation), R steps of memory."""


def has_state_space(p) -> bool:
    """Whether the model's linear part has the semi-discretisation's form (`linear_system`);
    a model without (the string with a tread: a renewal equation) is charted from its exact D."""
    return getattr(getattr(p, "base", p), "state_space_form", True)


# what the nonlinear stages ask of a model beyond its linear part, by the method that provides it
CAPABILITIES = {
    "orbits": ("periodic_torque", "periodic_rhs"),  # limit cycles: continue, floquet, label, folds
    "simulator": ("simulate",),  # simulate, treadmill
    "hopf_coefficient": ("harmonic_excess",),  # δ of the hopf stage
}


def has_capability(p, need: str) -> bool:
    """Whether the model (a parameter plane: its base model) has what `need` names
    (`CAPABILITIES`)."""
    base = getattr(p, "base", p)
    return any(hasattr(base, method) for method in CAPABILITIES[need])


def has_sliding_model(p) -> bool:
    """Whether the model has the nonlinear contact of limit cycles (`interface.NonlinearCaster`:
    the orbit's zero problem); a model without says what it lacks in `nonlinear_missing`."""
    return has_capability(p, "orbits")


def require_sliding_model(p, what: str, need: str = "orbits") -> None:
    """ShimmyInputError naming `what` (a command, a stage) where the model lacks `need`."""
    if not has_capability(p, need):
        base = getattr(p, "base", p)
        raise ShimmyInputError(f"{what}: {getattr(base, 'nonlinear_missing', f'the {base.tyre} tyre has no sliding model')}")


def neutral_line(p) -> tuple[float, str] | None:
    """(l [m], its name) of the model's neutral line, where no delayed torque acts and D does
    not depend on V: the model's own (None: it has none), else l = a (the brush's: the
    patch's leading edge)."""
    return getattr(p, "neutral_line", (p.a, "a"))
