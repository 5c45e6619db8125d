"""The contact model against closed forms: PDE (5), linear deformation, full sliding, symmetry."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from shimmy_cli.model import contact


def follow(p, l, V, psi_of_t, dt, t_end):
    """Tips advanced step by step under a prescribed yaw history; snapshots (t, x, q, sliding)."""
    tips = contact.TipState.straight_rolling(p, V * dt)
    out = []
    for n in range(1, int(round(t_end / dt)) + 1):
        x, q, sliding = tips.advance(p, l, psi_of_t(n * dt), V * dt)
        out.append((n * dt, x, q, sliding))
    return out


def follow_integrals(p, l, V, psi_of_t, dt, t_end):
    """(torque, force) at the end of each step of `follow`, from the trial deformation."""
    tips = contact.TipState.straight_rolling(p, V * dt)
    out = []
    for n in range(1, int(round(t_end / dt)) + 1):
        out.append(contact.patch_integrals(p, l, *tips.trial(l, psi_of_t(n * dt), V * dt)))
        tips.advance(p, l, psi_of_t(n * dt), V * dt)
    return out


def sticky(p):
    return replace(p, mu=1e6)  # limits so wide that nothing slides


def pde_residual(p, l, V, dt):
    """max |residual| of PDE (5) on the patch interior from three consecutive snapshots."""
    w = 40.0

    def psi(t):
        return 0.08 * np.sin(w * t) + 0.03 * np.sin(2.7 * w * t + 1.0)

    def dpsi(t):
        return 0.08 * w * np.cos(w * t) + 0.03 * 2.7 * w * np.cos(2.7 * w * t + 1.0)

    snaps = follow(p, l, V, psi, dt, 0.5)
    xs = np.linspace(-0.8 * p.a, 0.8 * p.a, 41)
    fields = []
    for _, x, q, _ in snaps[-3:]:
        inside = x >= -p.a
        fields.append(CubicSpline(x[inside], q[inside]))
    t = snaps[-2][0]
    dq_dt = (fields[2](xs) - fields[0](xs)) / (2 * dt)
    q, dq_dx = fields[1](xs), fields[1](xs, 1)
    rhs = V * np.sin(psi(t)) - (xs - l) * dpsi(t) - dq_dx * (q * dpsi(t) - V * np.cos(psi(t)))
    return np.max(np.abs(dq_dt - rhs)) / (V * 0.11)


def test_travelling_wave_satisfies_pde_5(damped):
    p = sticky(damped.model)
    res = [pde_residual(p, 0.15, 0.8, dt) for dt in (4e-4, 2e-4, 1e-4)]
    assert res[0] < 0.05 and res[-1] < res[0] / 3.0, res  # → 0 under refinement (second order)


def test_sticking_tip_keeps_its_ground_position(damped):
    """Re-anchoring a sticking tip anywhere on its path changes nothing (the seed's printed
    eqs. 6-7 fail this: their q0 sin Δ and +Vτ cos ψ terms)."""
    rng = np.random.default_rng(1)
    l = 0.15
    x0, q0, psi0 = rng.uniform(-0.05, 0.05, 20), rng.uniform(-2e-3, 2e-3, 20), rng.uniform(-0.3, 0.3, 20)
    s1, s2, psi1, psi2 = 0.01, 0.02, rng.uniform(-0.3, 0.3, 20), rng.uniform(-0.3, 0.3, 20)
    x1, q1 = contact.roll(l, x0, q0, psi0, s1, psi1)
    direct = contact.roll(l, x0, q0, psi0, s1 + s2, psi2)
    via = contact.roll(l, x1, q1, psi1, s2, psi2)
    np.testing.assert_allclose(direct, via, atol=1e-15)

    # ground position r = A + R(ψ)(x - l, q) stays put: A moves by s along X
    def ground(x, q, psi, s):
        return np.array([s + np.cos(psi) * (x - l) - np.sin(psi) * q, np.sin(psi) * (x - l) + np.cos(psi) * q])

    np.testing.assert_allclose(ground(x0, q0, psi0, 0.0), ground(*direct, psi2, s1 + s2), atol=1e-15)


def test_small_constant_yaw_gives_a_minus_x_times_psi(damped):
    p, l, V, psi = damped.model, 0.15, 1.0, 2e-4
    _, x, q, sliding = follow(p, l, V, lambda t: psi, 1e-4, 0.2)[-1]
    inside = (x >= -p.a) & ~sliding
    assert inside.sum() > 900
    np.testing.assert_allclose(q[inside], (p.a - x[inside]) * np.tan(psi), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(q[inside], (p.a - x[inside]) * psi, rtol=1e-7)


def test_small_yaw_history_gives_the_linearised_deformation(damped):
    p, l, V, r = damped.model, 0.12, 0.7, 1e-5

    def psi(t):
        return r * (np.sin(35 * t) + 0.5 * np.cos(61 * t))

    t, x, q, sliding = follow(p, l, V, psi, 2e-4, 0.4)[-1]
    inside = (x >= -p.a) & ~sliding
    expected = (l - x[inside]) * psi(t) + (p.a - l) * psi(t - (p.a - x[inside]) / V)
    assert np.max(np.abs(q[inside] - expected)) < 1e-4 * np.max(np.abs(expected))


def test_fully_sliding_patch_carries_mu_Fz(damped):
    """Rolling at a steady yaw of 0.3 rad: tan ψ > 2 N a, so every tip slides."""
    p, l, V, dt = damped.model, 0.15, 1.0, 2e-5
    _, x, q, sliding = follow(p, l, V, lambda t: 0.3, dt, 0.15)[-1]
    inside = (x > -p.a) & (x < p.a)
    assert sliding[inside].all()
    tips = contact.TipState.straight_rolling(p, V * dt)
    for _ in range(int(0.15 / dt)):
        tips.advance(p, l, 0.3, V * dt)
    torque, force = contact.patch_integrals(p, l, *tips.trial(l, 0.3))
    assert force == pytest.approx(p.mu * p.Fz, rel=1e-6)  # k ∫ N (a² - x²) dx = μ F_z
    assert torque == pytest.approx(-l * p.mu * p.Fz, rel=1e-5)  # acting at the patch centre x = 0


def test_mirror_symmetry(damped):
    p, l, V = damped.model, 0.15, 0.7

    def psi(t):
        return 0.05 * np.sin(40 * t) + 0.01

    plus = follow(p, l, V, psi, 5e-4, 0.3)
    minus = follow(p, l, V, lambda t: -psi(t), 5e-4, 0.3)
    for (_, x1, q1, s1), (_, x2, q2, s2) in zip(plus[-5:], minus[-5:], strict=True):
        np.testing.assert_allclose(x1, x2, atol=1e-15)
        np.testing.assert_allclose(q1, -q2, atol=1e-15)
        assert (s1 == s2).all() and s1.any()  # some tips slide: the clamp is symmetric too


def test_tips_enter_at_the_leading_edge_undeformed(damped):
    p = damped.model
    _, x, q, sliding = follow(p, 0.15, 0.7, lambda t: 0.05 * np.sin(40 * t), 5e-4, 0.2)[-1]
    assert x[-1] == p.a and q[-1] == 0.0 and not sliding[-1]
    assert np.all(np.diff(x) > 0)  # ordered oldest (rear) first


@pytest.mark.parametrize("periods_per_delay", [0.3, 2.5])  # 2a/V < T and 2a/V > T
def test_periodic_caller_matches_the_step_by_step_caller(damped, periods_per_delay):
    """One period of a periodic history: the collocation's wrap-around equals following the
    tips through a long enough stretch of the same history."""
    p, l, V, n = damped.model, 0.15, 0.7, 200
    T = 2 * p.a / V / periods_per_delay
    w = 2 * np.pi / T

    def psi(t):
        return 0.03 * np.sin(w * t) + 0.01 * np.cos(2 * w * t)

    field = contact.periodic_contact(p, V, l, psi(np.arange(n) * T / n), T)
    periods = int(np.ceil(periods_per_delay)) + 2  # long enough for the start-up tips to leave
    snaps = follow(p, l, V, psi, T / n, periods * T)
    torque, force = field.integrals(p, l)
    torques = follow_integrals(p, l, V, psi, T / n, periods * T)
    for i in (0, 57, 133):
        _, x, q, sliding = snaps[(periods - 1) * n + i - 1]
        fx = field.x[:, i]
        inside = fx >= -p.a
        np.testing.assert_allclose(fx[inside], x[x >= -p.a], atol=1e-14)
        np.testing.assert_allclose(field.q[inside, i], q[x >= -p.a], atol=1e-14)
        assert field.sliding[:, i].any() == sliding.any()
        tips_torque, tips_force = torques[(periods - 1) * n + i - 1]
        assert torque[i] == pytest.approx(tips_torque, rel=1e-12)
        assert force[i] == pytest.approx(tips_force, rel=1e-12)
    assert field.sliding.any()


@pytest.mark.parametrize("caster_length, speed, amplitude", [(0.3, 0.13, 0.004), (0.15, 0.58, 0.02)])
def test_contact_jacobian_equals_central_differences(undamped, caster_length, speed, amplitude):
    """∂M/∂ψ and ∂M/∂ds of the forward-mode pass (derivatives folded onto the mesh) against
    central differences of the torque, with sliding: in the low-speed lobes (a tip lives ~8
    periods) and on the main branch (a tip lives about one period)."""
    from shimmy_cli.model.contact_jacobian import torque_delay_jacobian, torque_jacobian

    p, n = undamped.model, 48
    th = np.arange(n) / n
    psi = amplitude * (np.sin(2 * np.pi * th) + 0.3 * np.sin(6 * np.pi * th + 1.0))
    period = 2 * np.pi / 60.0 if caster_length == 0.3 else 2 * np.pi / 42.0

    def torque(psi, period):
        return contact.periodic_contact(p, speed, caster_length, psi, period).integrals(p, caster_length)[0]

    field = contact.periodic_contact(p, speed, caster_length, psi, period)
    assert field.sliding.any()
    assert (field.x.shape[0] > 4 * n) == (caster_length == 0.3)
    M, dM_dpsi, dM_dds = torque_jacobian(p, speed, caster_length, psi, period)
    h = 1e-7 * amplitude
    fd = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        fd[:, j] = (torque(psi + e, period) - torque(psi - e, period)) / (2 * h)
    assert np.max(np.abs(dM_dpsi - fd)) < 1e-6 * np.max(np.abs(fd))
    hT = 1e-7 * period
    fd_ds = (torque(psi, period + hT) - torque(psi, period - hT)) / (2 * hT) * n / speed
    assert np.max(np.abs(dM_dds - fd_ds)) < 1e-6 * np.max(np.abs(fd_ds))
    assert np.array_equal(M, torque(psi, period))
    # the derivative by delay (the monodromy's), wrapped around the period, is the same matrix
    _, by_delay, _ = torque_delay_jacobian(p, speed, caster_length, psi, period)
    wrapped = np.zeros((n, n))
    rows = np.arange(n)
    for d in range(by_delay.shape[1]):
        np.add.at(wrapped, (rows, (rows - d) % n), by_delay[:, d])
    assert np.max(np.abs(wrapped - dM_dpsi)) < 1e-12 * np.max(np.abs(fd))


@pytest.mark.parametrize("caster_length, speed, amplitude", [(0.3, 0.13, 0.004), (0.15, 0.58, 0.02)])
def test_sparse_contact_jacobian_equals_the_dense_fd_one(undamped, caster_length, speed, amplitude):
    """The orbit problem's contact block from the sparse forward-mode pass (each tip's
    derivatives kept only at the yaw angles of its entry and slides) against `--jacobian
    dense-fd` (the torque differenced column by column): ∂M/∂ψ to 1e-6 relative, ∂M/∂T and ∂M/∂V
    to 1e-5 (one forward difference each: its truncation error is ~2e-6 in the lobe), in a
    low-speed lobe (tips live ~8 periods, most of it stuck) and on the main branch. (The test
    above checks all three against central differences to 1e-6.)"""
    from shimmy_cli.model.orbit import OrbitProblem
    from shimmy_cli.numerics.collocation import PeriodicMesh

    p, mesh = undamped.model, PeriodicMesh(16, 3)
    th = mesh.points
    psi = amplitude * (np.sin(2 * np.pi * th) + 0.3 * np.sin(6 * np.pi * th + 1.0))
    period = 2 * np.pi / 60.0 if caster_length == 0.3 else 2 * np.pi / 42.0
    sparse = OrbitProblem(p, caster_length, mesh).contact_block(psi, period, speed)
    dense = OrbitProblem(p, caster_length, mesh, jacobian_method="dense-fd").contact_block(psi, period, speed)
    for a, d, tol in zip(sparse, dense, (1e-6, 1e-5, 1e-5), strict=True):
        assert np.max(np.abs(a - d)) < tol * np.max(np.abs(d))


@pytest.mark.parametrize("amplitude", [1e-4, 0.02])
def test_half_period_mirror_gives_the_full_periodic_integrals(damped, amplitude):
    """A yaw history odd over half a period (with sliding at the larger amplitude): the torque
    and force from half the tips (odd=True) equal those from all of them."""
    p = damped.model
    n, period = 180, 0.2
    half = amplitude * (np.cos(2 * np.pi * np.arange(n // 2) / n) + 0.3 * np.sin(6 * np.pi * np.arange(n // 2) / n))
    psi = np.concatenate([half, -half])
    full = contact.periodic_integrals(p, 0.6, 0.15, psi, period)
    mirrored = contact.periodic_integrals(p, 0.6, 0.15, psi, period, odd=True)
    scale = [np.max(np.abs(v)) for v in full]
    assert all(np.max(np.abs(m - f)) <= 1e-13 * s for m, f, s in zip(mirrored, full, scale, strict=True))
    with pytest.raises(ValueError, match="odd"):
        contact.periodic_integrals(p, 0.6, 0.15, psi[:-1], period, odd=True)


def test_the_warm_up_compiles_every_kernel_the_stages_call():
    """`make setup` compiles the kernels once (`model.warmup`): each kernel called from Python
    has a compiled signature afterwards (a kernel added and not warmed would compile in every
    worker of the first run)."""
    from shimmy_cli.model import contact_kernels, tread_kernels
    from shimmy_cli.model.warmup import compile_kernels
    from shimmy_cli.numerics import characteristic_kernels

    compile_kernels()
    called = [
        (module, name)
        for module in (contact_kernels, characteristic_kernels, tread_kernels)
        for name in vars(module)
        if not name.startswith("_") and hasattr(getattr(module, name), "signatures")
    ]
    names = {name for _, name in called}
    assert {
        "periodic_integrals",
        "followed_integrals",
        "tip_gradients",
        "forward_derivatives",
        "rk4_run",
        "advance_tips",
    } <= names
    assert {"step_blocks", "char_value", "dominant_root"} <= names
    assert {"forces", "advance", "run", "torque", "periodic_pass", "linearise"} <= names
    assert [name for module, name in called if not getattr(module, name).signatures] == []


def test_read_only_histories_use_the_warmed_kernels(damped):
    """Parquet columns are read-only arrays, for which numba would compile a second version of
    each kernel (in every worker of a fresh machine): the wrappers hand the kernels writable
    copies, so no new version is compiled after the warm-up."""
    from shimmy_cli.model import contact_jacobian, tread_kernels
    from shimmy_cli.model import contact_kernels as kernels
    from shimmy_cli.model import simulate as sim
    from shimmy_cli.model.stretched_string import StringTreadParameters
    from shimmy_cli.model.warmup import compile_kernels

    compile_kernels()

    def signatures():
        return {
            (module.__name__, name): len(f.signatures)
            for module in (kernels, tread_kernels)
            for name, f in vars(module).items()
            if hasattr(f, "signatures")
        }

    compiled = signatures()
    p, V, l, T = damped.model, 0.7, 0.15, 0.14
    half = 0.05 * np.cos(2 * np.pi * np.arange(20) / 40)
    psi = np.concatenate([half, -half])
    psi.flags.writeable = False
    contact.periodic_integrals(p, V, l, psi, T)
    contact.periodic_integrals(p, V, l, psi, T, sliding=False)
    contact.periodic_integrals(p, V, l, psi, T, odd=True)
    contact.periodic_contact(p, V, l, psi, T).integrals(p, l)
    contact_jacobian.torque_jacobian(p, V, l, psi, T)
    contact_jacobian.torque_delay_jacobian(p, V, l, psi, T)
    sim.state_on_orbit(p, V, l, psi, psi, T)
    tread = StringTreadParameters(**p.as_dict(), sigma=0.02, k_tread=5e5)
    tread.periodic_torque_derivatives(V, l, psi, T)
    tread.state_on_orbit(V, l, psi, psi, T)
    assert signatures() == compiled


@pytest.mark.parametrize("amplitude", [2e-3, 0.02])
def test_the_periodic_torque_converges_at_second_order_on_a_smooth_history(damped, amplitude):
    """For a prescribed ψ = r sin(2πt/T) the contact torque on N mesh points converges like
    N^-2 against a mesh 8x finer (tips exact at mesh instants, the clamped line between them
    integrated exactly: the trapezoid's order), with a thin rear sliding zone and with one over
    much of the patch, on a caster that is not the paper's (a = 0.07 m, l = 0.15 m). (Closer to
    l = a, at l = 0.08 m, the small amplitude's order is irregular, 1.2-1.8 between meshes:
    benchmarks/bench_multiplier_order.py.)"""
    p = replace(damped.model, a=0.07)
    V, l, T = 0.3, 0.15, 0.2

    def torque(n):
        t = np.arange(n) / n
        return contact.periodic_integrals(p, V, l, amplitude * np.sin(2 * np.pi * t), T)[0]

    meshes = np.array([40, 80, 160, 320])
    ref = torque(8 * meshes[-1])
    errors = [np.max(np.abs(torque(n) - ref[:: 8 * meshes[-1] // n])) for n in meshes]
    order = -np.polyfit(np.log(meshes), np.log(errors), 1)[0]
    assert 1.7 < order < 2.5


def _kind_step_by_step(p, l, V, psi, T, n, periods):
    """`contact.contact_kind`'s nominal answer from the tips followed step by step
    (`TipState.advance`, not the periodic pass) over the last of `periods` periods: whether any
    tip in the patch slides, and whether one that slid a step earlier sticks now."""
    tips = contact.TipState.straight_rolling(p, V * T / n)
    before = np.zeros(tips.x0.size, dtype=bool)
    slid = restuck = False
    for k in range(1, periods * n + 1):
        count = tips.x0.size
        x, _, sliding = tips.advance(p, l, psi(k * T / n), V * T / n)
        sliding &= x > -p.a
        if k > (periods - 1) * n:
            dropped = count + 1 - x.size  # tips left at the rear; one entered at the front
            was, now = before[dropped:], sliding[: x.size - 1]
            restuck |= bool((was & ~now & (x[: x.size - 1] > -p.a)).any())
            slid |= bool(sliding.any())
        before = sliding
    return "resticking" if restuck else ("sliding" if slid else "sticking")


def test_contact_kind_agrees_with_the_tips_followed_step_by_step(damped):
    """How the patch slides over a period (`contact_kind`, from the periodic pass's tips) against
    the simulator's own tips followed through the same history, on two contact half-lengths and
    amplitudes that between them give every kind but grazing."""
    l, V, n, T = 0.15, 0.7, 120, 0.14
    w = 2 * np.pi / T
    seen = set()
    for a, amplitude in [(0.05, 1e-4), (0.05, 0.002), (0.05, 0.01), (0.05, 0.03), (0.07, 0.002), (0.07, 0.02)]:
        p = replace(damped.model, a=a)

        def psi(t, r=amplitude):
            return r * (np.sin(w * t) + 0.3 * np.cos(2 * w * t))

        expected = _kind_step_by_step(p, l, V, psi, T, n, periods=3)
        assert contact.contact_kind(p, V, l, psi(np.arange(n) * T / n), T) == expected, (a, amplitude)
        seen.add(expected)
    assert seen == {"sticking", "sliding", "resticking"}


def test_contact_kind_sticking_grazing_and_the_kinds_met(damped):
    """Without sliding limits worth the name every tip sticks; along the amplitude the kind
    changes from sliding (the thin rear zone) to resticking, and where it changes, the kind is
    grazing (the answer moves with the limits scaled by 1 ± GRAZE)."""
    p, l, V, n, T = damped.model, 0.15, 0.7, 120, 0.14
    t = np.arange(n) * T / n

    def kind(model, r):
        return contact.contact_kind(model, V, l, r * np.sin(2 * np.pi * t / T), T)

    assert kind(sticky(p), 0.03) == "sticking"
    lo, hi = 2e-3, 0.03
    assert (kind(p, lo), kind(p, hi)) == ("sliding", "resticking")
    for _ in range(40):  # bisection on the nominal kind (limits unscaled)
        mid = np.sqrt(lo * hi)
        scaled = contact._sliding_kind(p, l, contact.as_kernel_array(mid * np.sin(2 * np.pi * t / T)), V * T / n, 1.0)
        lo, hi = (mid, hi) if scaled == "sliding" else (lo, mid)
    assert kind(p, hi) == "grazing"
    assert kind(p, 0.8 * hi) == "sliding" and kind(p, 1.25 * hi) == "resticking"
