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

from .contact import _rear_edge, _rear_edge_no_sliding, clamp, periodic_contact, roll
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
    # On the rectilinear motion (q ≡ 0) the sliding zone has zero width and the derivative is
    # the limit of small amplitude: the rear edge without sliding.
    edge = _rear_edge if np.any(q) else _rear_edge_no_sliding
    rows = [ib, None, i1, i1, i2, i2]
    kinds = [gx, None, gx, gq, gx, gq]
    for k in (0, 2, 3, 4, 5):
        h = 1e-7 * max(p.a, 1e-12) if k in (0, 2, 4) else 1e-7 * max(np.max(np.abs(q)), 1e-12)
        up, down = list(args), list(args)
        up[k], down[k] = args[k] + h, args[k] - h
        d = (edge(p, l, *up)[0] - edge(p, l, *down)[0]) / (2 * h)
        if k == 0:
            d = np.where(behind, d, 0.0)
        np.add.at(kinds[k], (rows[k], cols), d)
    gx[-1] = gq[-1] = 0.0  # the leading edge is fixed
    return gx, gq


def torque_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], ∂M/∂ψ [N m/rad], ∂M/∂ds [N]) for the periodic history ψ on N mesh points:
    the delays of `torque_delay_jacobian` wrapped around the period."""
    torque, by_delay, dM_ds = torque_delay_jacobian(p, towing_speed, caster_length, psi, period)
    n, ages = by_delay.shape
    rows, delays = np.arange(n), np.arange(ages)
    jac = np.zeros((n, n))
    np.add.at(jac, (np.repeat(rows, ages), ((rows[:, None] - delays[None, :]) % n).ravel()), by_delay.ravel())
    return torque, jac, dM_ds


def torque_delay_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], G [N m/rad], ∂M/∂ds [N]) with G[i, d] = ∂M_i/∂ψ(t_i - d T/N), d = 0..ages-1:
    the derivative by delay, not wrapped (what the monodromy matrix needs)."""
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
    by_delay = np.zeros((n, ages))  # by_delay[i, d] = ∂M_i/∂ψ_{i-d}
    dM_ds = np.zeros(n)
    x0, q0, s_count = np.full(n, p.a), np.zeros(n), np.zeros(n)
    anchor = np.zeros(n, dtype=int)  # offset of ψ0 from the entry
    dx0, dq0 = np.zeros((n, ages)), np.zeros((n, ages))
    dx0_ds, dq0_ds = np.zeros(n), np.zeros(n)
    psi0 = psi.copy()
    rows_n = np.arange(n)
    for j in range(1, ages):
        psi_now = psi[(k + j) % n]
        S = (s_count + 1) * ds
        x, qt = roll(l, x0, q0, psi0, S, psi_now)
        d = psi_now - psi0
        cd, sd = np.cos(d), np.sin(d)
        A = qt - S * np.sin(psi_now)  # -rel sin d + q0 cos d
        B = x - l + S * np.cos(psi_now)  # rel cos d + q0 sin d
        w = j + 1  # offsets 0..j can be non-zero
        # d(x, q)/dψ of a sticking tip: its anchor's derivatives rotated by Δ, plus the direct
        # terms at offset j (ψ now) and at the anchor's offset (ψ0)
        direct_x, direct_q = S * np.sin(psi_now) + A, S * np.cos(psi_now) - B
        dx_ds = cd * dx0_ds + sd * dq0_ds - np.cos(psi_now) * (s_count + 1)
        dq_ds = -sd * dx0_ds + cd * dq0_ds + np.sin(psi_now) * (s_count + 1)
        qc, slides = clamp(p, x, qt)
        slides &= x >= -p.a
        sl = np.flatnonzero(slides)
        slope = np.sign(qc[sl]) * (-2 * p.sliding_coefficient * x[sl])
        dq_ds[sl] = slope * dx_ds[sl]
        # this tip's share of the torque at mesh time i = k + j (a permutation of k):
        # cx dx + cq dq, formed without the rotated vectors themselves (the costly part)
        i = (k + j) % n
        cx, cq = gx[j, i], gq[j, i]
        share = (cx * cd - cq * sd)[:, None] * dx0[:, :w] + (cx * sd + cq * cd)[:, None] * dq0[:, :w]
        share[:, j] += cx * direct_x + cq * direct_q
        share[rows_n, anchor] += -cx * A + cq * B
        if sl.size:  # sliding tips: dq = slope dx, and dx is their new anchor derivative
            dx_sl = cd[sl, None] * dx0[sl, :w] + sd[sl, None] * dq0[sl, :w]
            dx_sl[:, j] += direct_x[sl]
            dx_sl[np.arange(sl.size), anchor[sl]] -= A[sl]
            share[sl] = (cx[sl] + cq[sl] * slope)[:, None] * dx_sl
        by_delay[i, :w] += share[:, ::-1]  # delay j - offset
        dM_ds[i] += cx * dx_ds + cq * dq_ds
        # re-anchor the tips that slide
        s_count += 1
        x0[sl], q0[sl], psi0[sl], anchor[sl], s_count[sl] = x[sl], qc[sl], psi_now[sl], j, 0
        if sl.size:
            dx0[sl, :w], dq0[sl, :w] = dx_sl, slope[:, None] * dx_sl
        dx0_ds[sl], dq0_ds[sl] = dx_ds[sl], dq_ds[sl]
    # age 0 (the tip entering at t_i sits at x = a, q = 0 whatever ψ): no contribution
    return torque, by_delay, dM_ds
