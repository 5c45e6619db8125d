"""What the commands print beyond their one-line summaries: the domains' areas and warnings,
the Floquet stage's accuracy notes, the labels' table."""

from __future__ import annotations

import numpy as np
import typer


def coordinate(model, value, digits: int = 4) -> str:
    """`model.plane.coordinate`, imported when a report needs it (the CLI's start stays light:
    the plane module brings pandas, the fold module numba)."""
    from .model.plane import coordinate as plane_coordinate

    return plane_coordinate(model, value, digits)


def area_unit(model) -> str:
    from .model.plane import area_unit as plane_area_unit

    return plane_area_unit(model)


def floquet_notes(out, model):
    """What a user should know of the Floquet stage's accuracy: points whose trivial
    multiplier is off, and those whose verdict stays uncertain on the finest mesh."""
    from .stages.floquet import AT_STAKE, inaccurate_points

    t = out["floquet"]
    tol, cap = out.settings["trivial_tol"], out.settings["max_intervals"]
    inaccurate = inaccurate_points(t, tol)
    shifts = out.settings.get("max_phases", 1)
    averaged = f" even averaged over up to {shifts} sub-step shifts" if shifts > 1 else ""
    where = "" if out.settings.get("refine") == "all" else " where the error could change the verdict"
    if len(inaccurate):
        uncertain = inaccurate[~(np.abs(inaccurate["mu_max"] - 1) >= AT_STAKE * inaccurate["trivial_error"])]
        worst = inaccurate.sort_values("trivial_error", ascending=False).iloc[0]
        typer.echo(
            f"note: {len(inaccurate)} points have their trivial multiplier further than {tol:g} from 1{averaged} "
            f"(worst {worst['trivial_error']:.3g} at {coordinate(model, worst['l'])}, branch {int(worst['branch_id'])}, "
            f"point {int(worst['point'])}); {int((t['intervals'] > t['intervals'].min()).sum())} points were solved "
            f"again on finer meshes (up to {cap} intervals){where}{_reasons(inaccurate)}",
            err=True,
        )
        if len(uncertain):
            typer.echo(
                f"warning: {len(uncertain)} points have |mu_max - 1| below {AT_STAKE:g} times their trivial error "
                f"even on {cap} intervals: their stability is uncertain (raise --max-intervals)",
                err=True,
            )


NEAR_FOLD = 0.05  # |mu_max - 1| below this: next to a fold of the cycles (or another crossing of 1)


def _reasons(points) -> str:
    """What the points whose trivial multiplier is off have in common (docs/methods/floquet.md):
    next to a fold, the trivial and the fold's multipliers are nearly a double eigenvalue, whose
    error grows as the square root of the monodromy's; a patch whose sliding zone retreats
    within the period (contact resticking) makes the orbit non-smooth in time."""
    near = int((np.abs(points["mu_max"] - 1) < NEAR_FOLD).sum())
    kinds = points["contact"].value_counts() if "contact" in points else {}
    parts = [f"{near} lie next to a fold of the cycles (|mu_max - 1| < {NEAR_FOLD:g}: a nearly double multiplier at 1)"]
    if kinds.get("resticking", 0):
        parts.append(f"{kinds['resticking']} have a sliding zone that retreats within the period (contact resticking)")
    if kinds.get("grazing", 0):
        parts.append(f"{kinds['grazing']} graze the sliding limits (a zone just appearing)")
    return "; of them " + ", ".join(parts)


def domains(name, run, model):
    """The curve-based chart's areas beside the sections', and what the user should know."""
    from .model.kink_folds import FoldKind  # (numba: loaded by the stages this report follows)

    unit = area_unit(model)
    areas, faces, joins = run["domain_areas"], run["domain_faces"], run["fold_joins"]
    shown = areas[(areas["area"] > 0) | (areas["area_sections"] > 0)]
    if areas["area_span"].isna().all():  # one section: no span of l to compare over
        typer.echo(f"domains {name}: {len(faces)} faces; areas [{unit}] from the polygons (one section: none to compare):")
        for r in shown.itertuples():
            typer.echo(f"  {r.domain:18s} {r.area:.6f}")
    else:
        typer.echo(
            f"domains {name}: {len(faces)} faces; areas [{unit}] from the polygons (over the sections' span) vs the sections:"
        )
        for r in shown.itertuples():
            typer.echo(
                f"  {r.domain:18s} {r.area:.6f} ({r.area_span:.6f}) vs {r.area_sections:.6f}  ({100 * r.rel_difference:+.2f} %)"
            )
    voted = faces[faces["samples"] > 0]
    if len(voted):
        typer.echo(f"  section samples inside a face that agree with its label: at least {100 * voted['agreement'].min():.1f} %")
    for j in joins.itertuples():
        if j.end != FoldKind.SMALL:  # the corrector stopped short: the chord is a guess
            typer.echo(
                f"  warning: fold curve {j.curve_id} stops at V = {j.V:.4g} m/s, {coordinate(model, j.l)} "
                "(no fold found beyond); "
                f"the bistable region is closed there by a straight chord onto the Hopf curve at "
                f"V = {j.V_hopf:.4g} m/s, {coordinate(model, j.l_hopf)} (next to its degenerate Hopf point)",
                err=True,
            )
    for f in faces[faces["stable_cycles"] < 0].itertuples():
        typer.echo(
            f"  warning: a region of {f.area:.3g} {unit} around V = {f.V:.4g} m/s, {coordinate(model, f.l)} "
            "is crossed by no section: unlabelled (add a section there)",
            err=True,
        )


def label_summary(name, s, areas, model):
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"label {name}: {s['points']} limit-cycle points")
    table.add_column("indicator")
    table.add_column("points labelled", justify="right")
    table.add_column("note")
    ends = f"branch ends on a Hopf point consistent: {s['branch_ends_consistent']}/{s['branch_ends_checked']}"
    table.add_row("topology", str(s["topology"]), ends)
    disagree = f"disagrees with topology at {s['disagreements']} points ({s['disagreements_at_folds']} at folds, neutral there)"
    table.add_row("Floquet", str(s["floquet"]), disagree)
    agree = f"agrees with topology {s['simulation_vs_topology']}, with the verdict {s['simulation_vs_verdict']}"
    table.add_row("simulation", str(s["simulated_decided"]), agree)
    Console().print(table)
    if s["disagreement_places"]:
        places = ", ".join(f"({coordinate(model, l, 3)}, V = {V:.3g} m/s, {kind})" for l, V, kind in s["disagreement_places"][:8])
        more = len(s["disagreement_places"]) - 8
        typer.echo(f"Floquet vs topology disagree at {places}" + (f" and {more} more" if more > 0 else ""))
    typer.echo("verdicts from: " + ", ".join(f"{k} {v}" for k, v in s["verdict_sources"].items()))
    for l, lo, hi, note in s.get("merged_cycles", []):
        typer.echo(f"{coordinate(model, l, 4)}, V = {lo:.4g}-{hi:.4g} m/s: {note}")
    typer.echo(f"domain areas [{area_unit(model)}]: " + ", ".join(f"{k} {v:.4g}" for k, v in areas.items()))


def design(config, s, table):
    """The design table as lines: per caster length, the safe intervals of each kind."""
    from .config import base_model
    from .model.plane import parameter_unit

    symbol, unit = s.parameter, parameter_unit(base_model(config.model), s.parameter)
    typer.echo(f"design {config.name}: {symbol} [{unit}] safe for every V in {s.v_min:g}-{s.v_max:g} m/s")
    for l, g in table.groupby("l"):
        parts = []
        for kind, rows in g.groupby("kind", sort=False):
            shown = [
                f"{r.p_low:.4g} ({r.end_low}) to {r.p_high:.4g} ({r.end_high})" for r in rows.itertuples() if np.isfinite(r.p_low)
            ]
            parts.append(f"{kind} " + ("; ".join(shown) or "nowhere in the window"))
        typer.echo(f"  l = {l:.4g} m: " + " | ".join(parts))


def fit(config, result):
    """The fitted parameters as lines: estimate ± standard error [95 % interval], or why not."""
    typer.echo(f"fit {config.name}: weighted RMS of the residuals {result.rms:.3g} ({result.evaluations} model evaluations)")
    for r in result.parameters.itertuples():
        unit = f" {r.unit}" if r.unit and r.unit != "1" else ""
        if r.identified:
            typer.echo(
                f"  {r.parameter} = {r.estimate:.5g} ± {r.std_error:.2g}{unit}  (95 %: {r.ci_low:.5g} to {r.ci_high:.5g};"
                f" start {r.start:.5g})" + (f"  {r.note}" if r.note else "")
            )
        else:
            typer.echo(f"  {r.parameter}: {r.note} (kept at {r.start:.5g}{unit})")
    for note in result.notes:
        typer.echo(f"note: {note}")
