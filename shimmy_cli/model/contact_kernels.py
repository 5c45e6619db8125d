"""Compiled inner loops of the contact model (numba): the tips' lives over a periodic yaw
history and the forward-mode derivative along them.

One tip and one step at a time, the arithmetic of `contact.roll` / `contact.clamp` and of the
derivative rules documented in `contact_jacobian`; the array code around them (the gather by
age, the segment integrals and their gradients) stays in numpy. Why compiled: a tip lives
hundreds of mesh steps in the low-speed lobes, and a Python loop over steps with array
operations over tips spends most of its time in per-operation overhead; a tip that has never
slid has zero anchor derivatives, which a loop can skip and an array operation cannot.
Lengths in m, angles in rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _rolled(l, x0, q0, s, cp, sp, cd, sd):
    """`contact.roll` for one tip (cp, sp = cos ψ, sin ψ; cd, sd = cos, sin of ψ - ψ0):
    (x, q, cos Δ, sin Δ)."""
    rel = x0 - l
    return l - s * cp + rel * cd + q0 * sd, s * sp - rel * sd + q0 * cd, cd, sd


@njit(cache=True, inline="always")
def _roll_cs(l, x0, q0, c0, s0, s, cp, sp):
    """`_rolled` with the anchor's yaw ψ0 given by c0, s0 = cos ψ0, sin ψ0: cos Δ, sin Δ by the
    difference formulas, no transcendental call."""
    return _rolled(l, x0, q0, s, cp, sp, cp * c0 + sp * s0, sp * c0 - cp * s0)


@njit(cache=True, inline="always")
def _clamp(a, N, x, q):
    """q clamped to the sliding limits ±N (a² - x²) (`contact.clamp` for one tip)."""
    lim = N * max(a * a - x * x, 0.0)
    return min(max(q, -lim), lim)


@njit(cache=True)
def follow_tips(a, N, l, psi, ds, sliding, max_steps):
    """(x, trial q) of the tip that entered at mesh time k, j steps later (row j, column k),
    rows 0.. until the step at which every tip has left the patch (x < -a), at most max_steps.

    a: contact half-length, N: sliding coefficient (s±(x) = ±N (a² - x²)), l: caster length,
    psi: the periodic yaw history on the mesh, ds: travel per mesh step. sliding=False: no clamp.
    """
    return _follow_first(a, N, l, psi, ds, sliding, max_steps, psi.size)


@njit(cache=True)
def _follow_first(a, N, l, psi, ds, sliding, max_steps, m):
    """`follow_tips` for the tips that entered at mesh times k < m only (columns 0..m-1)."""
    n = psi.size
    xs = np.empty((max_steps, m))
    qts = np.empty((max_steps, m))
    x0 = np.full(m, a)
    q0 = np.zeros(m)
    # the yaw angles and the anchors' are mesh values: their cosines and sines once, and
    # cos/sin of ψ - ψ0 by the difference formulas (no transcendental call per tip and step)
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    c0, s0 = cos_psi[:m].copy(), sin_psi[:m].copy()
    s = np.zeros(m)
    xs[0, :] = a
    qts[0, :] = 0.0
    steps = max_steps
    for j in range(1, max_steps):
        all_out = True
        for k in range(m):
            i = (k + j) % n
            cp, sp = cos_psi[i], sin_psi[i]
            sk = s[k] + ds
            x, q, _, _ = _roll_cs(l, x0[k], q0[k], c0[k], s0[k], sk, cp, sp)
            xs[j, k] = x
            qts[j, k] = q
            s[k] = sk
            if sliding:
                qc = _clamp(a, N, x, q)
                if qc != q and x >= -a:  # slides: re-anchored on the limit
                    s[k], x0[k], q0[k], c0[k], s0[k] = 0.0, x, qc, cp, sp
            if not x < -a:
                all_out = False
        if all_out:
            steps = j + 1
            break
    return xs[:steps], qts[:steps]


@njit(cache=True)
def forward_derivatives(a, N, l, psi, ds, gx, gq, folded):
    """(∂M/∂ψ, ∂M/∂ds) from the integrals' gradients gx, gq (ages × n: row = age j, column =
    mesh time i; torque per unit x and trial q of the tip of that age at that time).

    folded: out[i, m] = ∂M_i/∂ψ_m (n × n, delays wrapped); else out[i, d] = ∂M_i/∂ψ_{i-d}
    (n × ages, by delay). Each tip carries the derivatives of its anchor (x0, q0) with respect
    to the yaw angles of its past; they are zero until the tip first slides, and nonzero only at
    the yaw angles of its entry and of its slides (each slide re-anchors the tip: the old
    derivative rotated, plus the present and the old anchor's yaw). They are kept sparse, as
    (column, value) entries times one running factor: after the first slide ∂q0 = slope ∂x0,
    so the rotation of a slide scales ∂x0 by cos Δ + slope sin Δ. A step costs the number of
    entries, not the tip's age: N × ages × (slides a tip has made), not N × ages².
    """
    ages, n = gx.shape
    width = n if folded else ages
    out = np.zeros((n, width))
    dM_ds = np.zeros(n)
    cols = np.empty(2 * ages + 2, dtype=np.int64)  # ∂x0/∂ψ = scale × Σ vals[e] at cols[e]
    vals = np.empty(2 * ages + 2)
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    for k in range(n):
        x0, q0, c0, s0, s_count = a, 0.0, cos_psi[k], sin_psi[k], 0.0
        anchor = k if folded else 0  # column of ψ0 (folded), else its offset from the entry
        count, scale, slope0 = 0, 1.0, 0.0
        dx0_ds, dq0_ds = 0.0, 0.0
        slid = False
        for j in range(1, ages):
            i = (k + j) % n
            cp, sp = cos_psi[i], sin_psi[i]
            S = (s_count + 1) * ds
            x, qt, cd, sd = _roll_cs(l, x0, q0, c0, s0, S, cp, sp)
            A = qt - S * sp  # -rel sin d + q0 cos d
            B = x - l + S * cp  # rel cos d + q0 sin d
            now = i if folded else j  # column of ψ now (folded), else offset
            direct_x, direct_q = S * sp + A, S * cp - B
            dx_ds = cd * dx0_ds + sd * dq0_ds - cp * (s_count + 1)
            dq_ds = -sd * dx0_ds + cd * dq0_ds + sp * (s_count + 1)
            cx, cq = gx[j, i], gq[j, i]
            if slid:  # the anchor's derivatives rotated by Δ, weighted by the gradients
                coef = (cx * cd - cq * sd + (cx * sd + cq * cd) * slope0) * scale
                if folded:
                    for e in range(count):
                        out[i, cols[e]] += coef * vals[e]
                else:
                    for e in range(count):
                        out[i, j - cols[e]] += coef * vals[e]
            out[i, now if folded else 0] += cx * direct_x + cq * direct_q
            out[i, anchor if folded else j - anchor] += -cx * A + cq * B
            dM_ds[i] += cx * dx_ds + cq * dq_ds
            qc = _clamp(a, N, x, qt)
            if qc != qt and x >= -a:  # slides: re-anchored on the limit, dq = slope dx
                sign = 1.0 if qc > 0 else (-1.0 if qc < 0 else 0.0)
                slope = sign * (-2.0 * N * x)
                if slid:
                    scale *= cd + sd * slope0
                if not slid or scale == 0.0:
                    count, scale = 0, 1.0
                elif abs(scale) < 1e-150 or abs(scale) > 1e150:
                    for e in range(count):
                        vals[e] *= scale
                    scale = 1.0
                if count > 0 and cols[count - 1] == anchor:
                    vals[count - 1] -= A / scale
                else:
                    cols[count], vals[count] = anchor, -A / scale
                    count += 1
                cols[count], vals[count] = now, direct_x / scale
                count += 1
                x0, q0, c0, s0, s_count, anchor, slope0 = x, qc, cp, sp, 0.0, now, slope
                dx0_ds, dq0_ds = dx_ds, slope * dx_ds
                slid = True
            else:
                s_count += 1
    return out, dM_ds


@njit(cache=True, inline="always")
def _line_antiderivatives(l, m, c, x):
    """(∫ (x - l) (m x + c) dx, ∫ (m x + c) dx) at x."""
    return x * x * (m * x / 3 + (c - l * m) / 2) - l * c * x, x * (m * x / 2 + c)


@njit(cache=True, inline="always")
def _limit_antiderivatives(a, N, l, x):
    """(∫ (x - l) L dx, ∫ L dx) at x, L = N (a² - x²)."""
    a2 = a * a
    return N * (x * x * (a2 / 2 - x * x / 4 + l * x / 3) - l * a2 * x), N * x * (a2 - x * x / 3)


@njit(cache=True)
def _clamped_segment(a, N, l, m, c, lo, hi):
    """(moment, force, P1, P2) over [lo, hi] of the line m x + c clamped to ±L: g - L =
    N x² + m x + c - N a² is negative between its roots and g + L positive between its roots,
    so the line lies within ±L on one interval (the intersection), clamped to one sign before
    and to one sign after it. [p1, p2]: the unclamped piece."""
    d_up = m * m - 4 * N * (c - N * a * a)
    d_dn = m * m + 4 * N * (c + N * a * a)
    r_up, r_dn = math.sqrt(max(d_up, 0.0)), math.sqrt(max(d_dn, 0.0))
    start = max(-m - r_up, m - r_dn) / (2 * N)
    end = min(-m + r_up, m + r_dn) / (2 * N)
    if d_up <= 0 or d_dn <= 0 or start >= end:
        p1 = p2 = hi
    else:
        p1 = min(max(start, lo), hi)
        p2 = min(max(end, lo), hi)
    moment = force = 0.0
    for u, w in ((lo, p1), (p2, hi)):  # the clamped pieces, the sign from the line's middle
        sign = 1.0 if m * (0.5 * (u + w)) + c > 0 else -1.0
        mw, fw = _limit_antiderivatives(a, N, l, w)
        mu, fu = _limit_antiderivatives(a, N, l, u)
        moment += sign * (mw - mu)
        force += sign * (fw - fu)
    mw, fw = _line_antiderivatives(l, m, c, p2)
    mu, fu = _line_antiderivatives(l, m, c, p1)
    moment += mw - mu
    force += fw - fu
    return moment, force, p1, p2


@njit(cache=True, inline="always")
def _piece_moments(l, p1, p2):
    """(∫ (x - l) dx, ∫ x (x - l) dx) over [p1, p2]."""
    return (p2 * p2 - p1 * p1) / 2 - l * (p2 - p1), (p2 * p2 * p2 - p1 * p1 * p1) / 3 - l * (p2 * p2 - p1 * p1) / 2


@njit(cache=True)
def _segment(a, N, l, xa, ga, xb, gb, sliding, clip_rear):
    """One segment of `segment_integrals`: (ok, moment, force, m, c, lo, hi, p1, p2), ok False
    where the segment is empty (or outside the patch); [p1, p2] the unclamped piece."""
    width = xb - xa
    if not width > 1e-15:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    m = (gb - ga) / width
    c = ga - m * xa
    lo = max(xa, -a) if clip_rear else -a
    hi = min(xb, a)
    if not hi > lo:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # L - |g| is concave on a segment: the clamp acts inside it only if it acts at an end
    if sliding and (abs(m * lo + c) > N * max(a * a - lo * lo, 0.0) or abs(m * hi + c) > N * max(a * a - hi * hi, 0.0)):
        M, F, p1, p2 = _clamped_segment(a, N, l, m, c, lo, hi)
        return True, M, F, m, c, lo, hi, p1, p2
    mw, fw = _line_antiderivatives(l, m, c, hi)
    mu, fu = _line_antiderivatives(l, m, c, lo)
    return True, mw - mu, fw - fu, m, c, lo, hi, lo, hi


@njit(cache=True)
def segment_integrals(a, N, l, xa, ga, xb, gb, sliding, clip_rear, gradients):
    """Exact ∫ (x - l) q dx and ∫ q dx over segments [xa, xb] ∩ [-a, a] (1-D arrays) of the
    line g through (xa, ga), (xb, gb) clamped to ±L(x) (sliding=False: the line itself);
    where clip_rear is False the segment is extended back to x = -a. With gradients, also
    ∂moment/∂(xa, ga, xb, gb) (else those arrays are empty)."""
    size = xa.size
    moment, force = np.zeros(size), np.zeros(size)
    g_size = size if gradients else 0
    d_xa, d_ga, d_xb, d_gb = np.zeros(g_size), np.zeros(g_size), np.zeros(g_size), np.zeros(g_size)
    for s in range(size):
        ok, M, F, m, c, lo, hi, p1, p2 = _segment(a, N, l, xa[s], ga[s], xb[s], gb[s], sliding, clip_rear[s])
        if not ok:
            continue
        moment[s], force[s] = M, F
        if gradients:
            # only the unclamped piece depends on the tips; the ends add a boundary term where
            # they are the tips themselves
            width = xb[s] - xa[s]
            P1, P2 = _piece_moments(l, p1, p2)
            d_ga[s] = (xb[s] * P1 - P2) / width
            d_gb[s] = (P2 - xa[s] * P1) / width
            d_xa[s], d_xb[s] = -m * d_ga[s], -m * d_gb[s]
            if lo == xa[s]:
                d_xa[s] -= (xa[s] - l) * _q_at(a, N, m, c, xa[s], sliding)
            if hi == xb[s]:
                d_xb[s] += (xb[s] - l) * _q_at(a, N, m, c, xb[s], sliding)
    return moment, force, d_xa, d_ga, d_xb, d_gb


@njit(cache=True)
def instant_integrals(a, N, l, x, g, sliding, rear_ramp):
    """(∫ (x - l) q dx, ∫ q dx) at one instant: tips x (increasing, oldest first, the tip that
    last left the patch possibly first) with trial deformations g, closed by the leading edge
    (a, 0); the rear value blended as `contact.rear_values` does."""
    n = x.size + 1
    xs, gs = np.empty(n), np.empty(n)
    xs[:-1], gs[:-1] = x, g
    return _closed_integrals(a, N, l, xs, gs, n, sliding, rear_ramp)


@njit(cache=True, inline="always")
def _rear_blend(a, x, m, rear_ramp):
    """(f, blend, β, λ) for the m points x (tips oldest first, then the leading edge): f the
    first inside the patch (x ≥ -a); where a tip has left it (f ≥ 1, f + 1 < m), the rear value
    at f - 1 is blended as `contact.rear_values` does, with weight β and λ = (x_r - x_f) /
    (x_{f+1} - x_f) (0 where x_{f+1} ≤ x_f); blend False, β = λ = 0 otherwise."""
    f = 0
    while f < m and x[f] < -a:
        f += 1
    if not (f >= 1 and f + 1 < m):
        return f, False, 0.0, 0.0
    xr, xf, xf1 = x[f - 1], x[f], x[f + 1]
    beta = min(max((-a - xr) / (rear_ramp * max(xf - xr, 1e-15)), 0.0), 1.0)
    lam = (xr - xf) / (xf1 - xf) if xf1 > xf else 0.0
    return f, True, beta, lam


@njit(cache=True)
def _closed_integrals(a, N, l, xs, gs, n, sliding, rear_ramp):
    """`instant_integrals` of the n - 1 tips in xs[:n-1], gs[:n-1] (buffers of at least n
    entries; xs[n-1], gs[n-1] are set to the leading edge and gs is changed at the rear)."""
    xs[n - 1], gs[n - 1] = a, 0.0
    f, blend, beta, lam = _rear_blend(a, xs, n, rear_ramp)
    if blend:
        tr, tf, tf1 = gs[f - 1], gs[f], gs[f + 1]
        gs[f - 1] = tr + beta * (tf + lam * (tf1 - tf) - tr)
    start = max(f - 1, 0)
    moment = force = 0.0
    for s in range(start, n - 1):
        # no tip behind the patch yet (start = 0): the rearmost segment is extended to -a
        ok, M, F, _, _, _, _, _, _ = _segment(a, N, l, xs[s], gs[s], xs[s + 1], gs[s + 1], sliding, s > 0 or start > 0)
        if ok:
            moment += M
            force += F
    return moment, force


@njit(cache=True)
def tip_gradients(a, N, l, xs, qts, rear_ramp):
    """The periodic contact's moment ∫ (x - l) q dx at each mesh time (with sliding, as
    `periodic_integrals` computes it) and its gradients with respect to each present tip's x
    and trial deformation q, from the tips xs, qts of `follow_tips` (with sliding): (moment (n),
    gx, gq (ages × n: row = age j, column = mesh time i)), the tip of age j at t_i having
    entered at i - j (wrapped). The segment gradients as `segment_integrals(gradients=True)`;
    through the rear value's blend by the chain rule (the leading edge (a, 0) is fixed)."""
    ages, n = xs.shape
    moment = np.zeros(n)
    gx, gq = np.zeros((ages, n)), np.zeros((ages, n))
    m = ages + 1  # the tips oldest first, then the leading edge
    x, g, v = np.empty(m), np.empty(m), np.empty(m)
    dx, dg = np.empty(m), np.empty(m)
    for i in range(n):
        for r in range(ages):
            j = ages - 1 - r
            k = (i - j) % n
            x[r], g[r] = xs[j, k], qts[j, k]
        x[ages], g[ages] = a, 0.0
        v[:] = g
        f, blend, beta, lam = _rear_blend(a, x, m, rear_ramp)
        if blend:  # the rear value, as `instant_integrals` blends it
            xr, xf, xf1 = x[f - 1], x[f], x[f + 1]
            tr, tf, tf1 = g[f - 1], g[f], g[f + 1]
            e = tf + lam * (tf1 - tf)
            v[f - 1] = tr + beta * (e - tr)
        start = max(f - 1, 0)
        dx[:] = 0.0
        dg[:] = 0.0
        total = 0.0
        for s in range(start, m - 1):
            xa, xb = x[s], x[s + 1]
            ok, M, _, sl, c, lo, hi, p1, p2 = _segment(a, N, l, xa, v[s], xb, v[s + 1], True, s > 0 or start > 0)
            if not ok:
                continue
            total += M
            width = xb - xa
            P1, P2 = _piece_moments(l, p1, p2)
            d_ga = (xb * P1 - P2) / width
            d_gb = (P2 - xa * P1) / width
            d_xa, d_xb = -sl * d_ga, -sl * d_gb
            if lo == xa:
                d_xa -= (xa - l) * _q_at(a, N, sl, c, xa, True)
            if hi == xb:
                d_xb += (xb - l) * _q_at(a, N, sl, c, xb, True)
            dx[s] += d_xa
            dg[s] += d_ga
            dx[s + 1] += d_xb
            dg[s + 1] += d_gb
        if blend:  # the chain rule through the blended rear value
            rr = f - 1
            G = dg[rr]
            inner = 0.0 < beta < 1.0
            span = xf - xr
            db_dxr = (-a - xf) / span**2 / rear_ramp if inner else 0.0
            db_dxf = (a + xr) / span**2 / rear_ramp if inner else 0.0
            slope = tf1 - tf
            D = xf1 - xf
            dg[rr] = G * (1 - beta)
            dg[f] += G * beta * (1 - lam)
            dg[f + 1] += G * beta * lam
            if xf1 > xf:
                dx[rr] += G * (db_dxr * (e - tr) + beta * slope / D)
                dx[f] += G * (db_dxf * (e - tr) + beta * slope * (xr - xf1) / D**2)
                dx[f + 1] += G * (-beta * slope * (xr - xf) / D**2)
            else:
                dx[rr] += G * db_dxr * (e - tr)
                dx[f] += G * db_dxf * (e - tr)
        moment[i] = total
        for r in range(ages):  # by age; the leading edge (row ages) is fixed
            gx[ages - 1 - r, i] = dx[r]
            gq[ages - 1 - r, i] = dg[r]
    return moment, gx, gq


@njit(cache=True)
def tips_torque(a, N, l, x0, q0, psi0, s, psi, sliding, rear_ramp):
    """∫ (x - l) q dx of tips with anchors (x0, q0, ψ0) and travel s since, at yaw ψ (the
    simulator's `TipState.torque` without the factor k)."""
    return _tips_torque_cs(a, N, l, x0, q0, np.cos(psi0), np.sin(psi0), s, 0.0, psi, sliding, rear_ramp)


@njit(cache=True)
def _tips_torque_cs(a, N, l, x0, q0, c0, s0, s, extra, psi, sliding, rear_ramp):
    """`tips_torque` with the anchors' yaw as c0, s0 = cos ψ0, sin ψ0 and travel s + extra."""
    xs, gs = np.empty(x0.size + 1), np.empty(x0.size + 1)
    return _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, extra, psi, sliding, rear_ramp, xs, gs)


@njit(cache=True)
def _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, extra, psi, sliding, rear_ramp, xs, gs):
    """`_tips_torque_cs` with work buffers xs, gs of at least x0.size + 1 entries."""
    n = x0.size
    cp, sp = math.cos(psi), math.sin(psi)
    for k in range(n):
        xs[k], gs[k], _, _ = _roll_cs(l, x0[k], q0[k], c0[k], s0[k], s[k] + extra, cp, sp)
    return _closed_integrals(a, N, l, xs, gs, n + 1, sliding, rear_ramp)[0]


@njit(cache=True, inline="always")
def _q_at(a, N, m, c, x, sliding):
    g = m * x + c
    if not sliding:
        return g
    L = N * max(a * a - x * x, 0.0)
    return min(max(g, -L), L)


@njit(cache=True)
def advance_tips(a, N, l, x0, q0, psi0, s, psi, ds):
    """The simulator's step of the tips (`TipState.advance`): roll by ds at yaw ψ, re-anchor
    the sliding ones on the limit, drop those that have left the patch but the last of them and
    add a tip at the leading edge. Returns the new (x0, q0, ψ0, s) and (x, q clamped, sliding)."""
    x0, q0, psi0, _, _, s, x, q, sl = _advance_cs(a, N, l, x0, q0, psi0, np.cos(psi0), np.sin(psi0), s, psi, ds)
    return x0, q0, psi0, s, x, q, sl


@njit(cache=True)
def _advance_cs(a, N, l, x0, q0, psi0, c0, s0, s, psi, ds):
    """`advance_tips` with the anchors' yaw also as c0, s0 = cos ψ0, sin ψ0 (carried along:
    a re-anchored or new tip takes cos ψ, sin ψ, computed once): (x0, q0, ψ0, c0, s0, s, x, q,
    sliding)."""
    n = x0.size
    x, q, slides = np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_)
    cp, sp = math.cos(psi), math.sin(psi)
    keep = 0
    for k in range(n):
        x[k], qt, _, _ = _roll_cs(l, x0[k], q0[k], c0[k], s0[k], s[k] + ds, cp, sp)
        q[k] = _clamp(a, N, x[k], qt)
        slides[k] = q[k] != qt and x[k] >= -a
        if x[k] < -a:
            keep = k  # the last tip that has left
    m = n - keep + 1
    nx0, nq0, npsi0, ns = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    nc0, ns0 = np.empty(m), np.empty(m)
    ox, oq, osl = np.empty(m), np.empty(m), np.zeros(m, dtype=np.bool_)
    for r in range(m - 1):
        k = keep + r
        if slides[k]:
            nx0[r], nq0[r], npsi0[r], nc0[r], ns0[r], ns[r] = x[k], q[k], psi, cp, sp, 0.0
        else:
            nx0[r], nq0[r], npsi0[r], nc0[r], ns0[r], ns[r] = x0[k], q0[k], psi0[k], c0[k], s0[k], s[k] + ds
        ox[r], oq[r], osl[r] = x[k], q[k], slides[k]
    nx0[-1], nq0[-1], npsi0[-1], nc0[-1], ns0[-1], ns[-1] = a, 0.0, psi, cp, sp, 0.0
    ox[-1], oq[-1] = a, 0.0
    return nx0, nq0, npsi0, nc0, ns0, ns, ox, oq, osl


@njit(cache=True)
def rk4_run(a, N, k, b_t, J, l, dt, ds, x0, q0, psi0, s, psi, Om, n_steps, record_every, rear_ramp):
    """`simulate.simulate`'s steps, compiled: n_steps classical Runge-Kutta steps of
    J Ω' + b_t Ω = k ∫ (x - l) q dx, ψ' = Ω with the tips' anchors frozen during a step (the
    stages at travel 0, ds/2, ds/2, ds), then `advance_tips` (its cos ψ0, sin ψ0 carried from
    step to step, not recomputed for every tip). Records ψ, Ω and the sliding
    fraction in the patch every record_every steps (row 0: the start, sliding fraction 0).
    Returns (x0, q0, ψ0, s, ψ, Ω, ψ rec, Ω rec, sliding rec, x, q, sliding) at the end."""
    n_rec = n_steps // record_every + 1
    psi_rec, om_rec, sl_rec = np.empty(n_rec), np.empty(n_rec), np.zeros(n_rec)
    psi_rec[0], om_rec[0] = psi, Om
    x, q, sl = np.empty(0), np.empty(0), np.zeros(0, dtype=np.bool_)
    half = 0.5 * ds
    c0, s0 = np.cos(psi0), np.sin(psi0)  # carried along by _advance_cs from here
    xs, gs = np.empty(2 * x0.size + 8), np.empty(2 * x0.size + 8)  # the stages' work buffers
    for n in range(1, n_steps + 1):
        if xs.size < x0.size + 1:
            xs, gs = np.empty(2 * x0.size + 8), np.empty(2 * x0.size + 8)
        # the anchors are frozen over the step's stages
        a1 = (k * _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, 0.0, psi, True, rear_ramp, xs, gs) - b_t * Om) / J
        p2, o2 = psi + 0.5 * dt * Om, Om + 0.5 * dt * a1
        a2 = (k * _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, half, p2, True, rear_ramp, xs, gs) - b_t * o2) / J
        p3, o3 = psi + 0.5 * dt * o2, Om + 0.5 * dt * a2
        a3 = (k * _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, half, p3, True, rear_ramp, xs, gs) - b_t * o3) / J
        p4, o4 = psi + dt * o3, Om + dt * a3
        a4 = (k * _tips_torque_buf(a, N, l, x0, q0, c0, s0, s, ds, p4, True, rear_ramp, xs, gs) - b_t * o4) / J
        psi = psi + dt / 6.0 * (Om + 2 * o2 + 2 * o3 + o4)
        Om = Om + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        x0, q0, psi0, c0, s0, s, x, q, sl = _advance_cs(a, N, l, x0, q0, psi0, c0, s0, s, psi, ds)
        if n % record_every == 0:
            i = n // record_every
            psi_rec[i], om_rec[i] = psi, Om
            inside = slid = 0
            for j in range(x.size):
                if x[j] >= -a:
                    inside += 1
                    slid += sl[j]
            sl_rec[i] = slid / inside if inside else 0.0
    return x0, q0, psi0, s, psi, Om, psi_rec, om_rec, sl_rec, x, q, sl


@njit(cache=True)
def periodic_integrals(a, N, l, psi, ds, sliding, max_steps, rear_ramp, odd):
    """(∫ (x - l) q dx, ∫ q dx) at each mesh time of a periodic yaw history: the tips of
    `follow_tips` gathered by age at mesh time i (the tip of age j entered at i - j, wrapped),
    oldest first, integrated by `instant_integrals`. What `contact.periodic_contact` followed by
    `patch_integrals` gives, without forming the (ages × n) arrays.

    odd: the history is odd over half a period (n even, ψ[k + n/2] = -ψ[k]); the contact is
    then the mirror image half a period on (the same x, q negated: the model is symmetric
    under ψ, q -> -ψ, -q), so only the first half of the tips and instants are computed."""
    n = psi.size
    m = n // 2 if odd else n
    xs, qts = _follow_first(a, N, l, psi, ds, sliding, max_steps, m)
    return _gathered_integrals(a, N, l, xs, qts, n, sliding, rear_ramp)


@njit(cache=True)
def followed_integrals(a, N, l, psi, ds, max_steps, rear_ramp):
    """`periodic_integrals` with sliding (not odd) and the tips it followed: (moment, force,
    xs, qts), xs, qts as `follow_tips` gives them (for `tip_gradients` at the same history).
    One kernel, not follow_tips and a second pass: each compiled kernel a command calls costs
    ~0.2 s to load from numba's cache."""
    xs, qts = _follow_first(a, N, l, psi, ds, True, max_steps, psi.size)
    moment, force = _gathered_integrals(a, N, l, xs, qts, psi.size, True, rear_ramp)
    return moment, force, xs, qts


@njit(cache=True)
def _gathered_integrals(a, N, l, xs, qts, n, sliding, rear_ramp):
    """The integrals at each of the n mesh times of the tips xs, qts of the first m = xs.shape[1]
    entry times (m = n/2: the rest are the mirror image, `periodic_integrals`' odd)."""
    m = xs.shape[1]
    ages = xs.shape[0]
    moment, force = np.empty(n), np.empty(n)
    x, g = np.empty(ages), np.empty(ages)
    for i in range(m):
        k = (i - (ages - 1)) % n  # the oldest tip's entry; each younger one entered a step later
        for r in range(ages):
            j = ages - 1 - r
            if k < m:
                x[r], g[r] = xs[j, k], qts[j, k]
            else:
                x[r], g[r] = xs[j, k - m], -qts[j, k - m]
            k = k + 1 if k + 1 < n else 0
        moment[i], force[i] = instant_integrals(a, N, l, x, g, sliding, rear_ramp)
    for i in range(m, n):
        moment[i], force[i] = -moment[i - m], -force[i - m]
    return moment, force
