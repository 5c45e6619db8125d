"""Analytic derivative of the contact torque on a periodic history (for Newton and Floquet).

For the torques M_i = M(t_i) of `periodic_contact` this gives ∂M_i/∂ψ_j (N × N) and ∂M_i/∂ds
(ds = V T / N, the travel per mesh step), in one pass of forward-mode differentiation along the
tips' lives: each tip carries the derivatives of its anchor (x0, q0) with respect to the yaw
angles of its past (offsets 0..age from its entry), of ψ0 (one-hot at the anchor's offset) and
of its travel s. The exact segment integrals of the clamped line through the trial
deformations are differentiated in closed form (`segment_integrals(gradients=True)`). The
sliding mask is held fixed: the zero problem is piecewise smooth (and continuous) and this is
its derivative on the current piece.
"""

from __future__ import annotations

import numpy as np

from .contact import REAR_RAMP, periodic_contact, rear_values, segment_integrals
from .contact_kernels import forward_derivatives
from .parameters import ModelParameters


def _integral_gradients(p: ModelParameters, l, x, qt):
    """(torque/k per column, ∂(torque/k)/∂x_r, ∂(torque/k)/∂qt_r) (rows r of the tips, oldest
    first, columns = mesh times), as `patch_integrals` computes them: x and the trial
    deformations qt include the leading edge (a, 0) as their last row (held fixed)."""
    values, r, f, has, beta, lam = rear_values(p, x, qt)
    clip_rear = np.ones(x[:-1].shape, dtype=bool)
    clip_rear[0] = x[0] < -p.a
    moment, _, (d_xa, d_ga, d_xb, d_gb) = segment_integrals(p, l, x[:-1], values[:-1], x[1:], values[1:], True, clip_rear, True)
    gx, gq = np.zeros(x.shape), np.zeros(x.shape)
    gx[:-1] += d_xa
    gq[:-1] += d_ga
    gx[1:] += d_xb
    gq[1:] += d_gb
    # the rear value v_r = t_r + β (e - t_r), e = t_f + λ (t_f1 - t_f): the chain rule
    c = np.flatnonzero(has)
    rc, fc = r[c], f[c]
    f1 = np.minimum(fc + 1, x.shape[0] - 1)
    G = gq[rc, c].copy()
    b, lm = beta[c], lam[c]
    t_r, t_f, t_f1 = qt[rc, c], qt[fc, c], qt[f1, c]
    x_r, x_f, x_f1 = x[rc, c], x[fc, c], x[f1, c]
    e = t_f + lm * (t_f1 - t_f)
    span, D = x_f - x_r, np.where(x_f1 > x_f, x_f1 - x_f, np.inf)
    inner = (b > 0) & (b < 1)
    db_dxr = np.where(inner, (-p.a - x_f) / span**2, 0.0) / REAR_RAMP
    db_dxf = np.where(inner, (p.a + x_r) / span**2, 0.0) / REAR_RAMP
    slope = t_f1 - t_f
    gq[rc, c] = G * (1 - b)
    np.add.at(gq, (fc, c), G * b * (1 - lm))
    np.add.at(gq, (f1, c), G * b * lm)
    np.add.at(gx, (rc, c), G * (db_dxr * (e - t_r) + b * slope / D))
    np.add.at(gx, (fc, c), G * (db_dxf * (e - t_r) + b * slope * (x_r - x_f1) / D**2))
    np.add.at(gx, (f1, c), G * (-b * slope * (x_r - x_f) / D**2))
    gx[-1] = gq[-1] = 0.0  # the leading edge is fixed
    return np.sum(moment, axis=0), gx, gq


def torque_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], ∂M/∂ψ [N m/rad], ∂M/∂ds [N]) for the periodic history ψ on N mesh points:
    the delays of `torque_delay_jacobian` wrapped around the period.

    A tip's derivative vector is kept sparse, at the mesh points of its entry and of its slides
    (`contact_kernels.forward_derivatives`); a tip that has not slid yet has none to carry. The
    cost is about N × ages × (1 + the slides a tip has made so far), not N × ages²."""
    return _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=True)


def torque_delay_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], G [N m/rad], ∂M/∂ds [N]) with G[i, d] = ∂M_i/∂ψ(t_i - d T/N), d = 0..ages-1:
    the derivative by delay, not wrapped (what the monodromy matrix needs)."""
    return _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=False)


def _forward_derivatives(p: ModelParameters, towing_speed, caster_length, psi, period, wrap):
    """The forward-mode pass. Each tip's derivatives are stored by offset from its entry
    (columns 0..ages-1) or, with wrap, by mesh index of the yaw angle (column (entry + offset)
    mod N); returns (torque, G by delay or the wrapped N × N Jacobian, ∂M/∂ds)."""
    l = caster_length
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    ds = towing_speed * period / n
    field = periodic_contact(p, towing_speed, l, psi, period)
    rows = field.x.shape[0]  # tip rows, oldest first: row r holds age rows - 1 - r
    lead = (1, n)
    xg = np.concatenate([field.x, np.full(lead, p.a)])
    qtg = np.concatenate([field.q_trial, np.zeros(lead)])
    torque, gx, gq = _integral_gradients(p, l, xg, qtg)  # the torque as `field.integrals` gives it
    torque = p.k * torque
    gx = np.ascontiguousarray(p.k * gx[:rows][::-1])  # now indexed by age j, column i
    gq = np.ascontiguousarray(p.k * gq[:rows][::-1])

    out, dM_ds = forward_derivatives(p.a, p.sliding_coefficient, float(l), psi, float(ds), gx, gq, wrap)
    # age 0 (the tip entering at t_i sits at x = a, q = 0 whatever ψ): no contribution
    return torque, out, dM_ds
