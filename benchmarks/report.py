"""Writes benchmarks/README.md: one table of the current results in benchmarks/results/*.json
(`make benchmark` runs every benchmark, then this). The history of the numbers is in git."""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

HEADER = """# Benchmarks

Each script in this folder measures one stage or study on the machine it runs on and writes
`results/<name>.json`; `make benchmark` runs them all and then `report.py`, which writes this
page from those files. The table shows the current numbers only: their history is in git
(`git log -p benchmarks/results/`). Timings on a shared 2-core machine vary by 20-30 % between
single runs, so the scripts that compare two methods interleave their runs and report medians.

| benchmark | what it measures | result | target |
| --- | --- | --- | --- |
"""


def _contact_summary(st) -> str:
    """The orbits by `contact` kind, and those the defaults leave further than 1e-3 from 1."""
    if "contact" not in st:
        return ""
    off = st["off_by_contact"]
    kinds = ", ".join(f"{k} {off.get(k, 0)} of {n}" for k, n in sorted(st["contact"].items()))
    return f"; points still off by contact: {kinds}; {st['off_next_to_fold']} of them next to a fold"


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _rows() -> list[tuple[str, str, str, str]]:
    rows = []
    if d := _load("chart"):
        for r in d["results"]:
            rows.append(
                (
                    "`bench_chart.py`",
                    f"linear chart {r['grid']} of {r['config']}, {r['jobs']} processes",
                    f"{r['wall_s']} s; {r['boundary_points']} boundary points, "
                    f"max relative error against the exact D {r['max_rel_error_phase_scan']:.1e}",
                    "",
                )
            )
    if d := _load("chart_methods"):
        for r in d["results"]:
            rows.append(
                (
                    "`bench_chart_methods.py`",
                    f"chart {r['grid']} of {r['config']} against an independent spectral method "
                    f"(Chebyshev, N = {r['spectral_reference_N']})",
                    f"fast {r['wall_s_chart_fast']} s, dense {r['wall_s_chart_dense']} s, reference "
                    f"{r['wall_s_spectral_reference']} s ({r['speedup_fast_vs_reference']}x); stability flags differing "
                    f"from the reference: {r['flags_differ_from_reference_fast']} of {r['decided_points']}",
                    "",
                )
            )
    if d := _load("continuation"):
        rows.append(
            (
                "`bench_continuation.py`",
                f"continuation of {d['config']}, mesh {d['mesh']}",
                f"{d['s_per_point_analytic_1core']} s a point on one core (analytic Jacobian) against "
                f"{d['s_per_point_dense_fd_1core']} s (finite differences), {d['speedup']}x; "
                f"{d['sections']} sections on 2 cores {d['wall_s_30_sections_2cores']} s "
                f"({d['branch_points_30_sections']} points); the whole command at l = 0.15 m "
                f"{d['whole_command_l015_wall_s']} s",
                "",
            )
        )
    if d := _load("curve_chart"):
        areas = ", ".join(
            f"{a['domain']} {a['polygons']:.6f} ({100 * a['rel_difference']:+.2f} % against the sections)"
            for a in d["areas"]
            if a["polygons"] > 0
        )
        rows.append(
            (
                "`bench_curve_chart.py`",
                f"nonlinear chart of {d['config']} from the curves ({len(d['curve_sections'])} section) "
                f"against 33 sections, {d['cores']} cores",
                f"{d['wall_s_curves']} s against {d['wall_s_33_sections']} s: {d['speedup']}x; {d['faces']} faces"
                + (f"; areas [{d['area_units']}] {areas}" if areas else ""),
                "5x",
            )
        )
    if d := _load("multiplier_order"):
        torque = ", ".join(
            f"a = {t['a']} m, l = {t['l']} m, r = {t['r']} rad: {t['order']} (steps {'/'.join(map(str, t['step_orders']))})"
            for t in d["torque"]
        )
        rows.append(
            (
                "`bench_multiplier_order.py`",
                "convergence order of the contact torque for a prescribed ψ = r sin(2πt/T), N = 30-960",
                torque,
                "",
            )
        )
        if all("phase_derivative" in t for t in d["torque"]):
            derivative = ", ".join(
                f"a = {t['a']} m, l = {t['l']} m, r = {t['r']} rad: {t['phase_derivative']['sliding']['order']} "
                f"(without sliding {t['phase_derivative']['linear']['order']})"
                for t in d["torque"]
            )
            rows.append(
                (
                    "`bench_multiplier_order.py`",
                    "convergence order of its derivative in the history's phase, dM/dφ (what the variational equation holds)",
                    derivative,
                    "",
                )
            )
        for s in d["sections"]:
            per_point = "; ".join(
                f"V {r['V']:.3f}: " + " → ".join(f"{e:.1e}" for e in r["trivial_error"] if e is not None) for r in s["points"]
            )
            phases = f", {s['phases']} phase{'s' if s['phases'] > 1 else ''}" if "phases" in s else ""
            rows.append(
                (
                    "`bench_multiplier_order.py`",
                    f"trivial multiplier's distance from 1 on {'/'.join(map(str, d['intervals']))} intervals, "
                    f"{s['config']} l = {s['l']} m{phases}",
                    f"median fitted order {s['median_trivial_order']}; {per_point}",
                    "",
                )
            )
        for st in d.get("studies", []):
            parts = "; ".join(
                f"{'plain' if k == 'phases_1' else k.replace('phases_', '') + ' phases (the defaults)'}: "
                f"{100 * v['within_1e3']:.1f} % within 1e-3 (worst {v['worst']:.1e}, {v['refined']} refined, {v['seconds']} s)"
                for k, v in st.items()
                if k.startswith("phases_")
            )
            at = ", ".join(sorted({c["kind"] for c in st["verdict_changes_at"]}))
            rows.append(
                (
                    "`bench_multiplier_order.py`",
                    f"Floquet stage on {st['config']} (a = {st['a']} m), l = {', '.join(map(str, st['caster_lengths']))} m, "
                    f"V {st['v_window'][0]}-{st['v_window'][1]} m/s: {st['points']} points",
                    f"{parts}; verdicts changed: {st['verdict_changes']}"
                    + (f" (points of kind {at})" if at else "")
                    + _contact_summary(st),
                    "",
                )
            )
    if d := _load("nonlinear_chart"):
        refinement = ", ".join(f"{r['sections']}: {r['bistable_area']}" for r in d["refinement"])
        rows.append(
            (
                "`bench_nonlinear_chart.py`",
                f"nonlinear chart of {d['config']} from {d['sections']} sections",
                f"continuation {d['wall_s_continuation_2cores']} s, Floquet {d['wall_s_floquet_2cores']} s, "
                f"labels {d['wall_s_labels_2cores']} s on 2 cores; bistable area [{d['area_units']}] by sections "
                f"{refinement}; branch ends consistent {d['branch_ends_consistent']}",
                "",
            )
        )
    if d := _load("lobes"):
        now = d["now"]
        rows.append(
            (
                "`bench_lobes.py`",
                "the undamped low-speed lobes (paper-undamped, l = 0.065 and 0.08 m)",
                f"continuation {now['continuation_s']} s, Floquet {now['floquet_s']} s ({d['machine']}); "
                f"{now['points']} points, {now['branches']} branches, {now['kinks']} kinks",
                "",
            )
        )
    if d := _load("planes"):
        for r in d["results"]:
            rows.append(
                (
                    "`bench_planes.py`",
                    f"`shimmy {r['command']}` of {d['config']} in (V, b_t) at l = 0.15 m against (V, l), grid "
                    f"{d['grid']}, {d['cores']} cores",
                    f"{r['wall_s_b_t']} s against {r['wall_s_l']} s: {r['ratio']}x",
                    f"≤ {d['target_ratio']}x",
                )
            )
    if d := _load("simulate"):
        rows.append(
            (
                "`bench_simulate.py`",
                f"simulator, {d['config']} at V = {d['V']} m/s, l = {d['l']} m, {d['t_end_s']} s",
                f"{d['wall_s_best_of_3']} s ({d['simulated_s_per_wall_s']} simulated s per s); late amplitude "
                f"changes by {d['amplitude_change_on_halving_dt']:.1e} relative when dt is halved",
                "",
            )
        )
    if d := _load("fit_profile"):
        parts = []
        for kind in ("linearised", "profile"):
            k = d[kind]
            spans = ", ".join(
                f"{n} {v['ci'][0]:.4g}-{v['ci'][1]:.4g}{'' if v['holds_truth'] else ' (misses the truth)'}"
                for n, v in k["intervals"].items()
            )
            parts.append(f"{kind}: {spans} ({k['wall_s']} s)")
        rows.append(
            (
                "`bench_fit_profile.py`",
                f"`shimmy fit` of a and b_t (truth {d['truth']['a']} m, {d['truth']['b_t']} N m s), 3 noisy runs at "
                f"l = {', '.join(map(str, d['lengths']))} m: 95 % intervals",
                "; ".join(parts),
                "",
            )
        )
    if d := _load("string_tyre"):
        g = d["grid"]
        for name, ratio in d["ratio"].items():
            rows.append(
                (
                    "`bench_string_tyre.py`",
                    f"{'stretched-string tyre' if name.endswith('string') else 'string with a tread'} ({name}) against the "
                    f"brush (paper-damped): chart {g['n_v']} x {g['n_l']} and the Hopf curves on V {g['v_min']}-{g['v_max']} "
                    f"m/s, l {g['l_min']}-{g['l_max']} m, one core",
                    "; ".join(
                        f"{k} {d['wall_s'][name][k]} s against {d['wall_s']['paper-damped'][k]} s: {ratio[k]}x" for k in ratio
                    ),
                    f"≤ {d['target_ratio']}x",
                )
            )
        if c := d.get("continuation"):
            brush, tread = c["paper-damped"], c["paper-damped-tread"]
            rows.append(
                (
                    "`bench_string_tyre.py`",
                    "continuation of one section (l = 0.15 m, V 0.5-1.0 m/s, the configs' mesh, one process): the string "
                    "with a tread (paper-damped-tread) against the brush (paper-damped)",
                    f"{tread['s_per_point']} s a point ({tread['points']} points) against {brush['s_per_point']} s "
                    f"({brush['points']}): {d['continuation_ratio']}x",
                    f"≤ {d['target_ratio']}x",
                )
            )
    if d := _load("tread_vs_brush"):
        parts = [
            f"{r['model'].removeprefix('paper-damped').lstrip('-') or 'brush'} l = {r['l']}: onset {r['onset']}, "
            f"decay (fold) {r.get('decay_fold')}, treadmill decay {round(r['treadmill_decay'], 3)}"
            for r in d["rows"]
        ]
        for m in d.get("against_example", []):
            parts.append(
                f"{m['model']} against the example set: onset bias {m['onset_bias']:+.4f}, RMS {m['onset_rms']:.4f}; "
                f"decay bias {m['decay_bias']:+.4f}, RMS {m['decay_rms']:.4f}"
            )
        rows.append(
            (
                "`bench_tread_vs_brush.py`",
                "paper-damped on the string with a tread (paper-damped-tread, equal cornering stiffness) against the brush: "
                "exact onset, decay at the fold of the cycles, the treadmill protocol's decay on each simulator, and each "
                "model against the example set (simulated from the brush) [m/s]",
                "; ".join(parts),
                "",
            )
        )
    if d := _load("tread_sigma_limit"):
        parts = []
        for intervals, m in d["meshes"].items():
            shifts = ", ".join(f"{1000 * r['value']:g} mm: {r['onset_shift']:+.4f} / {r['fold_shift']:+.4f}" for r in m["tread"])
            parts.append(f"{intervals} intervals, brush onset {m['brush']['onset']} / fold {m['brush']['fold']}; σ = {shifts}")
        rows.append(
            (
                "`bench_tread_sigma_limit.py`",
                f"the string with a tread ({d['config']}, l = {d['l']} m) as σ shrinks against its brush limit "
                f"(k_brush = k k_t / (k + k_t) = {d['k_brush']} N/m²): onset / fold shifts from the brush's [m/s]",
                "; ".join(parts),
                "",
            )
        )
    if d := _load("fit"):
        two, one = d["jobs_2"], d["jobs_1"]
        rows.append(
            (
                "`bench_fit.py`",
                f"whole `shimmy fit` of {', '.join(d['free'])} to the example set ({d['measurements']} onset/decay pairs and "
                "the amplitudes), 2 worker processes against one",
                f"{two['wall_s']} s ({two['evaluations']} model evaluations, {two['s_per_evaluation']} s each) against "
                f"{one['wall_s']} s: {d['speedup']}x; estimates {'the same' if d['same_estimates'] else 'differ'}",
                f"< {d['target_wall_s_2_cores']} s",
            )
        )
    if d := _load("commands"):
        t, b, c, k = d["tiny"], d["big"], d["continue_l015"], d["cold_cache"]
        rows += [
            (
                "`bench_commands.py`",
                "whole `shimmy chart` 4 x 2 (a subprocess, fresh folder) against the import floor (python importing numpy, "
                "pandas, pyarrow, matplotlib.pyplot, numba), interleaved",
                f"{t['tiny_chart']['median_s']} s against {t['import_floor']['median_s']} s: {t['ratio']}x",
                f"≤ {t['target']}x",
            ),
            (
                "`bench_commands.py`",
                "whole `shimmy chart` 100 x 60 against an independent spectral chart (Chebyshev N = 40) as its own program, "
                "both on 2 processes, interleaved",
                f"{b['chart_100x60']['median_s']} s against {b['spectral_reference']['median_s']} s: {b['ratio']}x",
                f"≤ {b['target']}x",
            ),
            (
                "`bench_commands.py`",
                "whole `shimmy continue` at l = 0.15 m of paper-damped, one job, chart and Hopf current",
                f"{c['runs']['median_s']} s for {c['points']} points: {c['s_per_point']} s a point",
                f"≤ {c['target_s_per_point']} s",
            ),
            (
                "`bench_commands.py`",
                "`shimmy chart` 10 x 5 with an empty numba cache (as after a plain `pip install .`) against a warm run "
                "plus one compilation of the chart's kernels",
                f"{k['cold_s']} s against {k['warm_s']} + {k['one_compilation_s']} s: {k['ratio']}x",
                f"≤ {k['target']}x",
            ),
        ]
    return rows


def write(path: Path = HERE / "README.md") -> Path:
    text = HEADER + "".join(f"| {' | '.join(r)} |\n" for r in _rows())
    path.write_text(text)
    return path


if __name__ == "__main__":
    print(write())
