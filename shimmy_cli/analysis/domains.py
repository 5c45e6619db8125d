"""The nonlinear stability chart from the curves: the domains (stable, unstable, bistable,
two_stable_cycles) are the faces of the arrangement of the Hopf curves, the fold curves and the
window (`model.arrangement`): each face's linear stability from the exact root count at an
interior point, its stable cycles from the sections' labels inside it (the sections decide
which side of a fold curve is bistable, and every sample of theirs inside a face is a
cross-check). A fold curve that stops before its degenerate Hopf point is closed onto the Hopf
curve there by a chord (the fold joins).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from shapely.geometry import box

from ..config import DomainSettings
from ..model import arrangement as dm
from ..model import linear
from ..model.hopf_curves import Window
from .labels import CHART_COLUMNS, DOMAINS, domain_areas

DOMAIN_COLUMNS = ["domain", "polygon_id", "ring", "vertex", "V", "l"]
AREA_COLUMNS = ["domain", "area", "area_span", "area_sections", "rel_difference"]
FACE_COLUMNS = ["face_id", "domain", "V", "l", "unstable_pairs", "stable_cycles", "samples", "agreement", "area"]
JOIN_COLUMNS = ["curve_id", "V", "l", "V_hopf", "l_hopf", "gap", "end"]


def _vertex_rows(named, scale: dm.Scale) -> pd.DataFrame:
    rows = []
    for pid, (name, poly) in enumerate(named):
        for ring, coords in enumerate([poly.exterior, *poly.interiors]):
            xy = np.asarray(coords.coords)
            V, l = scale.to_model(xy[:, 0], xy[:, 1])
            rows.append(pd.DataFrame(dict(domain=name, polygon_id=pid, ring=ring, vertex=np.arange(len(xy)), V=V, l=l)))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=DOMAIN_COLUMNS)


def _areas(named, scale: dm.Scale, sections: pd.DataFrame) -> pd.DataFrame:
    """Per domain: polygon area [m/s · m] in the window and over the sections' span of l, and the
    sections' own (trapezoid over the sections of each domain's speed width)."""
    ls = np.sort(sections["l"].unique())
    span = box(0, float(scale.to_unit(0, ls[0])[1]), 1, float(scale.to_unit(0, ls[-1])[1])) if len(ls) > 1 else None
    by_sections = domain_areas(sections)
    rows = []
    present = {n for n, _ in named}
    for name in (*DOMAINS, *(["unlabelled"] if "unlabelled" in present else [])):
        polys = [g for n, g in named if n == name]
        area = sum(g.area for g in polys) * scale.area
        area_span = sum(g.intersection(span).area for g in polys) * scale.area if span is not None else np.nan
        ref = by_sections.get(name, 0.0)
        rel = area_span / ref - 1 if ref > 0 else (0.0 if area_span == 0 else np.nan)
        rows.append(dict(domain=name, area=area, area_span=area_span, area_sections=ref, rel_difference=rel))
    return pd.DataFrame(rows, columns=AREA_COLUMNS)


def compute_domains(p, hopf_curves, codim2, fold_curves, sections, window: Window, s: DomainSettings, n_v_sections: int):
    """{domains, nonlinear_chart, domain_areas, domain_faces, fold_joins} DataFrames. Pure.
    sections: the label stage's section chart; n_v_sections: its speeds per section."""
    scale = dm.Scale(window)
    hopf = dm.hopf_lines(scale, hopf_curves)
    folds, joins, hopf = dm.fold_lines(scale, fold_curves, codim2, hopf)
    polys = dm.faces(hopf + folds)
    in_window = sections[(sections["V"] >= window.v_min) & (sections["V"] <= window.v_max)]
    in_window = in_window[(in_window["l"] >= window.l_min - 1e-12) & (in_window["l"] <= window.l_max + 1e-12)]
    grid_step = 1.0 / max(n_v_sections - 1, 1)

    def pairs(V, l):
        return int(linear.unstable_pair_counts(p, l, [V])[0])

    labelled = dm.label_faces(polys, scale, pairs, in_window, grid_step)
    named = dm.merged(labelled)
    x, y = np.meshgrid(np.linspace(0, 1, s.n_v), np.linspace(0, 1, s.n_l))
    unstable, cycles = dm.sample(labelled, x.ravel(), y.ravel())
    V, l = scale.to_model(x.ravel(), y.ravel())
    chart = pd.DataFrame(
        dict(
            V=V,
            l=l,
            domain=dm.domain_of(unstable, cycles),
            stable_cycles=cycles,
            unstable_pairs=unstable,
        ),
        columns=CHART_COLUMNS,
    )
    face_rows = []
    for k, f in enumerate(labelled):
        rp = f.polygon.representative_point()
        Vf, lf = scale.to_model(rp.x, rp.y)
        face_rows.append(
            dict(
                face_id=k,
                domain=dm.domain_name(f.unstable_pairs, f.stable_cycles),
                V=float(Vf),
                l=float(lf),
                unstable_pairs=f.unstable_pairs,
                stable_cycles=f.stable_cycles,
                samples=f.samples,
                agreement=f.agreement,
                area=f.polygon.area * scale.area,
            )
        )
    return {
        "domains": _vertex_rows(named, scale),
        "nonlinear_chart": chart,
        "domain_areas": _areas(named, scale, in_window),
        "domain_faces": pd.DataFrame(face_rows, columns=FACE_COLUMNS),
        "fold_joins": pd.DataFrame([vars(j) for j in joins], columns=JOIN_COLUMNS),
    }
