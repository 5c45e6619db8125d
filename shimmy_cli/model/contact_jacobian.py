"""Analytic derivative of the contact torque on a periodic history (for Newton and Floquet).

For the torques M_i = M(t_i) of `periodic_contact` this gives ∂M_i/∂ψ_j (N × N) and ∂M_i/∂ds
(ds = V T / N, the travel per mesh step), in one pass of forward-mode differentiation along the
tips' lives: each tip carries the derivatives of its anchor (x0, q0) with respect to the yaw
angles of its past (offsets 0..age from its entry), of ψ0 (one-hot at the anchor's offset) and
of its travel s. The trapezoid weights and the exact rear-edge integral are differentiated per
mesh time (the rear edge by central differences of its few inputs). The sliding mask is held
fixed: the zero problem is piecewise smooth and this is its derivative on the current piece.
"""

from __future__ import annotations

import numpy as np

from .contact import _rear_edge, clamp, periodic_contact, roll
from .parameters import ModelParameters


def _integral_gradients(p: ModelParameters, l, x, q, qt):
    """∂torque/∂x_r and ∂torque/∂q_r (rows r of the tips, oldest first, columns = mesh times),
    torque/k, as `patch_integrals` computes it. x, q (clamped), qt (trial) include the leading
    edge (a, 0) as their last row (held fixed)."""
    a = p.a
    R, n = x.shape
    cols = np.arange(n)
    inside = x >= -a
    sticking = inside & (q == qt)
    i1 = np.argmax(sticking, axis=0)
    i2 = np.minimum(i1 + 1, R - 1)
    ib = np.maximum(i1 - 1, 0)
    behind = (i1 > 0) & inside[ib, cols]
    f = (x - l) * q
    valid = np.arange(R - 1)[:, None] >= i1[None, :]  # segment r (rows r, r+1) ahead of tip 1
    w = np.diff(x, axis=0)
    gx, gq = np.zeros((R, n)), np.zeros((R, n))
    seg_f, seg_q = 0.5 * (f[:-1] + f[1:]), 0.5 * w
    # segment r contributes to its left (r) and right (r + 1) rows
    gx[:-1] += np.where(valid, -seg_f + seg_q * q[:-1], 0.0)
    gx[1:] += np.where(valid, seg_f + seg_q * q[1:], 0.0)
    gq[:-1] += np.where(valid, seg_q * (x[:-1] - l), 0.0)
    gq[1:] += np.where(valid, seg_q * (x[1:] - l), 0.0)
    # rear edge: central differences in its inputs (x_prev, x1, q1, x2, q2)
    args = [
        np.where(behind, x[ib, cols], -a),
        np.where(behind, np.sign(q[ib, cols]), 0.0),
        x[i1, cols],
        q[i1, cols],
        x[i2, cols],
        q[i2, cols],
    ]
    rows = [ib, None, i1, i1, i2, i2]
    kinds = [gx, None, gx, gq, gx, gq]
    for k in (0, 2, 3, 4, 5):
        h = 1e-7 * max(p.a, 1e-12) if k in (0, 2, 4) else 1e-7 * max(np.max(np.abs(q)), 1e-12)
        up, down = list(args), list(args)
        up[k], down[k] = args[k] + h, args[k] - h
        d = (_rear_edge(p, l, *up)[0] - _rear_edge(p, l, *down)[0]) / (2 * h)
        if k == 0:
            d = np.where(behind, d, 0.0)
        np.add.at(kinds[k], (rows[k], cols), d)
    gx[-1] = gq[-1] = 0.0  # the leading edge is fixed
    return gx, gq


def torque_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], ∂M/∂ψ [N m/rad], ∂M/∂ds [N]) for the periodic history ψ on N mesh points."""
    l = caster_length
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    ds = towing_speed * period / n
    field = periodic_contact(p, towing_speed, l, psi, period)
    torque, _ = field.integrals(p, l)
    rows = field.x.shape[0]  # tip rows, oldest first: row r holds age rows - 1 - r
    lead = (1, n)
    xg = np.concatenate([field.x, np.full(lead, p.a)])
    qg = np.concatenate([field.q, np.zeros(lead)])
    qtg = np.concatenate([field.q_trial, np.zeros(lead)])
    gx, gq = _integral_gradients(p, l, xg, qg, qtg)
    gx, gq = p.k * gx[:rows][::-1], p.k * gq[:rows][::-1]  # now indexed by age j, column i

    k = np.arange(n)
    ages = rows
    jac = np.zeros((n, n))
    dM_ds = np.zeros(n)
    x0, q0, s_count = np.full(n, p.a), np.zeros(n), np.zeros(n)
    anchor = np.zeros(n, dtype=int)  # offset of ψ0 from the entry
    dx0, dq0 = np.zeros((n, ages)), np.zeros((n, ages))
    dx0_ds, dq0_ds = np.zeros(n), np.zeros(n)
    psi0 = psi.copy()
    offsets = np.arange(ages)
    for j in range(1, ages):
        psi_now = psi[(k + j) % n]
        S = (s_count + 1) * ds
        x, qt = roll(l, x0, q0, psi0, S, psi_now)
        d = psi_now - psi0
        cd, sd = np.cos(d), np.sin(d)
        A = qt - S * np.sin(psi_now)  # -rel sin d + q0 cos d
        B = x - l + S * np.cos(psi_now)  # rel cos d + q0 sin d
        now, anc = offsets[None, :] == j, offsets[None, :] == anchor[:, None]
        dx = cd[:, None] * dx0 + sd[:, None] * dq0 + now * (S * np.sin(psi_now) + A)[:, None] - anc * A[:, None]
        dq = -sd[:, None] * dx0 + cd[:, None] * dq0 + now * (S * np.cos(psi_now) - B)[:, None] + anc * B[:, None]
        dx_ds = cd * dx0_ds + sd * dq0_ds - np.cos(psi_now) * (s_count + 1)
        dq_ds = -sd * dx0_ds + cd * dq0_ds + np.sin(psi_now) * (s_count + 1)
        qc, slides = clamp(p, x, qt)
        slides &= x >= -p.a
        slope = np.where(slides, np.sign(qc) * (-2 * p.sliding_coefficient * x), 0.0)
        dq = np.where(slides[:, None], slope[:, None] * dx, dq)
        dq_ds = np.where(slides, slope * dx_ds, dq_ds)
        # torque at mesh time i = k + j gets this tip's share
        i = (k + j) % n
        cx, cq = gx[j, i], gq[j, i]
        contrib = cx[:, None] * dx + cq[:, None] * dq
        np.add.at(jac, (i[:, None], (k[:, None] + offsets[None, : j + 1]) % n), contrib[:, : j + 1])
        np.add.at(dM_ds, i, cx * dx_ds + cq * dq_ds)
        # re-anchor the tips that slide
        x0, q0 = np.where(slides, x, x0), np.where(slides, qc, q0)
        psi0 = np.where(slides, psi_now, psi0)
        anchor = np.where(slides, j, anchor)
        s_count = np.where(slides, 0, s_count + 1)
        dx0 = np.where(slides[:, None], dx, dx0)
        dq0 = np.where(slides[:, None], dq, dq0)
        dx0_ds, dq0_ds = np.where(slides, dx_ds, dx0_ds), np.where(slides, dq_ds, dq0_ds)
    # age 0 (the tip entering at t_i sits at x = a, q = 0 whatever ψ): no contribution
    return torque, jac, dM_ds
