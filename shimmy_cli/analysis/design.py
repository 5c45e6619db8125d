"""The design answer at one caster length: the values of a parameter p for which the caster is
safe at every towing speed of a window [V0, V1].

In the plane (V, p) at that caster length (`model.plane`) the values of p with an unsafe speed
in the window are the projection onto p of the unsafe region inside the strip V0 ≤ V ≤ V1. An
end of that projection is where the region's boundary leaves the strip or turns in p:

- `linear` (straight rolling linearly unstable at some speed): a tongue's tip
  (`hopf_curves.tongue_tips`, Newton on R = 0, ∂R/∂φ = 0: codimension two) or a Hopf curve
  meeting V0 or V1 (`hopf_curves.crossings_at_speed`, Newton on R = 0, V = V0: codimension one);
- `global` (besides, a stable limit cycle at some speed: bistable or shimmy): also a fold-of-cycles
  curve meeting V0 or V1 or turning in p, and a degenerate Hopf point (codim2.parquet, where
  δ = 0 on its Hopf curve). The fold curves' ends are read off the traced curve (each of its
  points a fold solved by Newton), linearly between its points.

Between two neighbouring candidate ends, whether the interval is safe is decided at its middle:
linear by the exact root count along V (`linear.stable_throughout`), global besides by the
domains of the nonlinear chart along V (the faces of the Hopf and fold curves labelled by the
sections). Limit cycles on branches attached to no Hopf or fold curve (isolated cycles) are not
searched. Units: V [m/s], p in its own unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import pandas as pd
from shapely.geometry import LineString, Polygon

from ..model import hopf_curves as hc
from ..model import linear

COLUMNS = ["l", "kind", "p_low", "p_high", "end_low", "end_high", "V_low", "V_high"]
# what bounds an interval's end, codimension two first (where two candidates coincide, the
# first of this order names the end)
END_KINDS = (
    "tongue_tip",
    "degenerate_hopf",
    "fold_turn",
    "hopf_at_v_min",
    "hopf_at_v_max",
    "fold_at_v_min",
    "fold_at_v_max",
    "window",
)
SAME_END = 1e-9  # relative in p: candidate ends this close are one
UNSAFE = ("unstable", "bistable", "two_stable_cycles", "unlabelled")


@dataclass(frozen=True)
class End:
    """A candidate end: the parameter value p, what it is, and the speed V [m/s] where it sits."""

    p: float
    kind: str
    V: float


def hopf_curve_objects(hopf_curves: pd.DataFrame) -> list[hc.HopfCurve]:
    """The curves of a hopf_curves table (second coordinate in column l), in their order."""
    out = []
    for _, c in hopf_curves.sort_values(["curve_id", "point"]).groupby("curve_id"):
        out.append(hc.HopfCurve(*(c[k].to_numpy(float) for k in ("phi", "l", "V", "omega"))))
    return out


def hopf_ends(model, hopf_curves: pd.DataFrame, v_min: float, v_max: float) -> list[End]:
    """The Hopf curves' candidate ends: tongue tips inside the speed window, crossings of its
    edges."""
    curves = hopf_curve_objects(hopf_curves)
    out = [End(t["l"], "tongue_tip", t["V"]) for t in hc.tongue_tips(model, curves) if v_min <= t["V"] <= v_max]
    for V, kind in ((v_min, "hopf_at_v_min"), (v_max, "hopf_at_v_max")):
        out += [End(x, kind, V) for x, _, _ in hc.crossings_at_speed(model, curves, V)]
    return out


def fold_ends(fold_curves: pd.DataFrame, codim2: pd.DataFrame, v_min: float, v_max: float) -> list[End]:
    """The fold curves' candidate ends: crossings of the speed window's edges and turning
    points in p inside it (on the traced polyline), and the degenerate Hopf points inside it."""
    out = []
    for _, c in fold_curves.sort_values(["curve_id", "point"]).groupby("curve_id"):
        V, x = c["V"].to_numpy(float), c["l"].to_numpy(float)
        for edge, kind in ((v_min, "fold_at_v_min"), (v_max, "fold_at_v_max")):
            d = V - edge
            for i in np.flatnonzero(d[:-1] * d[1:] < 0):
                out.append(End(float(x[i] + d[i] / (d[i] - d[i + 1]) * (x[i + 1] - x[i])), kind, edge))
        for i in range(1, len(x) - 1):
            turns = (x[i] - x[i - 1]) * (x[i + 1] - x[i]) < 0
            if turns and v_min <= V[i] <= v_max:
                out.append(End(float(x[i]), "fold_turn", float(V[i])))
    dh = codim2[codim2["kind"] == "degenerate_hopf"]
    out += [End(float(r.l), "degenerate_hopf", float(r.V)) for r in dh.itertuples() if v_min <= r.V <= v_max]
    return out


def unsafe_domains(domains: pd.DataFrame) -> list[Polygon]:
    """The polygons of the nonlinear chart's domains other than 'stable' (second coordinate in
    column l)."""
    out = []
    for (_, name), d in domains.groupby(["polygon_id", "domain"]):
        if name not in UNSAFE:
            continue
        rings = [r[["V", "l"]].to_numpy(float) for _, r in d.sort_values("vertex").groupby("ring")]
        out.append(Polygon(rings[0], rings[1:]))
    return out


def globally_safe_at(polygons: list[Polygon], p: float, v_min: float, v_max: float) -> bool:
    """Whether the line p = const between v_min and v_max crosses no unsafe domain."""
    line = LineString([(v_min, p), (v_max, p)])
    return not any(line.intersection(poly).length > 1e-12 * (v_max - v_min) for poly in polygons)


def safe_intervals(ends: list[End], p_min: float, p_max: float, safe) -> list[tuple[End, End]]:
    """The maximal intervals of [p_min, p_max] between candidate ends on which safe(p) holds
    (decided at each piece's middle), as (lower end, upper end)."""
    rank = {k: i for i, k in enumerate(END_KINDS)}
    inside = sorted((e for e in ends if p_min < e.p < p_max), key=lambda e: (e.p, rank[e.kind]))
    merged: list[End] = []
    for e in inside:
        if merged and abs(e.p - merged[-1].p) <= SAME_END * max(abs(e.p), 1e-12):
            continue
        merged.append(e)
    bounds = [End(p_min, "window", np.nan), *merged, End(p_max, "window", np.nan)]
    out: list[list[End]] = []
    for a, b in pairwise(bounds):
        if not safe(0.5 * (a.p + b.p)):
            continue
        if out and out[-1][1] is a:
            out[-1][1] = b  # a candidate between two safe pieces bounds nothing
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def design_rows(model, l: float, tables: dict, v_min: float, v_max: float, p_min: float, p_max: float) -> list[dict]:
    """The design table's rows at caster length l [m]: the linear and global safe intervals of
    the plane model's parameter within [p_min, p_max] for V in [v_min, v_max]. tables: the
    plane's hopf_curves, codim2, fold_curves and domains (second coordinate in column l). A kind
    with no safe interval has one row with p_low = p_high = nan and ends 'none'."""

    def linear_safe(p):
        return linear.stable_throughout(model, p, v_min, v_max)

    polygons = unsafe_domains(tables["domains"])

    def global_safe(p):
        return linear_safe(p) and globally_safe_at(polygons, p, v_min, v_max)

    lin = hopf_ends(model, tables["hopf_curves"], v_min, v_max)
    both = lin + fold_ends(tables["fold_curves"], tables["codim2"], v_min, v_max)
    rows = []
    for kind, ends, safe in (("linear", lin, linear_safe), ("global", both, global_safe)):
        found = safe_intervals(ends, p_min, p_max, safe)
        for a, b in found:
            rows.append(dict(l=l, kind=kind, p_low=a.p, p_high=b.p, end_low=a.kind, end_high=b.kind, V_low=a.V, V_high=b.V))
        if not found:
            rows.append(
                dict(l=l, kind=kind, p_low=np.nan, p_high=np.nan, end_low="none", end_high="none", V_low=np.nan, V_high=np.nan)
            )
    return rows
