"""`shimmy fit`: parameters recovered from synthetic measurements of a caster that is not the
paper's (a = 0.045 m, b_t = 0.5 N m s), intervals that hold the truth, and the parameters speeds
cannot identify said so."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from shimmy_cli.analysis import fit
from shimmy_cli.cli import app
from shimmy_cli.config import continuation_settings, hopf_settings, load_config

LENGTHS = (0.15, 0.18)
BOUNDS = {"a": (0.01, 0.1), "b_t": (0.0, 5.0), "mu": (0.1, 3.0), "Fz": (1.0, 500.0)}


@pytest.fixture(scope="module")
def truth(damped):
    """The true caster, its exact onsets (the characteristic function's crossings) and its
    decays (the folds of its sections' cycles, found by continuation), and the settings."""
    p = replace(damped.model, a=0.045, b_t=0.5)
    cs, hs = continuation_settings(damped), hopf_settings(damped)
    speeds = fit.SpeedModel(p, (), LENGTHS, cs, hs).speeds(())
    return p, speeds, cs, hs


def _measured(speeds, runs=1, noise=0.0, seed=1):
    onsets, decays = speeds
    rng = np.random.default_rng(seed)
    rows = [
        dict(l=l, V_onset=on + noise * rng.standard_normal(), V_decay=de + noise * rng.standard_normal(), run=str(k))
        for k in range(runs)
        for l, on, de in zip(LENGTHS, onsets, decays, strict=True)
    ]
    out = pd.DataFrame(rows)
    if noise:
        out["V_onset_std"] = out["V_decay_std"] = noise
    return out


def test_the_truth_is_recovered_without_noise_from_a_start_15_percent_off(truth):
    p, speeds, cs, hs = truth
    onsets, decays = speeds
    assert np.all(decays < onsets)  # subcritical onsets: a fold below each
    start = replace(p, a=1.15 * p.a, b_t=0.85 * p.b_t)
    r = fit.fit_parameters(start, _measured(speeds), ("a", "b_t"), BOUNDS, cs, hs, starts=1)
    est = r.parameters.set_index("parameter")
    assert est["identified"].all()
    assert est.loc["a", "estimate"] == pytest.approx(p.a, rel=5e-3)
    assert est.loc["b_t", "estimate"] == pytest.approx(p.b_t, rel=5e-3)
    assert r.residuals["residual"].abs().max() < 1e-4


def test_the_truth_lies_inside_the_95_percent_intervals_with_noise(truth):
    p, speeds, cs, hs = truth
    start = replace(p, a=0.9 * p.a, b_t=1.15 * p.b_t)
    measured = _measured(speeds, runs=3, noise=0.01)
    # the linearised intervals, said to be unreliable (the profile likelihood's take minutes here:
    # benchmarks/bench_fit_profile.py)
    r = fit.fit_parameters(start, measured, ("a", "b_t"), BOUNDS, cs, hs, starts=1)
    est = r.parameters.set_index("parameter")
    for name in ("a", "b_t"):
        assert est.loc[name, "ci_low"] <= getattr(p, name) <= est.loc[name, "ci_high"]
        assert 0 < est.loc[name, "std_error"] < 0.2 * getattr(p, name)
    corr = r.correlation.set_index("parameter")
    assert corr.loc["a", "a"] == pytest.approx(1.0) and -1 < corr.loc["a", "b_t"] < 1
    assert est["note"].str.contains("--profile auto").all()  # a fold vanishes within b_t's linearised interval


def test_mu_and_Fz_are_not_identified_by_speeds(truth):
    """Onset and fold speeds do not move with mu or F_z (the amplitudes scale with mu F_z):
    each alone, and both together, are reported as not identified and kept at their start."""
    p, speeds, cs, hs = truth
    for free in (("mu",), ("mu", "Fz")):
        r = fit.fit_parameters(p, _measured(speeds), free, BOUNDS, cs, hs, starts=1)
        assert not r.parameters["identified"].any()
        assert (r.parameters["estimate"] == r.parameters["start"]).all()
        assert r.parameters["note"].str.contains("not identified").all()


def test_the_fit_command_writes_a_config_every_command_reads(tmp_path, damped, truth):
    p, speeds, _, _ = truth
    config = tmp_path / "start.toml"
    config.write_text(damped.path.read_text().replace("b_t = 0.61", "b_t = 0.5").replace("a = 0.05 ", "a = 0.045 "))
    assert load_config(config).model.b_t == 0.5
    measured = tmp_path / "m.csv"
    _measured(speeds).to_csv(measured, index=False)
    out = tmp_path / "out"
    args = ["fit", "--config", str(config), "--measurements", str(measured), "--out", str(out), "--quiet"]
    result = CliRunner().invoke(app, [*args, "--free", "mu"])
    assert result.exit_code == 0, result.output
    assert "not identified" in result.output
    for name in (
        "fit.parquet",
        "fit_residuals.parquet",
        "fit_correlation.parquet",
        "fit_curve.parquet",
        "fitted.toml",
        "fit.png",
    ):
        assert (out / name).is_file()
    fitted = load_config(out / "fitted.toml")
    assert fitted.model.mu == p.mu and fitted.model.a == pytest.approx(0.045)
    zero_std = tmp_path / "zero.csv"
    _measured(speeds).assign(V_onset_std=0.0, V_decay_std=0.01).to_csv(zero_std, index=False)
    r = CliRunner().invoke(
        app,
        [
            "fit",
            "--config",
            str(config),
            "--measurements",
            str(zero_std),
            "--free",
            "a",
            "--quiet",
            "--out",
            str(tmp_path / "zero"),
        ],
    )
    assert r.exit_code == 2 and "V_onset_std" in r.output and "Traceback" not in r.output, r.output
    assert not (tmp_path / "zero").exists()
    # refusals: exit 2, one line naming the bad value, nothing written
    for bad, said in (
        (["--free", "tyre_size"], "tyre_size"),
        (["--free", "a", "--bound", "a=0.1"], "a=0.1"),
        (["--free", "a", "--bound", "b_t=0:1"], "b_t"),
        (["--free", "a", "--bound", "a=0.05:0.08"], "outside its bounds"),
        ([], "--free"),
    ):
        r = CliRunner().invoke(app, [*args[:-3], "--out", str(tmp_path / "bad"), *bad])
        assert r.exit_code == 2 and said in r.output and "Traceback" not in r.output, (bad, r.output)
        assert not (tmp_path / "bad").exists()


@pytest.fixture(scope="module")
def amplitudes(truth):
    """Measured amplitudes from the simulator (the independent judge, not the collocation) on the
    truth: at each caster length one speed in the bistable band and one above the onset, the late
    ψ_max after a kick of 0.05 rad, std 5 %."""
    p, (onsets, decays), _, _ = truth
    rows = []
    for l, on, de in zip(LENGTHS, onsets, decays, strict=True):
        for V in (de + 0.3 * (on - de), on + 0.05):
            run = p.simulate(V, l, 40.0, psi0=0.05)
            amplitude = float(np.max(np.abs(run.psi[run.t > 32.0])))
            rows.append(dict(l=l, V=V, psi_max=amplitude, psi_max_std=0.05 * amplitude))
    return pd.DataFrame(rows)


def _weighted_speeds(speeds, std=0.01):
    out = _measured(speeds)
    out["V_onset_std"] = out["V_decay_std"] = std
    return out


def test_mu_is_recovered_from_amplitudes(truth, amplitudes):
    """With amplitudes the speeds' blind parameter is seen: mu from 15 % off within 0.5 % of the
    truth (the amplitudes are the simulator's, the model's the collocation's)."""
    p, speeds, cs, hs = truth
    r = fit.fit_parameters(
        replace(p, mu=1.15 * p.mu), _weighted_speeds(speeds), ("mu",), BOUNDS, cs, hs, starts=1, amplitudes=amplitudes
    )
    est = r.parameters.set_index("parameter")
    assert est.loc["mu", "identified"]
    assert est.loc["mu", "estimate"] == pytest.approx(p.mu, rel=5e-3)
    amp = r.residuals[r.residuals["quantity"] == "amplitude"]
    assert len(amp) == len(amplitudes) and (amp["residual"].abs() < 0.01 * amp["measured"]).all()


def test_mu_and_Fz_together_are_not_identified_by_amplitudes(truth, amplitudes):
    """Amplitudes scale with mu F_z: the product is seen, not the two apart."""
    p, speeds, cs, hs = truth
    r = fit.fit_parameters(p, _weighted_speeds(speeds), ("mu", "Fz"), BOUNDS, cs, hs, starts=1, amplitudes=amplitudes)
    assert not r.parameters["identified"].any()
    assert r.parameters["note"].str.contains("product mu Fz").all()


def test_noisy_speeds_and_amplitudes_hold_the_truth_in_their_intervals(truth, amplitudes):
    p, speeds, cs, hs = truth
    rng = np.random.default_rng(4)
    noisy = amplitudes.assign(psi_max=amplitudes["psi_max"] * (1 + 0.05 * rng.standard_normal(len(amplitudes))))
    measured = _measured(speeds, runs=2, noise=0.01, seed=5)
    start = replace(p, b_t=1.15 * p.b_t, mu=0.85 * p.mu)
    r = fit.fit_parameters(start, measured, ("b_t", "mu"), BOUNDS, cs, hs, starts=1, amplitudes=noisy, profile="off")
    est = r.parameters.set_index("parameter")
    for name in ("b_t", "mu"):
        assert est.loc[name, "identified"]
        assert est.loc[name, "ci_low"] <= getattr(p, name) <= est.loc[name, "ci_high"]


def test_the_fit_command_reads_amplitudes_and_refuses_bad_ones(tmp_path, damped, truth, amplitudes):
    p, speeds, _, _ = truth
    config = tmp_path / "start.toml"
    config.write_text(damped.path.read_text().replace("b_t = 0.61", "b_t = 0.5").replace("a = 0.05 ", "a = 0.045 "))
    measured, amp_file = tmp_path / "m.csv", tmp_path / "amp.csv"
    _weighted_speeds(speeds).to_csv(measured, index=False)
    amplitudes.to_csv(amp_file, index=False)
    out = tmp_path / "out"
    args = ["fit", "--config", str(config), "--measurements", str(measured), "--out", str(out), "--quiet", "--free", "mu"]
    result = CliRunner().invoke(app, [*args, "--amplitudes", str(amp_file)])
    assert result.exit_code == 0, result.output
    assert "mu = 1" in result.output and (out / "fit.png").is_file()
    rows = pd.read_parquet(out / "fit_residuals.parquet")
    assert (rows["quantity"] == "amplitude").sum() == len(amplitudes)
    bad = {
        "no std": (amplitudes.drop(columns="psi_max_std"), "lacks the column(s) psi_max_std"),
        "degrees": (amplitudes.assign(psi_max=amplitudes["psi_max"] * 100), "in rad and below 1"),
        "other length": (amplitudes.assign(l=0.2), "l = 0.2 m has no onset and decay"),
    }
    for path, message in ((tmp_path / "nope.csv", "does not exist"), (tmp_path, "is a folder")):
        result = CliRunner().invoke(app, [*args, "--amplitudes", str(path), "--out", str(tmp_path / "bad")])
        assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output
        result = CliRunner().invoke(app, [*args[:4], str(path), *args[5:], "--out", str(tmp_path / "bad")])
        assert result.exit_code == 2 and message in result.output, result.output
    for table, message in bad.values():
        table.to_csv(amp_file, index=False)
        result = CliRunner().invoke(app, [*args, "--amplitudes", str(amp_file), "--out", str(tmp_path / "bad")])
        assert result.exit_code == 2 and message in result.output, result.output
        assert not (tmp_path / "bad").exists()


def test_the_caster_lengths_of_each_evaluation_on_workers_give_the_same_fit(truth, amplitudes):
    """Each evaluation's caster lengths solved on two worker processes, their caches sent with
    them and back (`SpeedModel.predict`): the same estimates, errors and residuals as here."""
    from shimmy_cli.executor import Executor

    p, speeds, cs, hs = truth
    start = replace(p, mu=1.15 * p.mu, b_t=1.1 * p.b_t)
    args = (start, _weighted_speeds(speeds), ("b_t", "mu"), BOUNDS, cs, hs)
    here = fit.fit_parameters(*args, starts=1, amplitudes=amplitudes, profile="off")
    pooled = fit.fit_parameters(*args, starts=1, amplitudes=amplitudes, profile="off", executor=Executor(jobs=2, progress=False))
    for column in ("estimate", "std_error", "ci_low", "ci_high"):
        np.testing.assert_allclose(pooled.parameters[column], here.parameters[column], rtol=1e-12)
    np.testing.assert_allclose(pooled.residuals["model_fit"], here.residuals["model_fit"], rtol=1e-12)
    assert pooled.notes == here.notes


def test_the_jacobian_from_the_sensitivities_agrees_with_solving_again(truth, amplitudes):
    """The fit's Jacobian from the solved orbits (`SpeedModel.jacobian`: the implicit function
    theorem on the onset, the folds, smooth and at a kink, and the cycles) against central
    differences of the predictions solved again at shifted parameters, on the truth's caster
    (its folds at l = 0.15 and 0.18 m turn at kinks): onsets to 1e-6, decays within 0.3 mm/s
    and amplitudes within 0.3 % a relative change of each parameter (the identifiability
    test's level is 1 mm/s for a doubling). The amplitudes' differences take steps of 1e-5: the
    cycles move by events (tips that start or stop sliding) at 1e-4 in a, which such steps
    average over; the folds' take 1e-4, above their solver's tolerance."""
    p, speeds, cs, hs = truth
    names = ("a", "b_t", "mu")
    x = np.array([getattr(p, n) for n in names])
    points = tuple(zip(amplitudes["l"], amplitudes["V"], strict=True))
    model = fit.SpeedModel(p, names, LENGTHS, cs, hs, points=points, scale=tuple(x))
    predicted = np.concatenate(model.predict(x))
    J = model.jacobian(x) * x

    def differences(rel):
        cols = []
        for j in range(x.size):
            e = np.zeros(x.size)
            e[j] = rel * x[j]
            cols.append((np.concatenate(model.predict(x + e)) - np.concatenate(model.predict(x - e))) / (2 * e[j]))
        return np.column_stack(cols) * x

    n = len(LENGTHS)
    assert np.all(np.isfinite(predicted))
    coarse, fine = differences(1e-4), differences(1e-5)
    np.testing.assert_allclose(J[:n], coarse[:n], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(J[n : 2 * n], coarse[n : 2 * n], rtol=0, atol=3e-4)
    assert np.all(np.abs(J[2 * n :] - fine[2 * n :]) < 3e-3 * predicted[2 * n :, None])
    assert np.abs(J[n : 2 * n, 2]).max() < 1e-4  # speeds do not see mu


def test_a_fold_at_a_kink_solved_again_by_newton_is_the_least_speed_over_the_cycles(truth):
    """`SpeedModel._fold_from` solves a fold at a kink again by Newton on F = 0, h = 0; at a
    shifted parameter value that fold is the least V over the cycles near it (Brent over Ω(0),
    `kink_folds.fold_on_line`, the other method), within 2e-7 m/s (found: 5e-9 and 2e-8), and its
    branch still turns there."""
    from shimmy_cli.model import kink_folds as kf
    from shimmy_cli.numerics.collocation import PeriodicMesh

    p, speeds, cs, hs = truth
    model = fit.SpeedModel(p, ("b_t",), LENGTHS, cs, hs)
    model.predict(np.array([p.b_t]))
    kinked = [l for l in LENGTHS if model.kinks.get(l) is not None]
    assert kinked  # the truth's folds turn at kinks
    shifted = replace(p, b_t=1.02 * p.b_t)
    orbits = kf.Orbits(shifted, PeriodicMesh(cs.intervals, cs.degree))
    for l in kinked:
        u, V = model.folds[l]
        newton = model._kink_fold(orbits, l, u, V, model.kinks[l])
        brent = kf.fold_on_line(orbits, kf.LineProblem(orbits, (V, l), (1.0, 0.0)), u, tol=fit.FOLD_TOL)
        assert newton is not None and brent is not None
        assert newton[1] == pytest.approx(brent[1], abs=2e-7)
        assert abs(newton[1] - V) > 1e-4  # the fold moved with b_t


def test_an_amplitude_solved_from_a_neighbour_stays_on_the_stable_branch(damped):
    """Between the fold and the onset the unstable cycles from the onset's Hopf point coexist
    with the stable ones; Newton from a cycle there converges to it. The model's amplitude is
    the stable cycle's all the same, the one the simulator settles on from a large kick
    (paper-damped, l = 0.15 m, V = 0.61 m/s: fold 0.60, onset 0.64 m/s)."""
    from shimmy_cli.analysis.branches import compute_continuation
    from shimmy_cli.executor import SERIAL
    from shimmy_cli.model import kink_folds as kf
    from shimmy_cli.model.simulate import late_amplitude
    from shimmy_cli.numerics.collocation import PeriodicMesh

    p, l, V = damped.model, 0.15, 0.61
    cs, hs = continuation_settings(damped), hopf_settings(damped)
    section = continuation_settings(damped, caster_lengths=(l,), v_min=0.55, v_max=0.7)
    branches, orbits, _ = compute_continuation(p, None, section, hs, SERIAL)
    near = branches[(branches["V"] - V).abs() < 0.01]
    low = near.loc[near["psi_max"].idxmin()]  # the smaller cycle next to V: the unstable one
    orbit = kf.Orbits(p, PeriodicMesh(cs.intervals, cs.degree)).at(l)
    o = orbits[(orbits["branch_id"] == low["branch_id"]) & (orbits["point"] == low["point"])]
    unstable, ok = orbit.solve(V, orbit.vector(o, low["T"]))
    assert ok

    model = fit.SpeedModel(p, ("b_t",), (l,), cs, hs, points=((l, V),))
    x = np.array([p.b_t])
    stable = model.predict(x)[2][0]
    assert orbit.amplitude(unstable) < 0.9 * stable  # two distinct cycles at V
    model.cycles[(l, V)] = unstable  # the neighbour Newton starts from
    model.tangents.clear()
    again = model.predict(x * (1 + 1e-6))[2][0]
    run = p.simulate(V, l, 30.0, psi0=0.03)
    judged = late_amplitude(run.t, run.psi)
    assert again == pytest.approx(stable, rel=1e-3)
    assert again == pytest.approx(judged, rel=0.02)
