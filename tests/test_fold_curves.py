"""Fold-of-cycles curves against the sections' folds and the simulator (paper-damped)."""

import numpy as np
import pytest

from shimmy_cli.config import continuation_settings, fold_curve_settings, hopf_settings
from shimmy_cli.executor import Executor
from shimmy_cli.model import fold_curves as fc
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.contact import periodic_contact, sliding_limit
from shimmy_cli.stages import continuation as cont_stage
from shimmy_cli.stages import fold_curves as fold_stage

SECTIONS = (0.15, 0.2, 0.25)


@pytest.fixture(scope="module")
def traced(damped):
    p = damped.model
    s = continuation_settings(damped, caster_lengths=SECTIONS)
    branches, orbits, folds = cont_stage.compute_continuation(p, None, s, hopf_settings(damped), Executor(jobs=2, progress=False))
    curves, notes = fold_stage.compute_fold_curves(p, branches, orbits, s, fold_curve_settings(damped))
    return branches, orbits, folds, curves, notes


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
    continuation's window (l_max = 0.3 m) to the switch to a smooth fold."""
    _, _, folds, curves, notes = traced
    assert curves["curve_id"].nunique() == 2 and not notes
    for row in folds.itertuples():
        errors = [
            abs(_fold_speed(c, row.l) / row.V - 1) for _, c in curves.groupby("curve_id") if c["l"].min() <= row.l <= c["l"].max()
        ]
        assert errors and min(errors) < 1e-3, (row.l, row.V, errors)
    for _, c in curves.groupby("curve_id"):
        kinds = c.sort_values("point")["kind"].to_numpy()
        assert {kinds[0], kinds[-1]} == {"window", "switch"}
        assert (c["kind"] == "fold").sum() >= 5
        assert np.isclose(c.loc[c["kind"] == "window", "l"], 0.3).all()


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
