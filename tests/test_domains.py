"""The nonlinear chart as polygons: the arrangement of synthetic curves against exact areas,
and on paper-damped the polygons against the sections that label them."""

import numpy as np
import pandas as pd
import pytest

from shimmy_cli.model import arrangement as dm
from shimmy_cli.model.hopf_curves import Window

WINDOW = Window(0.0, 1.0, 0.0, 1.0)


def _hopf_V(l):
    return 0.5 + 0.2 * l  # a Hopf curve across the window: unstable to its right


def _fold_V(l):
    return _hopf_V(l) - 0.2 * (l - 0.25)  # meets the Hopf curve at l = 0.25 (the degenerate Hopf point)


def _synthetic(fold_end_l):
    l = np.linspace(-0.05, 1.05, 23)  # runs beyond the window, as traced Hopf curves do
    hopf = pd.DataFrame(dict(curve_id=0, point=np.arange(l.size), V=_hopf_V(l), l=l))
    lf = np.linspace(1.0, fold_end_l, 17)
    kinds = ["window"] + ["fold"] * 15 + ["small"]
    folds = pd.DataFrame(dict(curve_id=0, point=np.arange(lf.size), V=_fold_V(lf), l=lf, kind=kinds))
    codim2 = pd.DataFrame(dict(kind=["degenerate_hopf"], V=[_hopf_V(0.25)], l=[0.25]))
    return hopf, folds, codim2


def _sections(levels, n_v=401):
    """Section samples: a stable cycle between the fold and the Hopf curve and beyond it."""
    V, l = np.meshgrid(np.linspace(0, 1, n_v), levels)
    V, l = V.ravel(), l.ravel()
    cycles = ((V > _fold_V(l)) & (l > 0.25)) | (V > _hopf_V(l))
    return pd.DataFrame(dict(V=V, l=l, stable_cycles=cycles.astype(int), unstable_pairs=(V > _hopf_V(l)).astype(int)))


def _chart(fold_end_l, levels=(0.1, 0.5, 0.9)):
    scale = dm.Scale(WINDOW)
    hopf, folds, codim2 = _synthetic(fold_end_l)
    lines = dm.hopf_lines(scale, hopf)
    fold_lines, joins, lines = dm.fold_lines(scale, folds, codim2, lines)
    faces = dm.faces(lines + fold_lines)
    labelled = dm.label_faces(faces, scale, lambda V, l: int(V > _hopf_V(l)), _sections(levels), 1 / 400)
    return labelled, joins


def test_faces_of_a_fold_curve_ending_on_a_hopf_curve_have_the_exact_areas():
    labelled, joins = _chart(0.25 + 1e-9)
    areas = {name: poly.area for name, poly in dm.merged(labelled)}
    assert areas["bistable"] == pytest.approx(0.1 * 0.75**2, rel=1e-9)  # ∫ 0.2 (l - 1/4) dl over [1/4, 1]
    assert areas["unstable"] == pytest.approx(1 - 0.6, rel=1e-9)  # ∫ 1 - V_hopf dl
    assert areas["stable"] == pytest.approx(1 - 0.4 - 0.05625, rel=1e-9)
    assert len(joins) == 1 and joins[0].gap < 1e-6
    assert all(f.agreement == 1.0 for f in labelled)  # every section sample inside agrees


def test_a_fold_curve_that_stops_short_is_closed_by_a_chord_onto_its_degenerate_hopf_point():
    labelled, joins = _chart(0.3)  # the corrector stopped 0.05 short
    (join,) = joins
    assert (join.V_hopf, join.l_hopf) == pytest.approx((_hopf_V(0.25), 0.25), abs=1e-12)
    assert join.gap == pytest.approx(abs(0.3 - 0.25), rel=1e-9)  # V_fold(0.3) = V_hopf(0.25): straight down
    areas = {name: poly.area for name, poly in dm.merged(labelled)}
    assert areas["bistable"] == pytest.approx(0.05625, rel=1e-9)  # the chord lies on the (straight) fold curve


def test_a_region_no_section_crosses_is_unlabelled_and_sampling_follows_the_faces():
    labelled, _ = _chart(0.25 + 1e-9, levels=(0.1, 0.2))  # no section above l = 0.25: the bistable face has no vote
    names = {dm.domain_name(f.unstable_pairs, f.stable_cycles) for f in labelled}
    assert "unlabelled" in names and "bistable" not in names
    labelled, _ = _chart(0.25 + 1e-9)
    x, y = np.meshgrid(np.linspace(0.003, 0.997, 61), np.linspace(0.003, 0.997, 57))
    x, y = x.ravel(), y.ravel()
    pairs, cycles = dm.sample(labelled, x, y)
    expect_pairs = (x > _hopf_V(y)).astype(int)
    expect_cycles = (((x > _fold_V(y)) & (y > 0.25)) | (x > _hopf_V(y))).astype(int)
    assert (pairs == expect_pairs).all() and (cycles == expect_cycles).all()


@pytest.fixture(scope="module")
def damped_domains(damped, damped_fold_curves, damped_window_hopf_curves):
    """The curve-based chart of paper-damped in V ∈ [0.3, 1.6] m/s, l ∈ [0.1, 0.3] m from
    three sections (0.15, 0.2, 0.25 m)."""
    from shimmy_cli.analysis import domains as domains_stage
    from shimmy_cli.analysis import labels as label_stage
    from shimmy_cli.config import domain_settings, label_settings
    from shimmy_cli.executor import Executor
    from shimmy_cli.stages import floquet as floquet_stage

    p = damped.model
    s, branches, orbits, _, folds, _ = damped_fold_curves
    ex = Executor(jobs=2, progress=False)
    floquet = floquet_stage.compute_floquet(p, branches, orbits, s.intervals, s.degree, ex)
    ls = label_settings(damped)
    _, sections, _ = label_stage.compute_labels(p, s.caster_lengths, branches, orbits, floquet, ls, (s.v_min, s.v_max), ex)
    curves = damped_window_hopf_curves
    window = Window(0.3, 1.6, 0.1, 0.3)
    out = domains_stage.compute_domains(
        p, curves["hopf_curves"], curves["codim2"], folds, sections, window, domain_settings(damped), ls.n_v
    )
    return out, sections


def _polygons(domains):
    """{domain: [shapely polygons]} rebuilt from domains.parquet's vertex rows."""
    from shapely.geometry import Polygon

    out = {}
    for _, poly in domains.groupby("polygon_id"):
        rings = [r.sort_values("vertex")[["V", "l"]].to_numpy() for _, r in poly.groupby("ring")]
        out.setdefault(poly["domain"].iat[0], []).append(Polygon(rings[0], rings[1:]))
    return out


def _spans(polys, l, v_min=0.3, v_max=1.6):
    """Sorted (V_lo, V_hi) where the horizontal line at l crosses the polygons."""
    from shapely.geometry import LineString

    line = LineString([(v_min, l), (v_max, l)])
    spans = []
    for poly in polys:
        cut = poly.intersection(line)
        for g in getattr(cut, "geoms", [cut]):
            if g.length > 0:
                x = np.asarray(g.coords)[:, 0]
                spans.append((float(x.min()), float(x.max())))
    return sorted(spans)


@pytest.mark.parametrize("l", [0.1375, 0.175, 0.2625])
def test_the_unstable_polygons_are_bounded_by_the_exact_hopf_speeds(damped, damped_domains, l):
    """Between the sections: the unstable domain's edges are the exact D(iω) = 0 crossings
    (`linear.exact_boundaries`, a phase scan at this l: no curve, no polygon) within 1e-4."""
    from shimmy_cli.model import linear

    out, _ = damped_domains
    exact = [V for V, _ in linear.exact_boundaries(damped.model, l, 0.3, 1.6)]
    edges = [V for span in _spans(_polygons(out["domains"])["unstable"], l) for V in span]
    assert len(edges) == len(exact) and np.allclose(edges, exact, rtol=1e-4, atol=0), (edges, exact)


def test_the_bistable_polygon_begins_where_the_simulator_stops_coming_to_rest(damped, damped_domains):
    """At l = 0.175 m (no section): kicked hard, the wheel comes to rest 0.5 % below the
    bistable polygon's left edge and keeps shimmying 0.5 % above it; its right edge is the
    subcritical Hopf speed."""
    from shimmy_cli.model import linear
    from shimmy_cli.model import simulate as sim

    p, l = damped.model, 0.175
    out, _ = damped_domains
    (lo, hi), *_ = _spans(_polygons(out["domains"])["bistable"], l)
    assert hi == pytest.approx(min(V for V, _ in linear.exact_boundaries(p, l, 0.3, 1.6)), rel=1e-4)
    below = sim.simulate(p, lo * 0.995, l, t_end=40.0, psi0=0.03)
    above = sim.simulate(p, lo * 1.005, l, t_end=40.0, psi0=0.03)
    assert sim.classify(below.t, below.psi, 0.03) == "rest"
    assert sim.classify(above.t, above.psi, 0.03) == "cycle"


def test_every_face_is_labelled_and_the_sections_agree_with_it(damped_domains):
    """Each face has section samples inside and all of them (away from its edges) carry the
    face's domain; the sampled chart equals the sections' chart at the sections' speeds,
    except within a grid step of a boundary; the areas are the polygons' (shoelace here)."""
    out, sections = damped_domains
    faces = out["domain_faces"]
    big = faces[faces["area"] > 1e-6]
    assert (big["samples"] > 0).all() and (big["agreement"] == 1.0).all()
    assert set(out["domains"]["domain"]) == {"stable", "unstable", "bistable"}
    x, y = out["domains"]["V"].to_numpy(), out["domains"]["l"].to_numpy()
    for name, row in out["domain_areas"].set_index("domain").iterrows():
        area = 0.0
        for _, poly in out["domains"][out["domains"]["domain"] == name].groupby(["polygon_id", "ring"]):
            xs, ys = poly.sort_values("vertex")[["V", "l"]].to_numpy().T
            signed = 0.5 * np.sum(xs[:-1] * ys[1:] - xs[1:] * ys[:-1])
            area += abs(signed) if poly["ring"].iat[0] == 0 else -abs(signed)
        assert area == pytest.approx(row["area"], rel=1e-9, abs=1e-12), name
    assert x.min() >= 0.3 - 1e-12 and y.max() <= 0.3 + 1e-12
    import shapely

    polys = _polygons(out["domains"])
    dv = np.diff(np.sort(sections["V"].unique())).max()
    V, l = sections["V"].to_numpy(), sections["l"].to_numpy()
    near_edge = np.zeros(V.size, bool)
    found = np.full(V.size, "", dtype=object)
    for name, ps in polys.items():
        for poly in ps:
            near_edge |= shapely.distance(poly.boundary, shapely.points(V, l)) < 2 * dv
            found[shapely.contains_xy(poly, V, l)] = name
    keep = ~near_edge
    assert keep.sum() > 0.95 * V.size
    assert (found[keep] == sections["domain"].to_numpy()[keep]).all()
    chart = out["nonlinear_chart"]
    assert list(chart.columns) == ["V", "l", "domain", "stable_cycles", "unstable_pairs"]
    assert set(chart["domain"]) == {"stable", "unstable", "bistable"}


def test_a_bad_domains_table_is_refused_before_any_work(damped, tmp_path):
    from typer.testing import CliRunner

    from shimmy_cli.cli import app

    cfg = tmp_path / "bad.toml"
    cfg.write_text(damped.path.read_text() + "\n[domains]\nn_v = 1\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["curves", "--config", str(cfg), "--out", str(out), "--quiet"])
    assert result.exit_code == 2 and "[domains] n_v = 1" in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_samples_away_from_a_face_edge_are_those_the_exact_distance_keeps():
    """The shrunk-face shortcut keeps exactly the samples the point-by-point distance keeps,
    on a face with convex and reflex corners and curved edges."""
    import shapely
    from shapely.geometry import Point

    face = (
        Point(0.5, 0.5)
        .buffer(0.3, quad_segs=64)
        .difference(Point(0.7, 0.5).buffer(0.15))
        .difference(shapely.box(0.2, 0.2, 0.35, 0.35))
    )
    rng = np.random.default_rng(1)
    sx, sy = rng.random(40000), rng.random(40000)
    inside = np.flatnonzero(shapely.contains_xy(face, sx, sy))
    for margin in (1e-3, 0.01, 0.05):
        exact = inside[shapely.distance(face.boundary, shapely.points(sx[inside], sy[inside])) > margin]
        assert np.array_equal(dm._away_from_edge(face, sx, sy, inside, margin), exact)
