"""The nonlinear chart as polygons: the faces of the planar arrangement of the Hopf curves, the
fold-of-cycles curves and the window's edge.

Geometry is done in window units (V and l each scaled to [0, 1]) so that tolerances mean the
same on both axes; vertices are handed back in (V [m/s], l [m]). A face takes the linear
stability at an interior point (exact count of unstable root pairs) and its number of stable
cycles from the sections' labels sampled inside it, so the sections decide which side of a
fold curve is bistable and remain the cross-check (`agreement`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import nearest_points, polygonize, unary_union

from .hopf_curves import Window
from .kink_folds import FoldKind

EXTEND = 1e-3  # window units: open curve ends are pushed this far on, so that they cross the edge
CLOSED = 1e-9  # window units: a curve whose ends are this close is a loop
JOIN_DH = 0.15  # window units: a fold curve ending this close to a degenerate Hopf point is joined to it
EDGE_MARGIN = 1.5  # section samples nearer a face's edge than this many grid steps do not vote,
EDGE_MIN = 2e-3  # nor those nearer than this (window units): the curves' own tolerance against the sections
SLIVER = 1e-6  # window units²: a face this small with no section inside is a sliver of the geometry


@dataclass(frozen=True)
class Face:
    """One face: its polygon (window units), linear unstable root pairs, stable cycles (-1:
    no section crosses it), the section samples that voted and the share of them whose domain
    (or, without domains, stable cycles) agrees."""

    polygon: Polygon
    unstable_pairs: int
    stable_cycles: int
    samples: int
    agreement: float


@dataclass(frozen=True)
class Join:
    """A fold curve end (V, l) closed onto a Hopf curve at (V_hopf, l_hopf), next to a
    degenerate Hopf point; gap: the chord's length in window units; end: how the fold curve
    ended there ('small': its cycle vanished; 'end': the corrector found no fold)."""

    curve_id: int
    V: float
    l: float
    V_hopf: float
    l_hopf: float
    gap: float
    end: str


class Scale:
    """(V, l) ↔ window units."""

    def __init__(self, w: Window):
        self.w = w
        self.dv, self.dl = w.v_max - w.v_min, w.l_max - w.l_min

    def to_unit(self, V, l):
        return (np.asarray(V, float) - self.w.v_min) / self.dv, (np.asarray(l, float) - self.w.l_min) / self.dl

    def to_model(self, x, y):
        return self.w.v_min + np.asarray(x, float) * self.dv, self.w.l_min + np.asarray(y, float) * self.dl

    @property
    def area(self) -> float:
        return self.dv * self.dl


def _extended(xy: np.ndarray, start: bool, end: bool) -> np.ndarray:
    """The polyline with its first/last segment pushed on by EXTEND (open ends cross the edge)."""
    out = [xy]
    if start and len(xy) > 1:
        d = xy[0] - xy[1]
        out.insert(0, (xy[0] + EXTEND * d / max(np.linalg.norm(d), 1e-15))[None])
    if end and len(xy) > 1:
        d = xy[-1] - xy[-2]
        out.append((xy[-1] + EXTEND * d / max(np.linalg.norm(d), 1e-15))[None])
    return np.concatenate(out)


def hopf_lines(scale: Scale, hopf_curves) -> list[np.ndarray]:
    """Every Hopf curve as a polyline in window units (loops closed exactly, open ends extended)."""
    lines = []
    for _, c in hopf_curves.sort_values(["curve_id", "point"]).groupby("curve_id"):
        xy = np.column_stack(scale.to_unit(c["V"], c["l"]))
        if len(xy) < 2:
            continue
        if np.linalg.norm(xy[0] - xy[-1]) < CLOSED:
            xy[-1] = xy[0]
            lines.append(xy)
        else:
            lines.append(_extended(xy, True, True))
    return lines


def _insert_vertex(line: np.ndarray, q: np.ndarray) -> np.ndarray:
    """line with q inserted on its nearest segment (q lies on the line to rounding)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - q, axis=1)))
    return np.concatenate([line[: k + 1], q[None], line[k + 1 :]])


def fold_lines(scale: Scale, fold_curves, codim2, hopf: list[np.ndarray]):
    """(fold polylines in window units, joins, hopf lines with the join points as vertices).

    An end at the window's edge is extended across it; any other end (the fold cycle shrank,
    or the corrector stopped) is joined by a straight chord to the nearest point of the Hopf
    curves next to the nearest degenerate Hopf point, where the normal form says the fold
    curve ends."""
    dh = codim2[codim2["kind"] == "degenerate_hopf"]
    dh_xy = np.column_stack(scale.to_unit(dh["V"], dh["l"])) if len(dh) else np.zeros((0, 2))
    hopf = [h.copy() for h in hopf]
    lines, joins = [], []
    for cid, c in fold_curves.sort_values(["curve_id", "point"]).groupby("curve_id"):
        xy = np.column_stack(scale.to_unit(c["V"], c["l"]))
        kinds = c["kind"].to_numpy()
        ends = []
        for at_start in (True, False):
            p = xy[0] if at_start else xy[-1]
            kind = kinds[0] if at_start else kinds[-1]
            if kind == FoldKind.WINDOW or not len(dh_xy) or not hopf:
                ends.append((at_start, None))
                continue
            d = np.linalg.norm(dh_xy - p, axis=1)
            if d.min() > JOIN_DH:
                ends.append((at_start, None))
                continue
            target = Point(dh_xy[int(np.argmin(d))])
            k = int(np.argmin([LineString(h).distance(target) for h in hopf]))
            q = np.array(nearest_points(LineString(hopf[k]), target)[0].coords[0])
            hopf[k] = _insert_vertex(hopf[k], q)
            ends.append((at_start, q))
            V, l = scale.to_model(*p)
            Vq, lq = scale.to_model(*q)
            joins.append(Join(int(cid), float(V), float(l), float(Vq), float(lq), float(np.linalg.norm(q - p)), str(kind)))
        start_q, end_q = ends[0][1], ends[1][1]
        xy = _extended(xy, start_q is None, end_q is None)
        if start_q is not None:
            xy = np.vstack([start_q, xy])
        if end_q is not None:
            xy = np.vstack([xy, end_q])
        lines.append(xy)
    return lines, joins, hopf


def faces(lines: list[np.ndarray]) -> list[Polygon]:
    """The faces of the arrangement of the polylines and the unit square's edge inside it."""
    square = box(0, 0, 1, 1)
    noded = unary_union([LineString(xy) for xy in lines if len(xy) > 1] + [square.exterior])
    return [f for f in polygonize(noded) if square.contains(f.representative_point()) and f.area > 1e-14]


def label_faces(polys, scale: Scale, pair_count, sections, grid_step: float) -> list[Face]:
    """Faces with their linear unstable pairs and stable cycles: the majority of the section
    samples inside (sections: DataFrame V, l, stable_cycles, unstable_pairs, and domain if
    the agreement is to be on domains), those within EDGE_MARGIN grid steps (window units) or
    EDGE_MIN of the edge left out; a face without samples gets pair_count(V, l) at an interior point. A
    sliver (area below SLIVER, e.g. between a chord and the Hopf curve it closes onto) takes
    the labels of the neighbour it shares the most edge with."""
    sx, sy = scale.to_unit(sections["V"], sections["l"])
    cycles = sections["stable_cycles"].to_numpy()
    linear = sections["unstable_pairs"].to_numpy()
    names = sections["domain"].to_numpy() if "domain" in sections else None
    out = []
    for f in polys:
        idx = np.flatnonzero(shapely.contains_xy(f, sx, sy))
        if len(idx):
            idx = _away_from_edge(f, sx, sy, idx, max(EDGE_MARGIN * grid_step, EDGE_MIN))
        if len(idx):
            pairs, n = _majority(linear[idx]), _majority(cycles[idx])
            agree = names[idx] == domain_name(pairs, n) if names is not None else (cycles[idx] == n) & (linear[idx] == pairs)
            out.append(Face(f, pairs, n, len(idx), float(np.mean(agree))))
        else:
            rp = f.representative_point()
            V, l = scale.to_model(rp.x, rp.y)
            out.append(Face(f, int(pair_count(float(V), float(l))), -1, 0, float("nan")))
    for k, face in enumerate(out):
        if face.stable_cycles < 0 and face.polygon.area < SLIVER:
            shared = [(face.polygon.boundary.intersection(g.polygon.boundary).length, j) for j, g in enumerate(out) if j != k]
            best = out[max(shared)[1]] if shared else None
            if best is not None and best.stable_cycles >= 0:
                out[k] = Face(face.polygon, best.unstable_pairs, best.stable_cycles, 0, float("nan"))
    return out


def _away_from_edge(f: Polygon, sx, sy, idx, margin: float):
    """Of the samples idx inside f, those further than margin from its edge (all of them if
    none is). Inside f shrunk by 1.01 margin they are (the buffer's arcs are chords, within
    0.5 % of the radius); the exact distance only for the rest, the band along the edge."""
    sure = shapely.contains_xy(f.buffer(-1.01 * margin), sx[idx], sy[idx])
    far = sure.copy()
    band = np.flatnonzero(~sure)
    if len(band):
        far[band] = shapely.distance(f.boundary, shapely.points(sx[idx[band]], sy[idx[band]])) > margin
    return idx[far] if far.any() else idx


def _majority(values) -> int:
    v, c = np.unique(values, return_counts=True)
    return int(v[np.argmax(c)])


def domain_of(unstable_pairs, stable_cycles):
    """The nonlinear chart's domain names from the counts of unstable root pairs of the
    straight motion and of stable cycles (arrays or scalars): stable, bistable, unstable,
    two_stable_cycles; 'unlabelled' where stable_cycles < 0 (a face no section crosses)."""
    lin_stable = np.asarray(unstable_pairs) == 0
    cycles = np.asarray(stable_cycles)
    named = np.where(
        lin_stable, np.where(cycles > 0, "bistable", "stable"), np.where(cycles >= 2, "two_stable_cycles", "unstable")
    )
    return np.where(cycles < 0, "unlabelled", named)


def domain_name(unstable_pairs: int, stable_cycles: int) -> str:
    """`domain_of` of one face."""
    return str(domain_of(unstable_pairs, stable_cycles))


def merged(labelled: list[Face]) -> list[tuple[str, Polygon]]:
    """(domain, polygon) with the faces of one domain that share an edge merged."""
    out = []
    by_domain: dict[str, list[Polygon]] = {}
    for f in labelled:
        by_domain.setdefault(domain_name(f.unstable_pairs, f.stable_cycles), []).append(f.polygon)
    for name, polys in by_domain.items():
        geom = unary_union(polys)
        out += [(name, g) for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > 0]
    return out


def sample(labelled: list[Face], x: np.ndarray, y: np.ndarray):
    """(unstable_pairs, stable_cycles) at points (window units): of the face that covers each
    (boundary points: the first face touching them); -1 where none does."""
    pairs, cycles = np.full(x.shape, -1), np.full(x.shape, -1)
    left = np.ones(x.shape, bool)
    for f in labelled:
        hit = left & shapely.intersects_xy(f.polygon, x, y)
        pairs[hit], cycles[hit] = f.unstable_pairs, f.stable_cycles
        left &= ~hit
    return pairs, cycles
