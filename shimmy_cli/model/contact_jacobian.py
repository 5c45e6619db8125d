"""Analytic derivative of the contact torque on a periodic history (for Newton and Floquet).

For the torques M_i = M(t_i) of `periodic_integrals` (the collocation residual's) this gives
∂M_i/∂ψ_j (N × N) and ∂M_i/∂ds (ds = V T / N, the travel per mesh step), in one pass of
forward-mode differentiation along the tips' lives: each tip carries the derivatives of its
anchor (x0, q0) with respect to the yaw angles of its past (nonzero at its entry and its
slides only), of ψ0 (one-hot at the anchor's offset) and of its travel s. The exact segment
integrals of the clamped line through the trial deformations are differentiated in closed
form (`contact_kernels.tip_gradients`). The sliding mask is held fixed: the zero problem is
piecewise smooth (and continuous) and this is its derivative on the current piece.
"""

from __future__ import annotations

from .contact import REAR_RAMP, as_kernel_array, followed_tips
from .contact_kernels import forward_derivatives, tip_gradients


def torque_jacobian(p, towing_speed, caster_length, psi, period):
    """(M [N m], ∂M/∂ψ [N m/rad], ∂M/∂ds [N]) for the periodic history ψ on N mesh points:
    the delays of `torque_delay_jacobian` wrapped around the period.

    A tip's derivative vector is kept sparse, at the mesh points of its entry and of its slides
    (`contact_kernels.forward_derivatives`); a tip that has not slid yet has none to carry. The
    cost is about N × ages × (1 + the slides a tip has made so far), not N × ages²."""
    return _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=True)


def torque_delay_jacobian(p, towing_speed, caster_length, psi, period):
    """(M [N m], G [N m/rad], ∂M/∂ds [N]) with G[i, d] = ∂M_i/∂ψ(t_i - d T/N), d = 0..ages-1:
    the derivative by delay, not wrapped (what the monodromy matrix needs)."""
    return _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=False)


def _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap):
    """The forward-mode pass. Each tip's derivatives are stored by offset from its entry
    (columns 0..ages-1) or, with wrap, by mesh index of the yaw angle (column (entry + offset)
    mod N); returns (torque, G by delay or the wrapped N × N Jacobian, ∂M/∂ds)."""
    l = float(caster_length)
    psi = as_kernel_array(psi)
    ds = float(towing_speed * period / psi.size)
    # the torque (as `contact.periodic_integrals` gives it) and its gradients by tip, by age
    moment, gx, gq = tip_gradients(p.a, p.sliding_coefficient, l, *followed_tips(p, l, psi, ds), REAR_RAMP)
    out, dM_ds = forward_derivatives(p.a, p.sliding_coefficient, l, psi, ds, p.k * gx, p.k * gq, wrap)
    # age 0 (the tip entering at t_i sits at x = a, q = 0 whatever ψ): no contribution
    return p.k * moment, out, dM_ds
