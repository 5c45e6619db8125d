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

from .contact import REAR_RAMP, clamp, periodic_contact, rear_values, roll, segment_integrals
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

    Where a tip lives longer than a period (ages > N: low speed, long patch delay) the tips'
    derivative vectors are kept folded onto the N mesh points from the start, so each step costs
    N² instead of N × age: the cost grows like N² × ages, not N × ages²."""
    n = np.asarray(psi).size
    torque, jac, dM_ds = _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=True)
    if jac.shape[1] == n:
        return torque, jac, dM_ds
    by_delay, ages = jac, jac.shape[1]
    rows, delays = np.arange(n), np.arange(ages)
    jac = np.zeros((n, n))
    np.add.at(jac, (np.repeat(rows, ages), ((rows[:, None] - delays[None, :]) % n).ravel()), by_delay.ravel())
    return torque, jac, dM_ds


def torque_delay_jacobian(p: ModelParameters, towing_speed, caster_length, psi, period):
    """(M [N m], G [N m/rad], ∂M/∂ds [N]) with G[i, d] = ∂M_i/∂ψ(t_i - d T/N), d = 0..ages-1:
    the derivative by delay, not wrapped (what the monodromy matrix needs)."""
    return _forward_derivatives(p, towing_speed, caster_length, psi, period, wrap=False)


def _forward_derivatives(p: ModelParameters, towing_speed, caster_length, psi, period, wrap):
    """The forward-mode pass. Each tip's derivatives are stored by offset from its entry
    (columns 0..ages-1) or, with wrap and ages > N, by mesh index of the yaw angle (column
    (entry + offset) mod N); returns (torque, G by delay or the wrapped N × N Jacobian, ∂M/∂ds)."""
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
    gx, gq = p.k * gx[:rows][::-1], p.k * gq[:rows][::-1]  # now indexed by age j, column i

    k = np.arange(n)
    ages = rows
    folded = wrap and ages > n
    width = n if folded else ages
    out = np.zeros((n, width))  # folded: ∂M_i/∂ψ_m; else by delay: out[i, d] = ∂M_i/∂ψ_{i-d}
    dM_ds = np.zeros(n)
    x0, q0, s_count = np.full(n, p.a), np.zeros(n), np.zeros(n)
    anchor = np.zeros(n, dtype=int)  # column of ψ0's derivative (its offset, or its mesh index)
    if folded:
        anchor = k.copy()
    dx0, dq0 = np.zeros((n, width)), np.zeros((n, width))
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
        w = width if folded else j + 1  # columns that can be non-zero
        now = (k + j) % n if folded else j  # column of ψ now
        # d(x, q)/dψ of a sticking tip: its anchor's derivatives rotated by Δ, plus the direct
        # terms at ψ now and at the anchor's ψ0
        direct_x, direct_q = S * np.sin(psi_now) + A, S * np.cos(psi_now) - B
        dx_ds = cd * dx0_ds + sd * dq0_ds - np.cos(psi_now) * (s_count + 1)
        dq_ds = -sd * dx0_ds + cd * dq0_ds + np.sin(psi_now) * (s_count + 1)
        qc, slides = clamp(p, x, qt)
        slides &= x >= -p.a
        sl = np.flatnonzero(slides)
        slope = np.sign(qc[sl]) * (-2 * p.sliding_coefficient * x[sl])
        # this tip's share of the torque at mesh time i = k + j (a permutation of k): the
        # integrals depend on the trial deformation, sliding or not: cx dx + cq dqt, formed
        # without the rotated vectors themselves (the costly part)
        i = (k + j) % n
        cx, cq = gx[j, i], gq[j, i]
        share = (cx * cd - cq * sd)[:, None] * dx0[:, :w] + (cx * sd + cq * cd)[:, None] * dq0[:, :w]
        share[rows_n, now] += cx * direct_x + cq * direct_q
        share[rows_n, anchor] += -cx * A + cq * B
        if folded:
            out[i] += share
        else:
            out[i, :w] += share[:, ::-1]  # delay j - offset
        dM_ds[i] += cx * dx_ds + cq * dq_ds
        if sl.size:  # sliding tips are re-anchored on the limit: dq = slope dx
            dx_sl = cd[sl, None] * dx0[sl, :w] + sd[sl, None] * dq0[sl, :w]
            dx_sl[np.arange(sl.size), now[sl] if folded else now] += direct_x[sl]
            dx_sl[np.arange(sl.size), anchor[sl]] -= A[sl]
            dq_ds[sl] = slope * dx_ds[sl]
        # re-anchor the tips that slide
        s_count += 1
        x0[sl], q0[sl], psi0[sl], s_count[sl] = x[sl], qc[sl], psi_now[sl], 0
        anchor[sl] = now[sl] if folded else j
        if sl.size:
            dx0[sl, :w], dq0[sl, :w] = dx_sl, slope[:, None] * dx_sl
        dx0_ds[sl], dq0_ds[sl] = dx_ds[sl], dq_ds[sl]
    # age 0 (the tip entering at t_i sits at x = a, q = 0 whatever ψ): no contribution
    return torque, out, dM_ds
