"""Fold-of-cycles curves against the sections' folds and the simulator (paper-damped)."""

import numpy as np
import pandas as pd
import pytest

from shimmy_cli.analysis import fold_curves as fold_stage
from shimmy_cli.config import hopf_settings
from shimmy_cli.model import hopf
from shimmy_cli.model import hopf_curves as hc
from shimmy_cli.model import kink_folds as fc
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.contact import periodic_contact, sliding_limit


@pytest.fixture(scope="module")
def traced(damped_fold_curves):
    """(branches, orbits, folds, curves, notes) at the sections 0.15, 0.2, 0.25 m."""
    return damped_fold_curves[1:]


def _fold_speed(curve, l):
    """V of the fold curve at l: a parabola through the three curve points nearest in l."""
    curve = curve.drop_duplicates("l")
    near = curve.iloc[np.argsort(np.abs(curve["l"].to_numpy() - l))[:3]]
    return float(np.polyval(np.polyfit(near["l"] - l, near["V"], 2), 0.0))


def test_the_kink_condition_in_closed_form_equals_the_contact_kernel(damped, traced):
    """h from the fresh tips' kinematics = the kernel's trial deformations (oracle: the contact
    model the collocation uses); its gradient = central differences, also at the tip of the maximum."""
    p = damped.model
    branches, orbits, *_ = traced
    row = next(branches[(branches["kind"] == "fold") & np.isclose(branches["l"], 0.2)].itertuples())
    o = orbits[(orbits["l"] == row.l) & (orbits["branch_id"] == row.branch_id) & (orbits["point"] == row.point)]
    u = np.concatenate([o["Omega"].to_numpy(), o["psi"].to_numpy(), [row.T]])
    N = len(o)
    x_split = fc.split_between_zones(p, u, row.V, row.l, N)
    field = periodic_contact(p, row.V, row.l, u[N : 2 * N], row.T)
    limit = sliding_limit(p, field.x)
    ahead = (field.x >= x_split) & (field.x < p.a) & (limit > 0)
    kernel = float(np.max(np.abs(field.q_trial[ahead]) / limit[ahead] - 1))
    h, grad, grad_l = fc.kink_margin(p, u, row.V, row.l, N, x_split, gradient=True)
    assert abs(h - kernel) < 1e-12 and abs(h) < 0.05  # the section fold sits at the kink
    # the cycle is odd-symmetric (ψ(t + T/2) = -ψ(t)): the maximum is attained twice, and h is
    # differentiable along directions that keep the symmetry: ψ_k up, ψ_{k + N/2} down, T, V, l
    x = np.append(u, row.V)
    for k in [int(i) for i in np.flatnonzero(grad)]:
        d = np.zeros_like(x)
        d[k] = 1.0
        if N <= k < 2 * N:
            d[N + (k - N + N // 2) % N] = -1.0
        eps = 1e-7 * max(float(np.max(np.abs(x[N : 2 * N + 1]))), 1e-3)
        hp = fc.kink_margin(p, (x + eps * d)[:-1], (x + eps * d)[-1], row.l, N, x_split)
        hm = fc.kink_margin(p, (x - eps * d)[:-1], (x - eps * d)[-1], row.l, N, x_split)
        assert abs((hp - hm) / (2 * eps) - grad @ d) <= 1e-5 * max(1.0, abs(grad @ d)), k
    dl = 1e-7
    fd_l = (fc.kink_margin(p, u, row.V, row.l + dl, N, x_split) - fc.kink_margin(p, u, row.V, row.l - dl, N, x_split)) / (2 * dl)
    assert abs(fd_l - grad_l) <= 1e-5 * max(1.0, abs(grad_l))


def test_fold_curves_pass_through_the_section_folds(traced):
    """Every section fold lies on a fold curve within 0.1 % in V; each curve runs from the
    continuation's window (l_max = 0.3 m) through a switch (the fold at a kink turns smooth, at
    one place) to where its fold cycle vanishes."""
    _, _, folds, curves, notes = traced
    assert curves["curve_id"].nunique() == 2 and not notes
    for row in folds.itertuples():
        errors = [
            abs(_fold_speed(c, row.l) / row.V - 1) for _, c in curves.groupby("curve_id") if c["l"].min() <= row.l <= c["l"].max()
        ]
        assert errors and min(errors) < 1e-3, (row.l, row.V, errors)
    ends = []
    for _, c in curves.groupby("curve_id"):
        c = c.sort_values("point")
        kinds = c["kind"].to_numpy()
        assert "window" in (kinds[0], kinds[-1]) and np.isclose(c.loc[c["kind"] == "window", "l"], 0.3).all()
        # where the fold at a kink turns smooth: one place, though the tracer may switch there
        # more than once (a smooth stretch meeting a corner where the kink condition holds again)
        switch_l = c.loc[c["kind"] == "switch", "l"]
        assert len(switch_l) >= 1 and np.ptp(switch_l) < 0.015
        assert (~c["smooth"]).sum() >= 5 and c["smooth"].sum() >= 1
        ends.append(kinds[-1] if kinds[0] == "window" else kinds[0])
    # both reach their vanishing fold cycle (next to a degenerate Hopf point)
    assert ends == ["small", "small"]


def test_fold_curves_end_at_degenerate_hopf_points_tangent_to_the_hopf_curve(damped, traced):
    """Where the fold cycle shrinks to nothing the fold curve meets a Hopf curve, at a point
    where δ changes sign (a degenerate Hopf point), and tangent to it (normal form: the fold
    lies at μ = O(δ²)): both curves of paper-damped."""
    p = damped.model
    hopf_curves = hc.trace_hopf_curves(p, hc.Window(0.3, 1.6, 0.05, 0.3))
    hs = hopf_settings(damped)
    ended = 0
    for _, c in traced[3].groupby("curve_id"):
        c = c.sort_values("point")
        if "small" not in (c["kind"].iloc[0], c["kind"].iloc[-1]):
            continue
        end = c.iloc[-1] if c["kind"].iloc[-1] == "small" else c.iloc[0]
        inner = c.iloc[-3] if c["kind"].iloc[-1] == "small" else c.iloc[2]
        # nearest Hopf curve point, in the scaled plane (V / 0.05, l / 0.01)
        best = None
        for h in hopf_curves:
            d = np.hypot((h.V - end.V) / 0.05, (h.l - end.l) / 0.01)
            i = int(np.nanargmin(d))
            if best is None or d[i] < best[0]:
                best = (float(d[i]), h, i)
        dist, h, i = best
        assert dist < 0.1  # within 5 mm/s and 1 mm
        deltas = [hopf.hopf_quantities(p, h.V[k], h.l[k], h.omega[k], hs.amplitude, hs.tips_per_patch)[1] for k in (i - 4, i + 4)]
        assert deltas[0] * deltas[1] < 0, deltas
        t_hopf = np.array([(h.V[i + 1] - h.V[i - 1]) / 0.05, (h.l[i + 1] - h.l[i - 1]) / 0.01])
        t_fold = np.array([(end.V - inner.V) / 0.05, (end.l - inner.l) / 0.01])
        cos = abs(t_hopf @ t_fold) / np.linalg.norm(t_hopf) / np.linalg.norm(t_fold)
        assert cos > np.cos(np.radians(15)), np.degrees(np.arccos(cos))
        ended += 1
    assert ended == 2


@pytest.mark.parametrize("l", [0.175, 0.1375])
def test_the_simulator_decays_just_below_the_fold_curve_and_keeps_shimmying_just_above(damped, traced, l):
    """At caster lengths between the sections: kicked hard (ψ0 = 0.03 rad), the wheel comes to
    rest 0.5 % below the fold curve's speed and settles on a cycle 0.5 % above it."""
    p = damped.model
    curves = traced[3]
    main = curves[curves["l"].between(l - 0.02, l + 0.02) & (curves["V"] > 0.5)]
    V_fold = _fold_speed(main, l)
    below = sim.simulate(p, V_fold * 0.995, l, t_end=40.0, psi0=0.03)
    above = sim.simulate(p, V_fold * 1.005, l, t_end=40.0, psi0=0.03)
    assert sim.classify(below.t, below.psi, 0.03) == "rest"
    assert sim.classify(above.t, above.psi, 0.03) == "cycle"
    assert sim.late_amplitude(above.t, above.psi) > 0.005


def test_a_smooth_fold_curve_that_runs_into_the_kink_is_carried_on_by_the_kink_condition(damped, traced, monkeypatch):
    """From the smooth fold of the 0.225 m section (upper domain), the fold curve upwards
    passes the corners by 0.24 m, where the fold runs into the kink, and the kink condition
    takes over: every point above 0.25 m is a fold at a kink, the curve ends on the window's
    edge, and it passes through the fold of the 0.25 m section (the fixture's, from the kink
    condition at that section) within 0.1 %. Without the switch the smooth corrector follows
    the same curve (within 0.1 % in V at the same l) but calls its folds there smooth."""
    from shimmy_cli.analysis import branches as cont_stage
    from shimmy_cli.config import continuation_settings, fold_curve_settings
    from shimmy_cli.executor import Executor

    p = damped.model
    s = continuation_settings(damped, caster_lengths=(0.225,), l_min=0.1, l_max=0.3)
    branches, orbits, _ = cont_stage.compute_continuation(p, None, s, hopf_settings(damped), Executor(jobs=2, progress=False))
    l0, V0, u0 = next(st for st in fold_stage._section_folds(branches, orbits) if st[1] < 0.5)
    task = fold_stage.FoldTask(p, s, fold_curve_settings(damped), l0, V0, u0)
    kind, pts = fold_stage.trace_way(task, 1.0)
    assert kind == "smooth" and pts[-1].kind == "window" and pts[-1].l == pytest.approx(0.3, abs=1e-12)
    above = [pt for pt in pts if pt.l > 0.25]
    assert above and not any(pt.smooth for pt in above)
    folds = traced[2]
    upper = folds[np.isclose(folds["l"], 0.25) & (folds["V"] < 0.5)].iloc[0]
    curve = pd.DataFrame({"l": [pt.l for pt in pts], "V": [pt.V for pt in pts]})
    assert abs(_fold_speed(curve, 0.25) / upper.V - 1) < 1e-3

    monkeypatch.setattr(fold_stage, "MAX_SWITCHES", 0)
    _, alone = fold_stage.trace_way(task, 1.0)
    assert any(pt.smooth for pt in alone if pt.l > 0.25)
    for pt in alone:
        if 0.23 < pt.l < 0.3:
            assert abs(_fold_speed(curve, pt.l) / pt.V - 1) < 1e-3


def test_a_fold_curve_no_section_crosses_is_started_from_its_degenerate_hopf_point(damped, traced, damped_window_hopf_curves):
    """With the section at 0.2 m alone (below the upper unstable domain, which begins at
    0.22 m), the upper domain's fold curve is found from its degenerate Hopf point: it passes
    through the fold of the 0.25 m section (computed by the fixture, not a start here) within
    0.1 % and ends next to that point."""
    from shimmy_cli.analysis import branches as cont_stage
    from shimmy_cli.config import continuation_settings, fold_curve_settings, hopf_settings
    from shimmy_cli.executor import Executor

    p = damped.model
    ex = Executor(jobs=2, progress=False)
    s = continuation_settings(damped, caster_lengths=(0.2,), l_min=0.1, l_max=0.3)
    hs = hopf_settings(damped)
    branches, orbits, _ = cont_stage.compute_continuation(p, None, s, hs, ex)
    hopf = damped_window_hopf_curves
    curves, _ = fold_stage.compute_fold_curves(
        p, branches, orbits, s, fold_curve_settings(damped), ex, hopf["hopf_curves"], hopf["codim2"], hs
    )
    folds = traced[2]
    upper = folds[np.isclose(folds["l"], 0.25) & (folds["V"] < 0.5)].iloc[0]
    errors = [
        abs(_fold_speed(c, 0.25) / upper.V - 1) for _, c in curves.groupby("curve_id") if c["l"].min() <= 0.25 <= c["l"].max()
    ]
    assert len(errors) == 2 and min(errors) < 1e-3, errors
    dh = hopf["codim2"][(hopf["codim2"]["kind"] == "degenerate_hopf") & (hopf["codim2"]["V"] < 0.5)].iloc[0]
    ends = curves[curves["kind"] == "small"]
    assert np.min(np.hypot((ends["V"] - dh.V) / 0.05, (ends["l"] - dh.l) / 0.01)) < 0.5


def test_the_parallel_batch_counts_a_zigzag_once_and_a_curve_traced_twice_is_one():
    """The batch section: most folds apart (two folds 1e-5 m/s apart on one zigzagging branch
    are one), then fewest folds; two tracings of one curve within 2e-3 in V are the same curve,
    a curve 1 % beside it is not."""
    starts = [(0.2, 0.5, None), (0.2375, 0.4185, None), (0.2375, 0.41851, None), (0.2375, 0.72, None)]
    starts += [(0.25, 0.42, None), (0.25, 0.73, None)]
    assert fold_stage._batch_section(starts) == 0.25
    l = np.linspace(0.1, 0.3, 41)
    a = np.column_stack([l, 0.5 + l])
    assert fold_stage._same_curve(a, np.column_stack([l[::3], (0.5 + l[::3]) * (1 + 1e-3)]))
    assert not fold_stage._same_curve(a, np.column_stack([l, (0.5 + l) * 1.01]))
