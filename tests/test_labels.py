"""Stability labels (topology, Floquet, simulation) and the nonlinear stability chart."""

import numpy as np
import pandas as pd
import pytest
from oracles import count_roots_right_of
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.analysis import branches as cstage
from shimmy_cli.analysis import labels as lstage
from shimmy_cli.cli import app
from shimmy_cli.config import continuation_settings, hopf_settings, label_settings
from shimmy_cli.executor import Executor
from shimmy_cli.model import linear
from shimmy_cli.stages import floquet as fstage


def test_topology_flips_at_every_fold_and_starts_from_the_criticality():
    kinds = ["hopf", "regular", "fold", "regular", "fold", "regular", "hopf"]
    assert list(lstage.topology_labels(kinds, "sub", 0)) == [False, False, False, True, True, False, False]
    assert list(lstage.topology_labels(kinds, "super", 0)) == [True, True, True, False, False, True, True]
    # another unstable mode of the rectilinear motion: the cycle inherits it
    assert not lstage.topology_labels(["hopf", "regular"], "super", 1).any()
    assert lstage.other_unstable_pairs(1, "super") == 0 and lstage.other_unstable_pairs(1, "sub") == 1


def test_sample_points_lie_inside_each_stretch():
    labels = np.array([False] * 6 + [True] * 4)
    assert lstage.sample_points(labels, 1) == [3, 8]
    assert lstage.sample_points(labels, 2) == [2, 4, 7, 8]


def test_stable_cycles_are_counted_between_stable_points_and_from_folds():
    b = pd.DataFrame(
        dict(
            branch_id=0,
            V=[1.0, 0.8, 0.6, 0.9, 1.2],
            kind=["hopf", "regular", "fold", "regular", "hopf"],
            psi_max=[0.0, 0.01, 0.02, 0.03, 0.0],
            T=0.15,
        )
    )
    stable = np.array([False, False, False, True, True])
    V = np.array([0.5, 0.7, 0.95, 1.1, 1.3])
    assert list(lstage.stable_cycle_count(b, stable, V)) == [0, 1, 1, 1, 0]
    assert list(lstage.domain_of([0, 0, 1, 1], [0, 1, 1, 2])) == ["stable", "bistable", "unstable", "two_stable_cycles"]


def test_a_stretch_two_branches_share_is_one_cycle():
    """Two branches that meet at a corner and run together to one Hopf point (paper-undamped,
    l = 0.239 m) cover the same cycles: counted once; a cycle of another amplitude or period at
    the same speed is a second one."""
    shared = dict(V=[0.27, 0.29, 0.31], kind=["regular", "regular", "hopf"], psi_max=[0.0043, 0.0034, 0.0])
    b = pd.concat(
        [
            pd.DataFrame(dict(branch_id=0, T=[0.1180, 0.1157, 0.1129], **shared)),
            pd.DataFrame(dict(branch_id=1, T=[0.1181, 0.1157, 0.1130], **shared)),
            pd.DataFrame(dict(branch_id=2, V=[0.27, 0.31], kind="regular", psi_max=[0.009, 0.011], T=0.1157)),
            pd.DataFrame(dict(branch_id=3, V=[0.27, 0.31], kind="regular", psi_max=0.0035, T=0.2)),
        ],
        ignore_index=True,
    )
    stable = np.ones(len(b), dtype=bool)
    assert list(lstage.stable_cycle_count(b, stable, np.array([0.28, 0.30]))) == [3, 3]
    assert list(lstage.stable_cycle_count(b[b["branch_id"] < 2], stable[:6], np.array([0.28, 0.30]))) == [1, 1]


@pytest.mark.parametrize("speed", [0.35, 0.45, 0.6, 0.9, 1.3])
def test_unstable_pair_counts_match_the_argument_principle(damped, speed):
    """Counting at the lowest speed plus signed crossings equals the winding number of D."""
    p, l = damped.model, 0.25
    counts = linear.unstable_pair_counts(p, l, np.array([0.3, speed]))
    assert 2 * counts[1] == count_roots_right_of(p, speed, l, re_min=1e-3, n=100_000)


def test_cycles_of_equal_amplitude_and_period_are_told_apart_by_their_orbits():
    """Two stretches with the same ψ_max and period are one cycle only if their orbits agree
    (harmonic content, whatever the phase or the mirror image)."""
    t = np.arange(64) / 64
    one = 0.01 * np.sin(2 * np.pi * t)
    other = 0.0093 * np.sin(2 * np.pi * t) + 0.001 * np.sin(6 * np.pi * t)  # a third harmonic of 10 %
    rows = dict(V=[0.5, 0.6], kind="regular", psi_max=0.01, T=0.15, point=[0, 1])
    b = pd.concat([pd.DataFrame(dict(branch_id=k, **rows)) for k in (0, 1)], ignore_index=True)
    stable, V = np.ones(4, dtype=bool), np.array([0.55])
    shifted_mirror = -np.roll(one, 17)
    same = {(0, 0): one, (0, 1): one, (1, 0): shifted_mirror, (1, 1): shifted_mirror}
    apart = {(0, 0): one, (0, 1): one, (1, 0): other, (1, 1): other}
    shapes = {k: lstage.orbit_shape(v) for k, v in same.items()}
    assert list(lstage.stable_cycle_count(b, stable, V, shapes)) == [1]
    shapes = {k: lstage.orbit_shape(v) for k, v in apart.items()}
    assert list(lstage.stable_cycle_count(b, stable, V, shapes)) == [2]
    assert list(lstage.stable_cycle_count(b, stable, V)) == [1]  # ψ_max and T alone cannot tell


@pytest.fixture(scope="module")
def labelled_inputs(damped):
    """Sections of paper-damped at l = 0.15 m (one branch through a fold) and l = 0.25 m
    (two branches, one in the low-speed lobe), with Floquet multipliers."""
    p, s = damped.model, continuation_settings(damped)
    rows, orbit_frames = [], []
    for l in (0.15, 0.25):
        r, o = cstage.continue_section(cstage.SectionTask(p, l, tuple(cstage.hopf_points_at(p, l, None, s, hopf_settings())), s))
        rows += r
        orbit_frames += o
    branches, orbits = pd.DataFrame(rows, columns=cstage.BRANCH_COLUMNS), pd.concat(orbit_frames, ignore_index=True)
    floquet = fstage.compute_floquet(p, branches, orbits, s.intervals, s.degree, Executor(jobs=2, progress=False))
    return branches, orbits, floquet, (s.v_min, s.v_max)


@pytest.fixture(scope="module")
def labelled(damped, labelled_inputs):
    """The sections of `labelled_inputs` labelled: (branches, labels, chart, checks)."""
    branches, orbits, floquet, window = labelled_inputs
    labels, chart, checks = lstage.compute_labels(
        damped.model, [0.15, 0.25], branches, orbits, floquet, label_settings(), window, Executor(jobs=2, progress=False)
    )
    return branches, labels, chart, checks


def test_a_cycle_counted_twice_is_merged_by_the_simulator(damped, labelled_inputs):
    """l = 0.15 m with its branch carried twice, the copy's orbits 8 % larger (as a branch that
    retraced another's cycles off by more than the amplitude tolerance): the labels see two
    stable cycles where the rectilinear motion is unstable; the simulator, started on both,
    ends on one attractor, so the domain is `unstable`, with a note saying why."""
    branches, orbits, floquet, window = labelled_inputs
    at = np.isclose(branches["l"], 0.15)
    b, o, f = branches[at], orbits[np.isclose(orbits["l"], 0.15)], floquet[np.isclose(floquet["l"], 0.15)]
    copy = b.assign(branch_id=b["branch_id"] + 10, psi_max=1.08 * b["psi_max"])
    o_copy = o.assign(branch_id=o["branch_id"] + 10, psi=1.08 * o["psi"], Omega=1.08 * o["Omega"])
    task = lstage.LabelTask(
        damped.model,
        0.15,
        pd.concat([b, copy], ignore_index=True),
        pd.concat([o, o_copy], ignore_index=True),
        pd.concat([f, f.assign(branch_id=f["branch_id"] + 10)], ignore_index=True),
        label_settings(n_v=60),
        window,
    )
    verdicts = {j.key: None for j in lstage.section_judgements(task)}  # topology and Floquet decide
    _, chart, _, cycle_checks = lstage.label_section(task, verdicts)
    assert (chart["domain"] == "two_stable_cycles").sum() >= 3 and len(cycle_checks) == 1
    found = [lstage.simulated_attractors(c) for c in cycle_checks]
    assert found[0][0] == 1 and "merged" in found[0][1]
    merged = lstage.apply_cycle_checks(chart, cycle_checks, found)
    assert "two_stable_cycles" not in set(merged["domain"])
    was = chart["domain"] == "two_stable_cycles"
    assert (merged.loc[was, "domain"] == "unstable").all() and (merged.loc[was, "note"] != "").all()
    assert (merged.loc[~was] == chart.loc[~was]).all().all()  # nothing else changed
    # two attractors confirmed keep the domain
    kept = lstage.apply_cycle_checks(chart, cycle_checks, [(2, "")])
    assert (kept["domain"] == chart["domain"]).all()
    (l, lo, hi, note), *_ = lstage.merged_cycles(merged)
    assert l == 0.15 and lo == merged.loc[was, "V"].min() and "merged" in note


def test_topology_and_verdict_agree_with_the_simulator_on_every_sampled_point(labelled):
    _, labels, _, checks = labelled
    judged = labels[labels["stable_simulation"].notna()]
    assert len(judged) >= 4  # one sampled point per stretch of the three branches (6), most decided
    assert (judged["stable_simulation"] == judged["stable_topology"]).all()
    assert (judged["stable_simulation"] == judged["stable"]).all()
    assert len(checks) >= 3 and checks["consistent"].all()


def test_nonlinear_chart_has_a_bistable_band_from_the_fold_to_the_subcritical_boundary(labelled, damped):
    """At l = 0.15 m the rectilinear motion loses stability at the subcritical Hopf point
    (0.645 m/s); the stable cycle exists down to the fold: bistable in between, and only there."""
    branches, _, chart, _ = labelled
    sec = chart[chart["l"] == 0.15]
    dv = np.diff(sec["V"]).mean()
    V_hopf = min(V for V, _ in linear.exact_boundaries(damped.model, 0.15, 0.3, 1.6))
    V_fold = branches.loc[(branches["l"] == 0.15) & (branches["kind"] == "fold"), "V"].min()
    bistable = sec.loc[sec["domain"] == "bistable", "V"]
    assert len(bistable) >= 5
    assert bistable.min() == pytest.approx(V_fold, abs=dv) and bistable.max() == pytest.approx(V_hopf, abs=dv)
    unstable = sec.loc[sec["domain"] == "unstable", "V"]
    assert unstable.min() == pytest.approx(V_hopf, abs=dv)
    assert set(sec.loc[sec["V"] < V_fold - dv, "domain"]) == {"stable"}


def test_floquet_and_label_commands(tmp_path, damped):
    out = tmp_path / "out"
    base = ["--config", str(damped.path), "--out", str(out), "--quiet"]
    # without the upstream stages, --no-upstream refuses (naming the file) and writes nothing
    missing = CliRunner().invoke(app, ["label", *base, "--no-upstream"])
    assert missing.exit_code == 2 and "chart.parquet is missing" in missing.output and "--no-upstream" in missing.output
    assert not out.exists()
    grid = ["--v-min", "0.5", "--v-max", "1.0", "--n-v", "30", "--l-min", "0.15", "--l-max", "0.25", "--n-l", "2"]
    assert CliRunner().invoke(app, ["chart", *base, *grid]).exit_code == 0
    assert CliRunner().invoke(app, ["hopf", *base]).exit_code == 0
    cfg = tmp_path / "short.toml"
    cfg.write_text(damped.path.read_text() + "\n[continuation]\nmax_points = 6\n[labels]\nn_v = 40\n")
    short = ["--config", str(cfg), "--out", str(out), "--quiet"]
    assert CliRunner().invoke(app, ["continue", *short, "--caster-length", "0.15"]).exit_code == 0
    result = CliRunner().invoke(app, ["floquet", *short])
    assert result.exit_code == 0, result.output
    floquet, _ = store.read_table(out / "floquet.parquet")
    assert list(floquet.columns) == fstage.COLUMNS and len(floquet) == len(store.read_table(out / "branches.parquet")[0])
    # a new continuation makes floquet.parquet stale: label recomputes it
    assert CliRunner().invoke(app, ["continue", *short, "--caster-length", "0.15", "--caster-length", "0.25"]).exit_code == 0
    result = CliRunner().invoke(app, ["label", *short])
    assert result.exit_code == 0, result.output
    assert "topology" in result.output and "Floquet" in result.output and "domain areas" in result.output
    branches, _ = store.read_table(out / "branches.parquet")
    labels, _ = store.read_table(out / "labels.parquet")
    chart, _ = store.read_table(out / "section_chart.parquet")
    assert len(store.read_table(out / "floquet.parquet")[0]) == len(branches) == len(labels)
    assert list(labels.columns) == lstage.COLUMNS
    assert set(chart["domain"]) <= set(lstage.DOMAINS) and len(chart) == 2 * 40
    assert (out / "section_chart.png").is_file() and (out / "sections_labelled.png").is_file()


def test_label_settings_are_validated(tmp_path, damped):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(damped.path.read_text() + "\n[labels]\nperiods = 3\n")
    result = CliRunner().invoke(app, ["label", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "periods = 3 must be at least 8" in result.output
