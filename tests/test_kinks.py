"""The low-speed lobes of paper-undamped, where the branches have corners (issue: branches that
pass their non-smooth points). Sections l = 0.065 and 0.08 m over 0.12-1.2 m/s."""

import numpy as np
import pandas as pd
import pytest

from shimmy_cli.analysis import branches as cstage
from shimmy_cli.analysis import labels as lstage
from shimmy_cli.config import continuation_settings, floquet_settings, hopf_settings, label_settings
from shimmy_cli.executor import Executor
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.orbit import OrbitProblem
from shimmy_cli.numerics.collocation import PeriodicMesh
from shimmy_cli.stages import floquet as fstage

SECTIONS = (0.065, 0.08)


@pytest.fixture(scope="module")
def lobes(undamped):
    s = continuation_settings(undamped, caster_lengths=SECTIONS, v_min=0.12, v_max=1.2)
    branches, orbits, _ = cstage.compute_continuation(
        undamped.model, None, s, hopf_settings(undamped), Executor(jobs=2, progress=False)
    )
    return s, branches, orbits


def test_every_branch_runs_hopf_to_hopf_or_to_the_window(lobes):
    s, branches, _ = lobes
    assert not (branches["kind"] == "end").any()
    for (l, bid), b in branches.groupby(["l", "branch_id"]):
        assert b["kind"].iloc[0] == "hopf"
        last = b.iloc[-1]
        assert last["kind"] in ("hopf", "window"), (l, bid, last["kind"])
        if last["kind"] == "window":
            assert not s.v_min <= last["V"] <= s.v_max
    # the corners are passed, not stitched: no two branches end at the same orbit
    ends = branches.groupby(["l", "branch_id"]).tail(1)
    for l, e in ends.groupby("l"):
        pts = e[["V", "psi_max"]].to_numpy()
        d = np.abs(pts[:, None, :] - pts[None, :, :]) / np.array([0.01, 0.001])
        np.fill_diagonal(d[..., 0], np.inf)
        assert not np.any((d[..., 0] < 1) & (d[..., 1] < 1)), l


def test_the_corners_are_recorded(lobes):
    _, branches, _ = lobes
    kinks = branches[branches["kind"] == "kink"]
    assert len(kinks) >= 3 and not kinks["smooth"].any()
    for l in SECTIONS:  # both sections have the corner near psi_max = 0.0205 rad
        at = kinks[kinks["l"] == l]
        assert ((at["psi_max"] > 0.019) & (at["psi_max"] < 0.022)).any(), l
    assert pd.api.types.is_bool_dtype(branches["smooth"])


@pytest.fixture(scope="module")
def judged(undamped, lobes):
    s, branches, orbits = lobes
    ex = Executor(jobs=2, progress=False)
    table = fstage.compute_floquet(undamped.model, branches, orbits, s.intervals, s.degree, ex, floquet_settings(undamped))
    labels, _, checks = lstage.compute_labels(
        undamped.model, SECTIONS, branches, orbits, table, label_settings(undamped, sample=0), (s.v_min, s.v_max), ex
    )
    return table, labels, checks


def test_topology_labels_agree_with_the_simulator_on_both_sides_of_every_kink(lobes, judged):
    _, branches, _ = lobes
    _, labels, checks = judged
    data = branches.merge(labels, on=["l", "branch_id", "point"]).sort_values(["l", "branch_id", "point"])
    for (l, bid), b in data.groupby(["l", "branch_id"]):
        kinds = b["kind"].to_numpy()
        for k in np.flatnonzero(kinds == "kink"):
            sides = [j for j in (k - 1, k + 1) if 0 < j < len(b) - 1 and kinds[j] not in ("fold", "kink")]
            assert any(pd.notna(b["stable_simulation"].iloc[j]) for j in sides), (l, bid, k)
    decided = data[data["stable_simulation"].notna()]
    assert len(decided) >= 10
    agree = decided["stable_topology"] == decided["stable_simulation"].astype(bool)
    assert agree.all(), decided.loc[~agree, ["l", "branch_id", "point", "V", "kind"]]
    assert len(checks) >= 3 and checks["consistent"].all()  # every Hopf-to-Hopf branch consistent


def test_multipliers_refined_where_their_error_could_change_the_verdict(undamped, lobes, judged):
    s, branches, orbits = lobes
    table, _, _ = judged
    fs = floquet_settings(undamped)
    stake = (np.abs(table["mu_max"] - 1) < fstage.AT_STAKE * table["trivial_error"]) & (table["trivial_error"] > fs.trivial_tol)
    refined = table["intervals"] == 2 * s.intervals
    # the phase average leaves few points for the refinement; the rest of those at stake kept
    # their mesh because the finer one did not improve the trivial error
    assert refined.sum() >= 5 and (table["phases"] > fs.phases).sum() >= 50
    assert stake.sum() <= 0.02 * len(table) and (stake & ~refined).sum() <= 0.5 * stake.sum()


def test_a_refined_orbit_matches_the_simulated_cycle_within_one_percent(undamped, lobes, judged):
    s, branches, orbits = lobes
    table, labels, _ = judged
    p = undamped.model
    data = branches.merge(table.drop(columns="stable"), on=["l", "branch_id", "point"])
    data = data.merge(labels[["l", "branch_id", "point", "stable"]], on=["l", "branch_id", "point"])
    # a clearly stable cycle at low speed, refined to twice the intervals
    row = data[(data["mu_max"] < 0.9) & data["stable"] & (data["V"] < 0.3)].sort_values("V").iloc[0]
    o = orbits[(orbits["l"] == row["l"]) & (orbits["branch_id"] == row["branch_id"]) & (orbits["point"] == row["point"])]
    problem = OrbitProblem(p, row["l"], PeriodicMesh(s.intervals, s.degree))
    u = np.concatenate([o["Omega"], o["psi"], [row["T"]]])
    fine, u_fine = fstage.refined_orbit(problem, u, row["V"], 2 * s.intervals)
    amp, T = fine.amplitude(u_fine), u_fine[-1]
    _, psi_f, _ = fine.split(u_fine)
    start = sim.state_on_orbit(p, row["V"], row["l"], psi_f, fine.split(u_fine)[0], T)
    run = sim.simulate(p, row["V"], row["l"], 30 * T, dt=T / (2 * fine.N), state=start)
    tail = run.t > run.t[-1] - 10 * T
    assert sim.late_amplitude(run.t, run.psi, 1 / 3) == pytest.approx(amp, rel=0.01)
    up = np.flatnonzero((run.psi[:-1] < 0) & (run.psi[1:] >= 0) & tail[:-1])
    assert np.mean(np.diff(run.t[up])) == pytest.approx(T, rel=0.01)
