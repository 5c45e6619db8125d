"""Compiled inner loops of the tread's contact (numba): the active set of sticking and sliding
tips at one instant (`forces`), and the simulator's Runge-Kutta run over many steps (`run`),
the arithmetic documented in `tread_contact` and `tread_simulate`. Why compiled: a step solves
the contact five times, each a few small matrix-vector products and active-set rounds, where
numpy's per-call overhead is most of the cost. Lengths in m, forces per length in N/m.
"""

from __future__ import annotations

import numpy as np
from numba import njit

MAX_ACTIVE_SET_ROUNDS = 60


@njit(cache=True)
def _solve_with(y, slip, sign, limit, influence, inverse, kt):
    """f with the sliding tips on their limits and the others sticking, by the full inverse's
    Schur complement on the sliding tips."""
    n = y.size
    f = np.zeros(n)
    r = kt * y
    q = np.flatnonzero(slip)
    for c in q:  # the carcass under the sliding forces, column by column (few of them)
        f[c] = sign[c] * limit[c]
        for j in range(n):
            r[j] -= kt * influence[j, c] * f[c]
    for j in q:
        r[j] = 0.0
    u = inverse @ r
    if q.size == 0:
        return u
    sub = np.empty((q.size, q.size))
    for a in range(q.size):
        for b in range(q.size):
            sub[a, b] = inverse[q[a], q[b]]
    z = np.linalg.solve(sub, u[q])
    correction = inverse[:, q] @ z
    for j in range(n):
        if not slip[j]:
            f[j] = u[j] - correction[j]
    return f


@njit(cache=True)
def _rear_deficit(f, gap, spacing, rear_slope, sliding):
    """The force [N] a sliding zone narrower than the last interval takes off the rear edge: the
    line from the last tip to the value extrapolated at the edge, against the limit falling to
    zero there with slope μ p' (rear_slope), integrated exactly where the last tip sticks;
    signed as the force."""
    end = f[-1] + gap / spacing * (f[-1] - f[-2])
    if not sliding or end == 0.0 or (f[-1] != 0.0 and np.sign(end) != np.sign(f[-1])):
        return 0.0
    over_start = abs(f[-1]) - rear_slope * gap
    if over_start >= 0.0:
        return 0.0
    over_end = abs(end)
    return np.sign(end) * over_end**2 * gap / (2.0 * (over_end - over_start))


@njit(cache=True)
def forces(y, slip, sign, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding):
    """(f, rear deficit) for tip deflections y; slip and sign (the sliding set, in and out)
    are updated in place."""
    if not sliding:
        return _solve_with(y, slip, sign, limit, influence, inverse, kt), 0.0
    n = y.size
    rear = 0.0
    f = _solve_with(y, slip, sign, limit, influence, inverse, kt)
    b = np.zeros(n)  # K ri on the current set: f moves along it as the rear deficit changes
    have_b = False
    for _ in range(MAX_ACTIVE_SET_ROUNDS):
        yr = y - rear * rear_influence
        # the force each tip would have if it stuck: its own where it sticks
        trial = f.copy()
        for j in np.flatnonzero(slip):
            trial[j] = kt * (yr[j] - np.dot(influence[j], f))
        new_rear = _rear_deficit(f, gap, spacing, rear_slope, sliding)
        settled = abs(new_rear - rear) <= 1e-10 * abs(rear) + 1e-300
        changed = False
        for j in range(n):
            over = abs(trial[j]) > limit[j]
            s = np.sign(trial[j])
            if over != slip[j] or (over and s != sign[j]):
                changed = True
            slip[j] = over
            if over:
                sign[j] = s
        if settled and not changed:
            return f, rear
        if changed:  # a new set: solve again
            f = _solve_with(y - new_rear * rear_influence, slip, sign, limit, influence, inverse, kt)
            have_b = False
        else:  # the same set: f is linear in the deficit (the same f as a solve, without one)
            if not have_b:
                b = _solve_with(rear_influence, slip, sign, np.zeros(n), influence, inverse, kt)
                have_b = True
            f = f - (new_rear - rear) * b
        rear = new_rear
    return f, rear


@njit(cache=True)
def torque(f, rear, weight_arm, rear_arm):
    """M = ∫ (x - l) f dx less the rear deficit's moment [N m]."""
    return np.dot(weight_arm, f) - rear * rear_arm


@njit(cache=True)
def _step_end(G, slip, sign, psi, patch, lead_row, lead_rear, lead_arm):
    """The contact at a step's end (tips half a spacing behind their stations, yaw ψ): the
    sliding tips re-anchored on their limits in G, slip and sign updated. Returns (f, rear
    deficit, the entering tip's ground position)."""
    arm, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding = patch
    shifted = arm - spacing / 2
    y = G - shifted * psi
    f, rear = forces(y, slip, sign, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding)
    v = influence @ f + rear * rear_influence
    for j in range(G.size):
        if slip[j]:
            G[j] = v[j] + f[j] / kt + shifted[j] * psi
    return f, rear, np.dot(lead_row, f) + rear * lead_rear + lead_arm * psi


@njit(cache=True)
def _shift_in(G, slip, sign, entering):
    """Every tip one spacing back, a new (sticking) tip at the leading edge."""
    for j in range(G.size - 1, 0, -1):
        G[j] = G[j - 1]
        slip[j] = slip[j - 1]
        sign[j] = sign[j - 1]
    G[0] = entering
    slip[0] = False
    sign[0] = 0.0


@njit(cache=True)
def advance(G, slip, sign, psi, patch, lead_row, lead_rear, lead_arm):
    """End of a step (`tread_simulate._Stepper.advance`); G, slip, sign updated in place.
    Returns the sliding fraction."""
    _, _, entering = _step_end(G, slip, sign, psi, patch, lead_row, lead_rear, lead_arm)
    fraction = np.sum(slip) / G.size
    _shift_in(G, slip, sign, entering)
    return fraction


@njit(cache=True)
def periodic_pass(G, slip, sign, psi, psi_end, patch, weight_arm, rear_arm, lead_row, lead_rear, lead_arm, rec):
    """One period of the contact under the prescribed mesh history ψ (`tread_periodic`): at
    mesh instant i the torque with the tips at their stations and yaw psi[i], then the step's
    end at yaw psi_end[i]; G, slip, sign updated in place. Returns M (N). rec: the arrays the
    linearisation needs, filled per instant i: (forces at the torque, its sliding set, its rear
    deficit, the same three at the step's end)."""
    arm, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding = patch
    f_t, slip_t, rear_t, f_a, slip_a, rear_a = rec
    N = psi.size
    M = np.empty(N)
    for i in range(N):
        f, rear = forces(
            G - arm * psi[i], slip, sign, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding
        )
        M[i] = torque(f, rear, weight_arm, rear_arm)
        f_t[i], slip_t[i], rear_t[i] = f, slip, rear
        f, rear, entering = _step_end(G, slip, sign, psi_end[i], patch, lead_row, lead_rear, lead_arm)
        f_a[i], slip_a[i], rear_a[i] = f, slip, rear
        _shift_in(G, slip, sign, entering)
    return M


@njit(cache=True)
def run(G, slip, sign, psi, Om, dt, n_steps, record_every, J, b, patch, weight_arm, rear_arm, lead_row, lead_rear, lead_arm):
    """The simulator's Runge-Kutta loop (`tread_simulate.simulate`): n_steps steps; G, slip,
    sign updated in place. Returns (ψ, Ω, records (ψ, Ω, sliding fraction) every record_every)."""
    arm, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding = patch
    rec = np.empty((n_steps // record_every + 1, 3))
    rec[0, 0], rec[0, 1], rec[0, 2] = psi, Om, 0.0
    k_psi = np.empty(4)
    k_om = np.empty(4)
    for i in range(1, n_steps + 1):
        for stage in range(4):
            h = 0.0 if stage == 0 else (dt if stage == 3 else dt / 2)
            ps = psi + h * k_psi[stage - 1] if stage else psi
            om = Om + h * k_om[stage - 1] if stage else Om
            f, rear = forces(
                G - arm * ps, slip, sign, limit, influence, inverse, rear_influence, gap, spacing, rear_slope, kt, sliding
            )
            k_psi[stage] = om
            k_om[stage] = (torque(f, rear, weight_arm, rear_arm) - b * om) / J
        psi += dt / 6 * (k_psi[0] + 2 * k_psi[1] + 2 * k_psi[2] + k_psi[3])
        Om += dt / 6 * (k_om[0] + 2 * k_om[1] + 2 * k_om[2] + k_om[3])
        frac = advance(G, slip, sign, psi, patch, lead_row, lead_rear, lead_arm)
        if i % record_every == 0:
            r = i // record_every
            rec[r, 0], rec[r, 1], rec[r, 2] = psi, Om, frac
    return psi, Om, rec


_SERIES_BELOW = 1e-4  # |z| below which g1, g2 and their derivatives use Taylor series


@njit(cache=True)
def _patch_moments(z):
    """g1, g2, g1', g2' of one complex z (`brush_linear.patch_moments`)."""
    if abs(z) < _SERIES_BELOW:
        return (
            1 - z / 2 + z**2 / 6 - z**3 / 24,
            0.5 - z / 3 + z**2 / 8 - z**3 / 30,
            -0.5 + z / 3 - z**2 / 8,
            -1 / 3 + z / 4 - z**2 / 10,
        )
    e = np.exp(-z)
    num2 = 1.0 - e * (1.0 + z)
    return (1.0 - e) / z, num2 / z**2, (z * e - (1.0 - e)) / z**2, (z**2 * e - 2.0 * num2) / z**3


@njit(cache=True)
def _moment(c, arm, L):
    """∫_0^L (arm - s) e^{-cs} ds and its derivative in c (`tread_linear._moment`)."""
    g1, g2, dg1, dg2 = _patch_moments(c * L)
    return arm * L * g1 - L**2 * g2, L * (arm * L * dg1 - L**2 * dg2)


@njit(cache=True)
def _solve3(M, r):
    """x of M x = r for a 3 x 3 complex system by Gaussian elimination with partial pivoting
    (M and r overwritten); nan where it is singular or not finite."""
    for col in range(3):
        piv = col
        for row in range(col + 1, 3):
            if abs(M[row, col]) > abs(M[piv, col]):
                piv = row
        if not abs(M[piv, col]) > 0.0:  # also nan
            return np.nan + 0j, np.nan + 0j, np.nan + 0j
        if piv != col:
            for j in range(3):
                M[col, j], M[piv, j] = M[piv, j], M[col, j]
            r[col], r[piv] = r[piv], r[col]
        for row in range(col + 1, 3):
            f = M[row, col] / M[col, col]
            for j in range(col, 3):
                M[row, j] -= f * M[col, j]
            r[row] -= f * r[col]
    x2 = r[2] / M[2, 2]
    x1 = (r[1] - M[1, 2] * x2) / M[1, 1]
    x0 = (r[0] - M[0, 1] * x1 - M[0, 2] * x2) / M[0, 0]
    return x0, x1, x2


@njit(cache=True)
def _mode(ci, l, a, sigma, k, kt, second_moment, yaw, rear, resonance, out, M, r):
    """One mode's (A, B, U, v(0), v(L), ∫ (d - s) v ds) into out (6): the patch's three linear
    equations of `tread_linear._solve` (documented there), in the work arrays M (3 x 3), r (3)."""
    L, s = 2.0 * a, sigma
    kappa = kt / k
    rho = kappa / (1.0 + kappa)
    beta = np.sqrt(1.0 + kappa) / s
    EL = np.exp(-beta * L)
    d = a - l
    bc = beta + ci
    g1_res = _patch_moments((beta - ci) * L)[0]
    xiL = np.exp(-ci * L) * L * g1_res / (s**2 * bc)
    dxiL = -ci * xiL + EL / (s**2 * bc)
    M[0, 0] = -beta - 1.0 / s
    M[0, 1] = EL * (beta - 1.0 / s)
    M[0, 2] = kappa / (s**2 * bc)
    r[0] = -yaw * rho * (1.0 + d / s)
    M[1, 0] = EL * (1.0 / s - beta)
    M[1, 1] = beta + 1.0 / s
    M[1, 2] = kappa * (dxiL + xiL / s)
    r[1] = -yaw * rho * (1.0 + (L - d) / s) - rear / (k * s**2)
    M[2, 0] = -1.0
    M[2, 1] = -EL
    M[2, 2] = 1.0
    r[2] = yaw * d / (1.0 + kappa)
    A, B, U = _solve3(M, r)
    G_c = _moment(ci, d, L)[0]
    G_b = _moment(beta + 0j, d, L)[0]
    if abs(beta - ci) * L < resonance:
        divided = -_moment(0.5 * (beta + ci), d, L)[1]
    else:
        divided = (G_c - G_b) / (beta - ci)
    G_rear = _moment(beta + 0j, L - d, L)[0]
    out[0], out[1], out[2] = A, B, U
    out[3] = -yaw * rho * d + A + B * EL
    out[4] = yaw * rho * (L - d) + kappa * U * xiL + A * EL + B
    out[5] = -yaw * rho * second_moment + kappa * U * divided / (s**2 * bc) + A * G_b - B * G_rear


@njit(cache=True)
def tread_modes(c, l, a, sigma, k, kt, second_moment, yaw, rear, resonance):
    """(A, B, U, v(0), v(L), ∫ (d - s) v ds) per mode for arrays c [1/m], l [m] (`_mode`)."""
    out = np.empty((c.size, 6), dtype=np.complex128)
    M = np.empty((3, 3), dtype=np.complex128)
    r = np.empty(3, dtype=np.complex128)
    for i in range(c.size):
        _mode(c[i], l[i], a, sigma, k, kt, second_moment[i], yaw, rear, resonance, out[i], M, r)
    return out


@njit(cache=True)
def _torque(ci, l, a, sigma, k, kt, second_moment, resonance, buf, M, r):
    """M per unit ψ [N m] of the mode c (`tread_linear.torque`)."""
    _mode(ci, l, a, sigma, k, kt, second_moment, 1.0, 0.0, resonance, buf, M, r)
    return k * (buf[5] + sigma * (a - l + sigma) * buf[3] - sigma * (a + l + sigma) * buf[4])


@njit(cache=True)
def torque_one(c, l, a, sigma, k, kt, second_moment, resonance):
    """M per unit ψ [N m] of one mode c (`tread_linear.torque`)."""
    buf = np.empty(6, dtype=np.complex128)
    M = np.empty((3, 3), dtype=np.complex128)
    r = np.empty(3, dtype=np.complex128)
    return _torque(c, l, a, sigma, k, kt, second_moment, resonance, buf, M, r)


@njit(cache=True)
def _slope(c, l, a, sigma, k, kt, second_moment, resonance, buf, M, r):
    """dM/dc [N m²] of one mode by a fourth-order central difference (M is analytic in c),
    step 1e-3 (|c| + 1/(2a))."""
    h = 1e-3 * (abs(c) + 1.0 / (2.0 * a))
    out = 0.0 + 0.0j
    for shift, weight in ((-2.0, 1.0), (-1.0, -8.0), (1.0, 8.0), (2.0, -1.0)):
        out += weight * _torque(c + shift * h, l, a, sigma, k, kt, second_moment, resonance, buf, M, r)
    return out / (12.0 * h)


@njit(cache=True)
def torque_slopes(c, l, a, sigma, k, kt, second_moment, resonance):
    """dM/dc [N m²] per mode for arrays c [1/m], l [m] (`_slope`)."""
    out = np.empty(c.size, dtype=np.complex128)
    buf = np.empty(6, dtype=np.complex128)
    M = np.empty((3, 3), dtype=np.complex128)
    r = np.empty(3, dtype=np.complex128)
    for i in range(c.size):
        out[i] = _slope(c[i], l[i], a, sigma, k, kt, second_moment[i], resonance, buf, M, r)
    return out


@njit(cache=True)
def newton_roots(lam0, V, l, a, sigma, k, kt, second_moment, J, b, resonance, tol, max_iter):
    """Newton's method on D(λ) = J λ² + b λ - M(λ/V) from every start (`linear.polish_roots`),
    dM/dc by `_slope`; nan where it does not settle (step below tol · max(1, |λ|)) within
    max_iter steps."""
    out = np.full(lam0.size, np.nan + 0j)
    buf = np.empty(6, dtype=np.complex128)
    M = np.empty((3, 3), dtype=np.complex128)
    r = np.empty(3, dtype=np.complex128)
    for i in range(lam0.size):
        lam = lam0[i]
        for _ in range(max_iter):
            c = lam / V
            m = _torque(c, l, a, sigma, k, kt, second_moment, resonance, buf, M, r)
            slope = _slope(c, l, a, sigma, k, kt, second_moment, resonance, buf, M, r)
            step = -(J * lam**2 + b * lam - m) / (2.0 * J * lam + b - slope / V)
            lam = lam + step
            if not np.isfinite(lam):
                break
            if abs(step) < tol * max(1.0, abs(lam)):
                out[i] = lam
                break
    return out


@njit(cache=True)
def _rear_gradient(f, gap, spacing, rear_slope):
    """∂(rear deficit)/∂f [m] (`_rear_deficit` where it acts): nonzero at the last two tips."""
    grad = np.zeros(f.size)
    f1, f2 = f[-1], f[-2]
    end = f1 + gap / spacing * (f1 - f2)
    s = np.sign(end)
    E, S = abs(end), abs(f1) - rear_slope * gap
    denominator = 2.0 * (E - S) ** 2
    dE, dS = s * gap * E * (E - 2.0 * S) / denominator, s * gap * E**2 / denominator
    grad[-1] = dE * s * (1.0 + gap / spacing) + dS * np.sign(f1)
    grad[-2] = -dE * s * gap / spacing
    return grad


@njit(cache=True)
def _rows_K(Y, inverse, slip, kt):
    """Y K (k × n) for the rows Y of the sliding set's force operator δf = K δy (`_solve_with`
    linearised: the sliding tips' forces stay on their limits)."""
    q = np.flatnonzero(slip)
    Yc = Y.copy()
    for c in q:
        Yc[:, c] = 0.0
    if q.size:
        m = q.size
        sub_t = np.empty((m, m))
        Z = np.empty((Y.shape[0], m))
        for a in range(m):
            for b in range(m):
                sub_t[a, b] = inverse[q[b], q[a]]
            Z[:, a] = Yc @ np.ascontiguousarray(inverse[:, q[a]])
        W = np.linalg.solve(sub_t, np.ascontiguousarray(Z.T))
        for a in range(m):
            Yc[:, q[a]] = -W[a]
    out = kt * (Yc @ inverse)
    for c in q:
        out[:, c] = 0.0
    return out


@njit(cache=True)
def _force_rows(X, slip, f, rear, inverse, rear_influence, gap, spacing, rear_slope, kt):
    """(X L, r): rows X (k × n) of the contact's response δf = L δy with the sliding set frozen,
    and the rear deficit's δrear = r · δy: δf = K (δy - δrear ri) and δrear = F · δf give
    δrear = F K δy / (1 + F K ri)."""
    k, n = X.shape
    if rear == 0.0:
        return _rows_K(X, inverse, slip, kt), np.zeros(n)
    stacked = np.empty((k + 1, n))
    stacked[:k] = X
    stacked[k] = _rear_gradient(f, gap, spacing, rear_slope)
    rows = _rows_K(stacked, inverse, slip, kt)
    r = rows[k] / (1.0 + np.dot(rows[k], rear_influence))
    XL = rows[:k].copy()
    for a in range(k):
        XL[a] -= np.dot(rows[a], rear_influence) * r
    return XL, r


@njit(cache=True)
def linearise(records, arm, weight_arm, rear_arm, influence, inverse, rear_influence, lead, gap, spacing, rear_slope, kt):
    """The periodic contact's response over one period (`tread_periodic.linearise`): returns
    (δM (N + 1, D), δG_N (n, D)) for the columns (δG_0 = I, then δψ_j, j = -1..N); lead: the
    leading edge's (row, rear term, arm)."""
    f_t, slip_t, rear_t, f_a, slip_a, rear_a = records
    lead_row, lead_rear, lead_arm = lead
    N, n = f_t.shape
    D = n + N + 2
    state = np.zeros((n, D))
    for j in range(n):
        state[j, j] = 1.0
    dM = np.zeros((N + 1, D))
    shifted = arm - spacing / 2
    torque_rows = np.empty((N, n))
    X = np.empty((1, n))
    X[0] = weight_arm
    for i in range(N):
        t, r = _force_rows(X, slip_t[i], f_t[i], rear_t[i], inverse, rear_influence, gap, spacing, rear_slope, kt)
        torque_rows[i] = t[0] - rear_arm * r
    coef = np.array([-1.0 / 8.0, 6.0 / 8.0, 3.0 / 8.0])  # ψ_{s-1}, ψ_s, ψ_{s+1} at the step's end
    for s in range(N + 1):
        i = s % N
        dM[s] = torque_rows[i] @ state
        dM[s, n + s + 1] -= np.dot(torque_rows[i], arm)
        if s == N:
            break
        q = np.flatnonzero(slip_a[s])
        m = q.size
        X2 = np.empty((1 + m, n))
        X2[0] = lead_row
        for a in range(m):
            X2[1 + a] = influence[q[a]]
        rows, r = _force_rows(X2, slip_a[s], f_a[s], rear_a[s], inverse, rear_influence, gap, spacing, rear_slope, kt)
        rows[0] += lead_rear * r
        for a in range(m):
            rows[1 + a] += rear_influence[q[a]] * r
        y = state.copy()
        for c in range(3):
            y[:, n + s + c] -= shifted * coef[c]
        new = rows @ y
        for c in range(3):
            new[0, n + s + c] += lead_arm * coef[c]
            for a in range(m):
                new[1 + a, n + s + c] += shifted[q[a]] * coef[c]
        for a in range(m):
            state[q[a]] = new[1 + a]
        for j in range(n - 1, 0, -1):
            state[j] = state[j - 1]
        state[0] = new[0]
    return dM, state
