"""Model parameters of the towed caster wheel with a brush tyre (SI units)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ModelParameters:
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

    def inertia(self, caster_length):
        """Yaw inertia about the joint, J_A = J_C + m (l_C)^2 [kg m^2] (seed eq. 2)."""
        return self.J_C + self.mass * (self.lC_over_l * caster_length) ** 2

    @property
    def sliding_coefficient(self) -> float:
        """N of the sliding limits s±(x) = ±N (a² - x²) [1/m] (seed eq. 9)."""
        return 3.0 * self.Fz * self.mu / (4.0 * self.a**3 * self.k)

    def as_dict(self) -> dict:
        return asdict(self)
