"""Figures. Every number drawn comes from a stage's DataFrame; nothing is typed in here."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, PathPatch  # noqa: E402
from matplotlib.path import Path as MPath  # noqa: E402

from .analysis.branches import BranchKind  # noqa: E402
from .model.interface import neutral_line  # noqa: E402
from .model.kink_folds import FoldKind  # noqa: E402
from .model.plane import ParameterPlane, axis_label, axis_symbol_unit  # noqa: E402

STABLE_COLOUR, UNSTABLE_COLOUR = "#ffffff", "#e8908a"


def _neutral_line(params) -> list:
    """The legend handle of the model's neutral line (the brush's l = a, where no delayed torque
    acts; drawn in the (V, l) plane only)."""
    if isinstance(params, ParameterPlane) or neutral_line(params) is None:
        return []
    l, name = neutral_line(params)
    return [Line2D([], [], color="k", ls="--", lw=0.8, label=f"l = {name} = {l:g} m")]


def _second_axis(ax, params, lo=-np.inf, hi=np.inf):
    """The second axis' label (caster length, or a plane's parameter with its unit) and, in
    the (V, l) plane, the model's neutral line (l = a for the brush) where it lies within [lo, hi]."""
    ax.set_ylabel(axis_label(params))
    line = None if isinstance(params, ParameterPlane) else neutral_line(params)
    if line is not None and lo <= line[0] <= hi:
        ax.axhline(neutral_line(params)[0], color="k", ls="--", lw=0.8)


PLANE_FIGSIZE = (9.6, 4.8)  # a (V, l) figure: the axes and, right of them, the legend


def _legend_outside(ax, handles):
    """The legend right of the axes, never over the data."""
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False, borderaxespad=0.0)


def _signed_growth(chart):
    """(V, l, the growth rate signed by the stability flags [1/s] on the grid l × V, and the
    rows that are neutral throughout): its zero contour is the regions' boundary, interpolated
    between grid points (a curve, not the grid's cells)."""
    V = np.sort(chart["V"].unique())
    ls = np.sort(chart["l"].unique())
    stable = chart.pivot(index="l", columns="V", values="stable").loc[ls, V].to_numpy().astype(bool)
    growth = chart.pivot(index="l", columns="V", values="growth_rate").loc[ls, V].to_numpy()
    neutral_rows = np.all(np.abs(growth) < 1e-9, axis=1)
    return V, ls, np.where(stable, -1.0, 1.0) * np.maximum(np.abs(growth), 1e-300), neutral_rows


def _chart_axes(chart, params, title, alpha=1.0, grid=None):
    """A (V, l) figure with the linear chart's stable/unstable regions and the line l = a;
    grid: the chart's `_signed_growth`, where the caller has it already."""
    V, ls, signed, _ = grid or _signed_growth(chart)
    fig, ax = plt.subplots(figsize=PLANE_FIGSIZE)
    ax.contourf(V, ls, signed, levels=[-np.inf, 0.0, np.inf], colors=[STABLE_COLOUR, UNSTABLE_COLOUR], alpha=alpha)
    _second_axis(ax, params)
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_xlim(V[0], V[-1])
    ax.set_ylim(ls[0], ls[-1])
    ax.set_title(title)
    return fig, ax


LOSES, REGAINS, ALONG = "#b2182b", "#2166ac", "0.25"  # boundary colours (see `_boundary_lines`)


def _boundary_lines(ax, grid) -> bool:
    """The regions' boundary (the zero contour of the signed growth rate, the very edge the
    regions are filled to: unbroken along flat edges and round tips), each piece coloured by
    the direction of the crossing as V grows (the sign of the rate's V-derivative there), or
    dark grey where the boundary runs within ~15° of the V axis in the figure (crossed as the
    second coordinate varies, hardly at fixed l). Rows neutral throughout (l = a without
    damping) are left to the dashed line l = a. Whether a grey piece was drawn."""
    from contourpy import contour_generator
    from matplotlib.collections import LineCollection

    V, ls, signed, neutral_rows = grid  # `_signed_growth` of the chart
    if V.size < 2 or ls.size < 2:
        return False
    field = np.where(neutral_rows[:, None], np.nan, signed)
    # derivatives in the figure's proportions: each axis' range counts as one
    d_dv, d_dl = np.gradient(np.nan_to_num(field), V, ls, axis=(1, 0))
    d_dv, d_dl = d_dv * np.ptp(V), d_dl * np.ptp(ls)
    segments, colours = [], []
    for path in contour_generator(V, ls, np.ma.masked_invalid(field)).lines(0.0):
        if len(path) < 2:
            continue
        mid = 0.5 * (path[1:] + path[:-1])
        j = np.clip(np.searchsorted(V, mid[:, 0]), 1, V.size - 1)
        i = np.clip(np.searchsorted(ls, mid[:, 1]), 1, ls.size - 1)
        along_v, across = (0.25 * (d[i, j] + d[i - 1, j] + d[i, j - 1] + d[i - 1, j - 1]) for d in (d_dv, d_dl))
        colour = np.where(along_v >= 0, LOSES, REGAINS)
        colours.extend(np.where(np.abs(along_v) < 0.27 * np.abs(across), ALONG, colour))
        segments.extend(np.stack([path[:-1], path[1:]], axis=1))
    if segments:
        ax.add_collection(LineCollection(segments, colors=colours, linewidths=1.2, capstyle="round"))
    return ALONG in colours


def chart_figure(chart, params, title=""):
    """Stable/unstable regions over (V, l), their boundary coloured by the crossing's direction,
    and the line l = a."""
    grid = _signed_growth(chart)
    fig, ax = _chart_axes(chart, params, title, grid=grid)
    flat = _boundary_lines(ax, grid)
    symbol = axis_symbol_unit(params)[0]
    handles = [
        Patch(facecolor=STABLE_COLOUR, edgecolor="0.5", label="stable"),
        Patch(facecolor=UNSTABLE_COLOUR, edgecolor="0.5", label="unstable"),
        Line2D([], [], color=LOSES, label="boundary: loses stability as V grows"),
        Line2D([], [], color=REGAINS, label="boundary: regains stability as V grows"),
        *([Line2D([], [], color=ALONG, label=f"boundary along V: crossed as {symbol} varies")] if flat else []),
        *_neutral_line(params),
    ]
    _legend_outside(ax, handles)
    fig.tight_layout()
    return fig


def simulation_figure(series, patch, params, settings, summary):
    """ψ(t) of a run and the contact patch at its end (sticking and sliding tips, limits)."""
    from .model.contact import sliding_limit

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw=dict(width_ratios=[2, 1]))
    ax1.plot(series["t"], series["psi"], lw=0.8, color="k")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("yaw angle ψ [rad]")
    ax1.set_title(
        f"V = {settings.speed:g} m/s, l = {settings.caster_length:g} m, ψ(0) = {settings.psi0:g} rad: "
        f"{summary['outcome']}, late amplitude {summary['late_amplitude']:.3g} rad",
        fontsize=9,
    )
    x = np.linspace(-params.a, params.a, 200)
    # the model's own limit on what its snapshot holds (the tread's deflection), else the brush's
    lim = params.sliding_limit(x) if hasattr(params, "sliding_limit") else sliding_limit(params, x)
    ax2.plot(x * 1e3, lim * 1e3, "k--", lw=0.8, label="sliding limits s±")
    ax2.plot(x * 1e3, -lim * 1e3, "k--", lw=0.8)
    stick = patch[~patch["sliding"]]
    slide = patch[patch["sliding"]]
    ax2.plot(stick["x"] * 1e3, stick["q"] * 1e3, ".", color="#1a9850", ms=3, label="sticking")
    ax2.plot(slide["x"] * 1e3, slide["q"] * 1e3, ".", color="#d73027", ms=3, label="sliding")
    ax2.set_xlabel("x [mm]")
    ax2.set_ylabel(getattr(params, "deformation_label", "lateral deformation q [mm]"))
    ax2.set_title(f"contact patch at t = {series['t'].iloc[-1]:.3g} s", fontsize=9)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    return fig


def treadmill_figure(steps, summary, settings):
    """Late amplitude against belt speed, up and down sweeps, one line per caster length."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (l, part) in enumerate(steps.groupby("l")):
        for run, one in part.groupby("run") if "run" in part else [(0, part)]:
            for sweep, style in (("up", "-o"), ("down", "--s")):
                sw = one[one["sweep"] == sweep]
                label = f"l = {l:g} m, speed {sweep}" if run == 0 else None
                ax.plot(sw["V"], sw["amplitude"], style, color=f"C{i}", ms=3, lw=1, label=label)
    ax.axhline(settings.threshold, color="0.5", lw=0.8, ls=":", label="shimmy threshold")
    ax.set_yscale("log")
    ax.set_xlabel("belt speed V [m/s]")
    ax.set_ylabel("late amplitude of ψ [rad]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


CRITICALITY_STYLE = {
    "sub": ("#d73027", "subcritical (δ > 0): bistable side"),
    "super": ("#4575b4", "supercritical (δ < 0)"),
    "neutral": ("0.4", "neutral"),
    "unknown": ("#984ea3", "criticality unknown (no sliding model)"),
}


def hopf_figure(chart, hopf, params, title=""):
    """The linear chart with its boundary points coloured by the criticality of the Hopf bifurcation."""
    fig, ax = _chart_axes(chart, params, title, alpha=0.6)
    handles = []
    for kind, (colour, label) in CRITICALITY_STYLE.items():
        part = hopf[hopf["criticality"] == kind]
        if kind == "unknown" and not len(part):
            continue
        ax.plot(part["V"], part["l"], "o", color=colour, ms=2.2, ls="none")
        handles.append(Line2D([], [], marker="o", color=colour, ls="none", label=f"{label}: {len(part)}"))
    _legend_outside(ax, handles)
    fig.tight_layout()
    return fig


CODIM2_STYLE = {
    "degenerate_hopf": ("D", "#1a9850", "degenerate Hopf (δ = 0)"),
    "hopf_hopf": ("s", "k", "Hopf-Hopf (two pairs on the axis)"),
    "neutral_line": ("^", "#7570b3", "on the neutral line (l = a for the brush)"),
}


def _criticality_runs(curve):
    """Stretches of one curve with the same criticality, each sharing its end point with the
    next. A neutral stretch of one or two points between others is where δ changes sign (the
    degenerate Hopf point, marked on its own): it goes with the stretch before it."""
    kinds = curve["criticality"].to_numpy().copy()
    neutral = kinds == "neutral"
    for i in np.flatnonzero(neutral):
        lone = neutral[max(i - 2, 0) : i + 3].sum() <= 2
        if lone and 0 < i < len(kinds) - 1:
            kinds[i] = kinds[i - 1]
    start = 0
    for i in range(1, len(kinds) + 1):
        if i == len(kinds) or kinds[i] != kinds[start]:
            yield kinds[start], curve.iloc[start : min(i + 1, len(kinds))]
            start = i


FOLD_STYLE = dict(color="#1b7837", lw=1.6, ls=(0, (5, 2)))


def _draw_curves(ax, curves, codim2, folds):
    """Hopf curves coloured by criticality, fold curves with their switches, codim-2 points;
    returns the legend handles."""
    present = set()
    for _, curve in curves.groupby("curve_id"):
        for kind, run in _criticality_runs(curve.sort_values("point")):
            ax.plot(run["V"], run["l"], color=CRITICALITY_STYLE[kind][0], lw=1.3)
            if _visible(ax, run["V"], run["l"]):
                present.add(kind)
    handles = [
        Line2D([], [], color=c, lw=1.3, label=f"Hopf curve, {label}")
        for k, (c, label) in CRITICALITY_STYLE.items()
        if k in present
    ]
    if folds is not None and len(folds):
        for _, fold in folds.groupby("curve_id"):
            ax.plot(fold["V"], fold["l"], **FOLD_STYLE)
        switch = folds[folds["kind"] == FoldKind.SWITCH]
        ax.plot(switch["V"], switch["l"], "x", color=FOLD_STYLE["color"], ms=7, mew=1.5, ls="none")
        handles.append(Line2D([], [], **FOLD_STYLE, label="fold of cycles: bistable side begins"))
        if len(switch):
            text = "fold of cycles changes from a corner to a smooth turn"
            handles.append(Line2D([], [], marker="x", color=FOLD_STYLE["color"], ls="none", label=text))
    for kind, (marker, colour, label) in CODIM2_STYLE.items():
        part = codim2[codim2["kind"] == kind]
        if len(part):
            face = colour if kind == "degenerate_hopf" else "none"
            # the hollow marks larger, drawn after: one at a degenerate Hopf point (on the neutral
            # line δ = 0 too) shows around its diamond
            ax.plot(part["V"], part["l"], marker, color=colour, ms=5 if face != "none" else 8, mfc=face, ls="none")
            handles.append(Line2D([], [], marker=marker, color=colour, mfc=face, ls="none", label=label))
    return handles


def _visible(ax, x, y, fraction=0.01) -> bool:
    """Whether the part of a polyline inside the axes' limits (set by the caller, else those of
    the data so far) spans at least `fraction` of them: a stretch too short to see, or outside
    the window, gets no legend entry."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    inside = (x >= min(x0, x1)) & (x <= max(x0, x1)) & (y >= min(y0, y1)) & (y <= max(y0, y1))
    x, y = x[inside], y[inside]
    if x.size < 2:
        return False
    return bool(np.ptp(x) / max(abs(x1 - x0), 1e-300) >= fraction or np.ptp(y) / max(abs(y1 - y0), 1e-300) >= fraction)


def curves_figure(curves, codim2, folds, chart, params, title=""):
    """The Hopf curves over the linear chart, coloured by criticality, with codimension-two
    points; with `folds` (fold_curves rows) the fold-of-cycles curves too, and their switches."""
    fig, ax = _chart_axes(chart, params, title, alpha=0.5)
    handles = _draw_curves(ax, curves, codim2, folds)
    handles += _neutral_line(params)
    _legend_outside(ax, handles)
    fig.tight_layout()
    return fig


UNLABELLED_STYLE = ("#bdbdbd", "no section crosses it: unlabelled")
JOIN_STYLE = dict(color=FOLD_STYLE["color"], lw=1.2, ls=(0, (1, 1.5)))


def _domain_patch(polygon, colour):
    """A filled patch of one polygon (rows of domains.parquet: ring 0 the outline, then holes)."""
    verts, codes = [], []
    for _, ring in polygon.groupby("ring"):
        xy = ring.sort_values("vertex")[["V", "l"]].to_numpy()
        verts += list(xy)
        codes += [MPath.MOVETO] + [MPath.LINETO] * (len(xy) - 2) + [MPath.CLOSEPOLY]
    return PathPatch(MPath(verts, codes), facecolor=colour, edgecolor=colour, lw=0.3)


def domains_figure(domains, curves, codim2, folds, joins, sections, window, params, title=""):
    """The nonlinear chart from the curves (seed Figs. 8c, 9c as regions bounded by curves):
    the domains' polygons filled, the Hopf and fold curves over them, chords that close a fold
    curve onto its degenerate Hopf point dotted, the section lengths ticked on the right."""
    fig, ax = plt.subplots(figsize=PLANE_FIGSIZE)
    ax.set_xlim(window.v_min, window.v_max)
    ax.set_ylim(window.l_min, window.l_max)
    styles = DOMAIN_STYLE | {"unlabelled": UNLABELLED_STYLE}
    for _, polygon in domains.groupby("polygon_id"):
        ax.add_patch(_domain_patch(polygon, styles[polygon["domain"].iat[0]][0]))
    handles = [
        Patch(facecolor=styles[n][0], edgecolor="0.5", label=styles[n][1]) for n in styles if (domains["domain"] == n).any()
    ]
    inside = codim2["V"].between(window.v_min, window.v_max) & codim2["l"].between(window.l_min, window.l_max)
    handles += _draw_curves(ax, curves, codim2[inside], folds)
    seen_join = False
    for j in joins.itertuples():
        ax.plot([j.V, j.V_hopf], [j.l, j.l_hopf], **JOIN_STYLE)
        seen_join |= _visible(ax, [j.V, j.V_hopf], [j.l, j.l_hopf])
    if seen_join:
        handles.append(Line2D([], [], **JOIN_STYLE, label="fold curve closed onto its degenerate Hopf point"))
    section = dict(color="0.55", lw=0.5, ls=(0, (1, 3)), zorder=1.5)
    for l in np.sort(sections["l"].unique()):
        ax.axhline(l, **section)
    handles.append(Line2D([], [], label="sections whose limit cycles label the domains", **section))
    _second_axis(ax, params, window.l_min, window.l_max)
    ax.set_xlim(window.v_min, window.v_max)
    ax.set_ylim(window.l_min, window.l_max)
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_title(title)
    _legend_outside(ax, handles)
    fig.tight_layout()
    return fig


NO_BRANCHES = "no limit-cycle branch at these sections:\nno Hopf point in the speed window (the command's notes say why)"


def _nothing_to_draw(title, text=NO_BRANCHES):
    """A figure that says why it is empty, instead of empty axes."""
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=10, transform=ax.transAxes)
    fig.suptitle(title)
    return fig


def surface_figure(branches, title="", params=None):
    """ψ_max of the limit cycles over (V, l) (seed Fig. 7): the 3-D view, one line per branch
    coloured by amplitude with its folds, and beside it the same read from above, each
    section's branches along its caster length coloured by ψ_max (the larger cycles on top)."""
    from matplotlib.collections import LineCollection

    if branches.empty:
        return _nothing_to_draw(f"Limit cycles: {title}")
    fig = plt.figure(figsize=(12.5, 5.2))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(0.0, float(branches["psi_max"].max()) if len(branches) else 1.0)
    pieces, amplitudes = [], []
    for (l, _), b in branches.groupby(["l", "branch_id"]):
        V, psi = b["V"].to_numpy(), b["psi_max"].to_numpy()
        pieces += [[(V[k], l, psi[k]), (V[k + 1], l, psi[k + 1])] for k in range(len(V) - 1)]
        amplitudes += list(0.5 * (psi[1:] + psi[:-1]))
    folds = branches[branches["kind"] == BranchKind.FOLD]
    ax3.plot(folds["V"], folds["l"], folds["psi_max"], "o", color="#d73027", ms=3, ls="none")
    if pieces:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        along = Line3DCollection(pieces, colors=cmap(norm(np.array(amplitudes))), linewidths=1.2)
        ax3.add_collection3d(along)
        xyz = np.array(pieces).reshape(-1, 3)
        ax3.set(xlim=(xyz[:, 0].min(), xyz[:, 0].max()), ylim=(xyz[:, 1].min(), xyz[:, 1].max() + 1e-12))
        ax3.set_zlim(0.0, xyz[:, 2].max())
        pieces = [[(a[0], a[1]), (b[0], b[1])] for a, b in pieces]
    symbol, unit = axis_symbol_unit(params) if params is not None else ("l", "m")
    ax3.set_xlabel("towing speed V [m/s]")
    ax3.set_ylabel(f"{symbol} [{unit}]" if unit else symbol)
    ax3.set_zlabel("ψ_max [rad]")
    ax3.view_init(elev=24, azim=-120)
    ax3.set_title("limit cycles (red: folds)", fontsize=9)
    if pieces:
        order = np.argsort(amplitudes)  # the larger cycles drawn last, on top
        lines = LineCollection(np.array(pieces)[order], cmap=cmap, norm=norm, linewidths=5, capstyle="projecting")
        lines.set_array(np.array(amplitudes)[order])
        top.add_collection(lines)
        top.autoscale()
        top.margins(x=0.03, y=0.06)
        fig.colorbar(lines, ax=top, label="ψ_max [rad]")
    top.set_xlabel("towing speed V [m/s]")
    top.set_ylabel(ax3.get_ylabel())
    top.set_title("seen from above: the amplitude along each section", fontsize=9)
    fig.suptitle(f"Limit cycles: {title}")
    fig.tight_layout()
    return fig


def _section_grid(n):
    ncol = min(3, max(1, n))
    nrow = int(np.ceil(n / ncol)) if n else 1
    width = 4 * ncol if ncol > 1 else 5.6  # one panel wide enough for a legend in two columns
    fig, axes = plt.subplots(nrow, ncol, figsize=(width, 3 * nrow), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def _sections_legend(fig, handles, title) -> None:
    """The sections figures' title (top left) and legend (below the panels, as many columns as
    the figure's width holds: a one-panel figure is narrow), then the layout around them."""
    width, height = fig.get_size_inches()
    ncol = max(1, min(len(handles), int(width // 2.6)))
    rows = int(np.ceil(len(handles) / ncol))
    below, above = 0.1 + 0.18 * rows, 0.25  # inches for the legend and the title
    fig.set_size_inches(width, height + below + above)
    fig.suptitle(title, x=0.02, ha="left", fontsize=11)
    fig.legend(handles=handles, fontsize=7, ncol=ncol, loc="lower center", frameon=False)
    total = height + below + above
    fig.tight_layout(rect=(0, below / total, 1, 1 - above / total))


def _section_title(params, value) -> str:
    """A section's panel title: its caster length, or a plane's parameter value, with the unit."""
    symbol, unit = axis_symbol_unit(params) if params is not None else ("l", "m")
    return f"{symbol} = {value:.3g} {unit}".rstrip()


HOPF_MARKER = dict(marker="s", ms=4.5, ls="none", clip_on=False, zorder=5)


def _hopf_ends(ax, section) -> set[str]:
    """Each branch of one section joined to the Hopf points it leaves and returns to at ψ = 0
    (dotted: the first and last cycles are computed at a small amplitude, the stretch to the
    Hopf point is not), and those points marked by criticality (never clipped at the axes'
    edge). The criticalities drawn."""
    ends = []
    for _, b in section.groupby("branch_id"):
        first, last = b.iloc[0], b.iloc[-1]
        for V_hopf, crit, at in (
            (first.get("V_hopf_start"), first["hopf_start"], first),
            (last.get("V_hopf_end"), last["hopf_end"], last),
        ):
            if V_hopf is None or not np.isfinite(V_hopf) or not crit:
                continue
            ax.plot([V_hopf, at["V"]], [0.0, at["psi_max"]], color="k", lw=0.9, ls=":")
            ends.append((float(V_hopf), crit))
    for crit in sorted({c for _, c in ends}):  # a fixed order: where markers overlap, the same one is on top
        V = [v for v, c in ends if c == crit]
        ax.plot(V, np.zeros(len(V)), color=CRITICALITY_STYLE.get(crit, CRITICALITY_STYLE["neutral"])[0], **HOPF_MARKER)
    ax.set_ylim(bottom=0.0)
    ax.margins(x=0.04)
    return {c for _, c in ends}


def _hopf_handles(drawn: set[str]) -> list:
    handles = []
    if drawn:
        handles.append(Line2D([], [], color="k", lw=0.9, ls=":", label="to the Hopf point (not computed)"))
    for crit in ("sub", "super", "neutral"):
        if crit in drawn:
            colour, text = CRITICALITY_STYLE[crit]
            handles.append(Line2D([], [], color=colour, label=f"Hopf point, {text}", **HOPF_MARKER))
    return handles


def bifurcation_figure(branches, params=None, title=""):
    """One-parameter diagrams ψ_max(V) for every section: the branches down to their Hopf
    points at ψ = 0 (marked by criticality), and their folds."""
    if branches.empty:
        return _nothing_to_draw(f"Sections: {title}")
    ls = np.sort(branches["l"].unique())
    fig, axes = _section_grid(len(ls))
    drawn, folded = set(), False
    for ax, l in zip(axes, ls, strict=False):
        section = branches[branches["l"] == l]
        for _, b in section.groupby("branch_id"):
            ax.plot(b["V"], b["psi_max"], color="k", lw=1)
            folds = b[b["kind"] == BranchKind.FOLD]
            ax.plot(folds["V"], folds["psi_max"], "o", color="#d73027", ms=4)
            folded |= len(folds) > 0
        drawn |= _hopf_ends(ax, section)
        ax.set_title(_section_title(params, l), fontsize=9)
        ax.set_xlabel("V [m/s]")
        ax.set_ylabel("ψ_max [rad]")
    handles = [Line2D([], [], color="k", label="limit cycles")]
    if folded:
        handles.append(Line2D([], [], marker="o", color="#d73027", ls="none", label="fold"))
    handles += _hopf_handles(drawn)
    _sections_legend(fig, handles, f"Sections: {title}")
    return fig


def _draw_labelled_section(ax, data):
    """ψ_max(V) of the branches of one section: stable solid, unstable dashed, folds dotted red."""
    for _, b in data.groupby("branch_id"):
        V, psi, st = b["V"].to_numpy(), b["psi_max"].to_numpy(), b["stable"].to_numpy(bool)
        solid = st[:-1] & st[1:]  # a segment is stable where both its ends are
        start = 0
        for i in range(1, len(solid) + 1):  # one line per stretch, so that a dash pattern runs on
            if i == len(solid) or solid[i] != solid[start]:
                stretch = slice(start, i + 1)
                ls, lw = ("-", 1.2) if solid[start] else ("--", 0.9)
                ax.plot(V[stretch], psi[stretch], color="k", lw=lw, ls=ls)
                start = i
        folds = b[b["kind"] == BranchKind.FOLD]
        ax.plot(folds["V"], folds["psi_max"], "o", color="#d73027", ms=4)
    ax.set_xlabel("V [m/s]")
    ax.set_ylabel("ψ_max [rad]")


STABILITY_HANDLES = [
    Line2D([], [], color="k", label="stable cycle"),
    Line2D([], [], color="k", ls="--", label="unstable cycle"),
    Line2D([], [], marker="o", color="#d73027", ls="none", label="fold"),
]


CYCLE_BIFURCATION_STYLE = {
    "fold": ("s", "#1a9850", "multiplier through +1"),
    "period_doubling": ("D", "#762a83", "period doubling (-1)"),
    "torus": ("*", "#e08214", "torus (complex pair)"),
}


def labelled_sections_figure(branches, labels, title="", max_sections=9, bifurcations=None, params=None):
    """ψ_max(V) per section with stable cycles solid and unstable dashed (seed Fig. 8a-b),
    down to their Hopf points (by criticality); folds, kinks and the cycles' own bifurcations
    (cycle_bifurcations.parquet, where given) marked. The legend names only what is drawn."""
    data = branches.merge(labels[["l", "branch_id", "point", "stable"]], on=["l", "branch_id", "point"])
    if data.empty:
        return _nothing_to_draw(f"Limit cycles and their stability: {title}")
    ls = np.sort(data["l"].unique())
    if len(ls) > max_sections:
        ls = ls[np.unique(np.linspace(0, len(ls) - 1, max_sections).round().astype(int))]
    fig, axes = _section_grid(len(ls))
    drawn_hopf, seen = set(), set()
    for ax, l in zip(axes, ls, strict=False):
        sec = data[data["l"] == l]
        _draw_labelled_section(ax, sec)
        seen |= {"stable" if st else "unstable" for st in sec["stable"].to_numpy(bool)}
        seen |= {"fold"} if (sec["kind"] == BranchKind.FOLD).any() else set()
        kinks = sec[sec["kind"] == BranchKind.KINK]
        ax.plot(kinks["V"], kinks["psi_max"], "v", color="#4d4d4d", ms=4)
        seen |= {"kink"} if len(kinks) else set()
        if bifurcations is not None:
            at = bifurcations[np.isclose(bifurcations["l"], l)]
            for kind, (marker, colour, _) in CYCLE_BIFURCATION_STYLE.items():
                pts = at[at["kind"] == kind]
                ax.plot(pts["V"], pts["psi_max"], marker, color=colour, ms=6, mfc="none")
                seen |= {kind} if len(pts) else set()
        drawn_hopf |= _hopf_ends(ax, sec)
        ax.set_title(_section_title(params, l), fontsize=9)
    handles = [h for h, kind in zip(STABILITY_HANDLES, ("stable", "unstable", "fold"), strict=True) if kind in seen]
    if "kink" in seen:
        handles.append(Line2D([], [], marker="v", color="#4d4d4d", ls="none", label="kink"))
    for kind, (marker, colour, text) in CYCLE_BIFURCATION_STYLE.items():
        if kind in seen:
            handles.append(Line2D([], [], marker=marker, color=colour, mfc="none", ls="none", label=text))
    handles += _hopf_handles(drawn_hopf)
    _sections_legend(fig, handles, f"Limit cycles and their stability: {title}")
    return fig


DOMAIN_STYLE = {
    "stable": ("#ffffff", "stable: straight rolling only"),
    "bistable": ("#fdd49e", "bistable: straight rolling and shimmy"),
    "unstable": ("#e8908a", "unstable: shimmy"),
    "two_stable_cycles": ("#8c6bb1", "unstable, two stable cycles"),
}


def _draw_domains(ax, chart):
    """The domains over (V, l) as filled regions: each domain's speed intervals at one section
    are joined to the matching intervals of the next section by a quadrilateral (its edges move
    linearly in l); an interval with no partner narrows to a point half-way. A single section
    is drawn as a strip."""
    ls = np.sort(chart["l"].unique())
    if len(ls) < 2:
        _draw_domain_strip(ax, chart, ls[0] - 0.01, ls[0] + 0.01)
        return
    sections = {l: sec.sort_values("V") for l, sec in chart.groupby("l")}
    for name, (colour, _) in DOMAIN_STYLE.items():
        if name == "stable":
            continue
        spans = [_intervals(sections[l]["V"].to_numpy(), sections[l]["domain"].to_numpy() == name) for l in ls]
        for k in range(len(ls) - 1):
            for quad in _join(spans[k], spans[k + 1], ls[k], ls[k + 1]):
                ax.fill(*zip(*quad, strict=True), facecolor=colour, edgecolor=colour, lw=0.4)  # edges hide the seams
    V = chart["V"]
    ax.set_ylim(ls[0], ls[-1])
    ax.set_xlim(V.min(), V.max())


def _intervals(V, inside):
    """[(V_lo, V_hi)] of the runs of `inside` on the grid V, half a grid step beyond the ends."""
    if not inside.any():
        return []
    dv = np.diff(V).mean() if len(V) > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
    return [(V[a] - dv / 2, V[b - 1] + dv / 2) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _join(lower, upper, l1, l2):
    """Polygons (lists of (V, l)) joining the intervals at l1 to those at l2: pairs matched by
    nearest centre, one to one, when their centres are within twice their widths; an interval
    left over narrows to its centre half-way."""
    pairs = sorted(
        (abs(0.5 * (a[0] + a[1]) - 0.5 * (b[0] + b[1])), i, j) for i, a in enumerate(lower) for j, b in enumerate(upper)
    )
    used_i, used_j, polygons = set(), set(), []
    for dist, i, j in pairs:
        a, b = lower[i], upper[j]
        if i in used_i or j in used_j or dist > 2.0 * ((a[1] - a[0]) + (b[1] - b[0])):
            continue  # taken, or too far apart to be one band moving with l
        used_i.add(i)
        used_j.add(j)
        polygons.append([(a[0], l1), (a[1], l1), (b[1], l2), (b[0], l2)])
    mid = 0.5 * (l1 + l2)
    polygons += [[(a[0], l1), (a[1], l1), (0.5 * (a[0] + a[1]), mid)] for i, a in enumerate(lower) if i not in used_i]
    polygons += [[(b[0], l2), (b[1], l2), (0.5 * (b[0] + b[1]), mid)] for j, b in enumerate(upper) if j not in used_j]
    return polygons


def _draw_domain_strip(ax, chart, lo, hi):
    sec = chart.sort_values("V")
    V, dom = sec["V"].to_numpy(), sec["domain"].to_numpy()
    for name, (colour, _) in DOMAIN_STYLE.items():
        spans = [(a, b - a) for a, b in _intervals(V, dom == name)]  # a bar a run of speeds, not a speed
        if spans and name != "stable":
            ax.broken_barh(spans, (lo, hi - lo), facecolors=colour, edgecolor="none")
    ax.set_ylim(lo, hi)
    ax.set_xlim(V.min(), V.max())


def section_chart_figure(chart, folds, params, title="", linear=None):
    """The four domains over (V, l) from the sections (seed Figs. 8c, 9c), with the sections'
    folds. With the linear chart (`linear`: chart.parquet rows), straight rolling's unstable
    region is its exact outline (the chart's boundary, a curve) and only what the sections
    alone know, the bistable band and a second stable cycle, is joined from section to
    section: a band ends flat at the last section that has it, no tip is made up beyond."""
    fig, ax = plt.subplots(figsize=PLANE_FIGSIZE)
    ls = np.sort(chart["l"].unique())
    if linear is None or len(ls) < 2:
        _draw_domains(ax, chart)
    else:
        _draw_section_bands(ax, chart, ls)
        window = linear[linear["l"].between(ls[0], ls[-1]) & linear["V"].between(chart["V"].min(), chart["V"].max())]
        V, lg, signed, _ = _signed_growth(window)
        if V.size > 1 and lg.size > 1:  # the unstable region over the bands' overlap
            ax.contourf(V, lg, signed, levels=[0.0, np.inf], colors=[UNSTABLE_COLOUR], zorder=2)
        ax.set_xlim(chart["V"].min(), chart["V"].max())
        ax.set_ylim(ls[0], ls[-1])
    section = dict(color="0.55", lw=0.5, ls=(0, (1, 3)), zorder=3)
    for l in ls:
        ax.axhline(l, **section)
    present = set(chart["domain"])
    handles = [Patch(facecolor=c, edgecolor="0.5", label=label) for n, (c, label) in DOMAIN_STYLE.items() if n in present]
    handles.append(Line2D([], [], label="sections", **section))
    if folds is not None and len(folds):
        for _, f in folds.groupby("fold_id"):
            f = f.sort_values("l")
            ax.plot(f["V"], f["l"], "-o", color="#b2182b", ms=2.5, lw=0.8, zorder=4)
        handles.append(Line2D([], [], color="#b2182b", marker="o", ms=2.5, lw=0.8, label="folds of the limit cycles"))
    lo, hi = ax.get_ylim()
    _second_axis(ax, params, lo, hi)
    _legend_outside(ax, handles)
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_title(f"Nonlinear stability chart from the sections: {title}")
    fig.tight_layout()
    return fig


def _draw_section_bands(ax, chart, ls):
    """The bistable band and the two-stable-cycles domain joined between neighbouring sections
    whose intervals match (`_join`, without the half-way tips of unmatched ones). A bistable
    band ends where its sections' Hopf points are; between sections the unstable region, drawn
    over it, is the linear chart's own outline."""
    sections = {l: sec.sort_values("V") for l, sec in chart.groupby("l")}
    for name in ("bistable", "two_stable_cycles"):
        colour = DOMAIN_STYLE[name][0]
        spans = [_intervals(sections[l]["V"].to_numpy(), sections[l]["domain"].to_numpy() == name) for l in ls]
        zorder = 1 if name == "bistable" else 2.5
        for k in range(len(ls) - 1):
            for quad in _join(spans[k], spans[k + 1], ls[k], ls[k + 1]):
                if len(quad) == 4:
                    ax.fill(*zip(*quad, strict=True), facecolor=colour, edgecolor=colour, lw=0.4, zorder=zorder)


def _hold_points(ax, values, axis="x"):
    """Widen an axis so that every finite measured value lies inside it, off its edges (a
    point the legend lists is never off the axes, nor cut in half by them)."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    get, set_ = (ax.get_xlim, ax.set_xlim) if axis == "x" else (ax.get_ylim, ax.set_ylim)
    if values.size and (values.min() <= get()[0] or values.max() >= get()[1]):
        lo, hi = min(get()[0], values.min()), max(get()[1], values.max())
        pad = 0.03 * (hi - lo)
        set_(lo - pad * (values.min() <= lo), hi + pad * (values.max() >= hi))


def comparison_figure(comparison, model, chart, branches, labels, params, title="", max_sections=3):
    """Measured onset/decay speeds over the nonlinear chart with the model's, and the sections
    of up to max_sections measured caster lengths with the measured speeds (seed Fig. 11)."""
    ls = np.sort(comparison["l"].unique())
    shown = ls[np.unique(np.linspace(0, len(ls) - 1, min(max_sections, len(ls))).round().astype(int))]
    fig = plt.figure(figsize=(4.5 + 3.6 * len(shown), 4.6))
    grid = fig.add_gridspec(1, 1 + len(shown), width_ratios=[1.4] + [1] * len(shown))
    ax = fig.add_subplot(grid[0])
    _draw_domains(ax, chart)
    m = model.sort_values("l")
    # markers too: a model speed at one caster length alone (its neighbours outside the sections'
    # window) is no line; the decay's hollow and larger, so that an onset next to it shows; not
    # clipped at the window's edge; a kind the model has nowhere gets no legend entry
    kinds = (("V_onset_model", "#b2182b", "model onset", "o", 3), ("V_decay_model", "#2166ac", "model decay (fold)", "s", 6))
    for col, colour, label, marker, size in kinds:
        if np.isfinite(m[col]).any():
            hollow = dict(mfc="none") if marker == "s" else {}
            ax.plot(m[col], m["l"], "-" + marker, color=colour, lw=1, ms=size, label=label, clip_on=False, **hollow)
    ax.plot(comparison["V_onset"].to_numpy(), comparison["l"].to_numpy(), "+", color="#b2182b", ms=7, label="measured onset")
    ax.plot(comparison["V_decay"].to_numpy(), comparison["l"].to_numpy(), "x", color="#2166ac", ms=6, label="measured decay")
    _hold_points(ax, comparison[["V_onset", "V_decay"]].to_numpy(float))
    _hold_points(ax, comparison["l"].to_numpy(float), axis="y")
    ax.set_xlabel("belt speed V [m/s]")
    ax.set_ylabel("caster length l [m]")
    ax.legend(fontsize=7, loc="best", framealpha=0.9)  # "best" keeps clear of the plotted points
    ax.set_title(f"Measurements vs model: {title}", fontsize=10)
    data = branches.merge(labels[["l", "branch_id", "point", "stable"]], on=["l", "branch_id", "point"])
    for j, l in enumerate(shown):
        axs = fig.add_subplot(grid[j + 1])
        section = data[np.isclose(data["l"], l, rtol=0, atol=1e-12)]
        _draw_labelled_section(axs, section)
        _hopf_ends(axs, section)
        rows = comparison[np.isclose(comparison["l"], l, rtol=0, atol=1e-12)]
        # one collection per kind (many runs at one caster length would otherwise be one line each)
        for col, colour in (("V_onset", "#b2182b"), ("V_decay", "#2166ac")):
            speeds = np.unique(rows[col].to_numpy())
            axs.vlines(speeds, 0, 1, transform=axs.get_xaxis_transform(), color=colour, lw=0.8, alpha=0.7)
        _hold_points(axs, rows[["V_onset", "V_decay"]].to_numpy(float))
        axs.set_title(f"l = {l:.3g} m (lines: measured onset/decay)", fontsize=9)
    fig.tight_layout()
    return fig


MODEL_COLOURS = ("#1f4e79", "#c0392b", "#2e7d32", "#8e44ad", "#d35400")


def models_comparison_figure(comparison, models, summaries):
    """Several models against one measurement set (`compare-measurements --also`): each model's
    onset and decay speeds over the measured caster lengths and the bistable band between them
    (its nonlinear chart there: stable left of the band, shimmy right of it), the measured
    onsets and decays, and each model's bias and RMS in the legend. models: [(name, its
    comparison_model table)]."""
    fig, ax = plt.subplots(figsize=(8.6, 4.8))
    stats = summaries.set_index("model")
    for k, (name, m) in enumerate(models):
        colour = MODEL_COLOURS[k % len(MODEL_COLOURS)]
        m = m.sort_values("l")
        l, onset, decay = (m[c].to_numpy(float) for c in ("l", "V_onset_model", "V_decay_model"))
        band = np.isfinite(onset) & np.isfinite(decay)
        if band.sum() > 1:
            ax.fill_betweenx(l, decay, onset, where=band, color=colour, alpha=0.15, lw=0)
        r = stats.loc[name]
        text = (
            f"{name}: onset bias {r.onset_bias:+.3f}, RMS {r.onset_rms:.3f}; "
            f"decay bias {r.decay_bias:+.3f}, RMS {r.decay_rms:.3f} m/s"
        )
        ax.plot(onset, l, "-o", color=colour, ms=4, lw=1.2, label=text, clip_on=False)
        ax.plot(decay, l, "--s", color=colour, ms=5, mfc="none", lw=1.2, clip_on=False)
    ax.plot(comparison["V_onset"].to_numpy(), comparison["l"].to_numpy(), "k+", ms=8, label="measured onset")
    ax.plot(comparison["V_decay"].to_numpy(), comparison["l"].to_numpy(), "kx", ms=6, label="measured decay")
    ax.plot([], [], "k-o", ms=4, label="model onset (exact loss of stability)")
    ax.plot([], [], "k--s", ms=5, mfc="none", label="model decay (fold of the stable cycles); shaded: bistable")
    ax.set_xlabel("belt speed V [m/s]")
    ax.set_ylabel("caster length l [m]")
    ax.set_title("Models against the same measurements", fontsize=10)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    fig.tight_layout()
    return fig


END_MARKERS = {  # (marker, filled, legend): Hopf-curve ends open, fold-curve ends filled
    "tongue_tip": ("^", False, "tongue tip (codim. 2)"),
    "degenerate_hopf": ("D", True, "degenerate Hopf point (codim. 2)"),
    "fold_turn": ("v", True, "fold curve turning in the parameter"),
    "hopf_at_v_min": ("<", False, "Hopf curve at the lowest speed"),
    "hopf_at_v_max": (">", False, "Hopf curve at the top speed"),
    "fold_at_v_min": ("<", True, "fold curve at the lowest speed"),
    "fold_at_v_max": (">", True, "fold curve at the top speed"),
}


def _end_marker(kind) -> dict:
    marker, filled, text = END_MARKERS[kind]
    return dict(marker=marker, ls="", color="k", mfc="k" if filled else "white", ms=6, label=text)


SAME_FEATURE = 0.25  # relative change in V up to which neighbouring ends of one kind are one curve feature


def _safe_band(ax, rows, colour):
    """One kind's safe intervals against l: a bar at each caster length, markers at its ends,
    and a region between neighbouring caster lengths whose intervals end alike (as many, each
    end of the same kind at nearly the same speed: the same curve feature, so joining them is an
    interpolation; elsewhere the bars stand alone)."""
    by_l = [(l, g.dropna(subset=["p_low"]).sort_values("p_low")) for l, g in rows.groupby("l")]
    for (l1, a), (l2, b) in zip(by_l[:-1], by_l[1:], strict=True):
        alike = len(a) == len(b) and all(
            list(a[f"end_{side}"]) == list(b[f"end_{side}"])
            and np.allclose(a[f"V_{side}"], b[f"V_{side}"], rtol=SAME_FEATURE, equal_nan=True)
            for side in ("low", "high")
        )
        if alike:
            for (_, r1), (_, r2) in zip(a.iterrows(), b.iterrows(), strict=True):
                ax.fill([l1, l2, l2, l1], [r1.p_low, r2.p_low, r2.p_high, r1.p_high], color=colour, alpha=0.35, lw=0)
    for l, g in by_l:
        for r in g.itertuples():
            ax.plot([l, l], [r.p_low, r.p_high], color=colour, lw=2.5, solid_capstyle="butt")
            for end, p in ((r.end_low, r.p_low), (r.end_high, r.p_high)):
                if end in END_MARKERS:
                    ax.plot(l, p, **_end_marker(end))


def design_figure(table, settings, value, unit, name=""):
    """The design answer: the parameter's safe intervals against the caster length, linear and
    global side by side, the config's own value of the parameter marked."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), sharey=True)
    symbol = settings.parameter + (f" [{unit}]" if unit else "")
    kinds = {
        "linear": ("#4daf4a", "straight rolling linearly stable"),
        "global": ("#377eb8", "and no stable shimmy cycle (attached branches)"),
    }
    present = set(table["end_low"]) | set(table["end_high"])
    for ax, (kind, (colour, text)) in zip(axes, kinds.items(), strict=True):
        _safe_band(ax, table[table["kind"] == kind], colour)
        ax.axhline(value, color="k", ls="--", lw=1.0)
        ax.set_xlabel("caster length l [m]")
        ax.set_title(f"{kind}: {text}", fontsize=9)
        ax.set_xlim(
            settings.l_min - 0.02 * (settings.l_max - settings.l_min + 1e-3),
            settings.l_max + 0.02 * (settings.l_max - settings.l_min + 1e-3),
        )
        low = min(settings.p_min, value)  # the config's own value shown even below the window
        ax.set_ylim(low - 0.02 * (settings.p_max - low), settings.p_max)
    axes[0].set_ylabel(symbol)
    handles = [
        Patch(facecolor=kinds["linear"][0], alpha=0.6, label="safe: linear"),
        Patch(facecolor=kinds["global"][0], alpha=0.6, label="safe: global"),
        Line2D([], [], color="k", ls="--", label=f"config's value: {settings.parameter} = {value:g} {unit}".rstrip()),
        *[Line2D([], [], **_end_marker(k)) for k in END_MARKERS if k in present],
    ]
    axes[1].legend(handles=handles, loc="best", fontsize=7, framealpha=0.9)
    fig.suptitle(f"Safe {settings.parameter} for every V in {settings.v_min:g}-{settings.v_max:g} m/s: {name}")
    fig.tight_layout()
    return fig


def _broken(V, jump=0.1):
    """The onset speeds with a gap where neighbours differ by more than `jump` (relative): the
    lowest onset moves to another tongue there, and a line across would be no curve of the model."""
    V = np.asarray(V, dtype=float).copy()
    apart = np.abs(np.diff(V)) > jump * np.minimum(V[:-1], V[1:])
    V[1:][apart] = np.nan
    return V


def fit_figure(result, name=""):
    """Measured against fitted onset and decay speeds over the caster length: the measurements
    (with their standard deviations where the file has them), the fitted model solid, the
    start model dashed (onsets as curves, decays at the measured caster lengths); with
    measured amplitudes a second panel of ψ_max against V at their caster lengths."""
    res, curve = result.residuals, result.curve
    amplitudes = res[res["quantity"] == "amplitude"]
    if len(amplitudes):
        fig, (ax, ax_amp) = plt.subplots(1, 2, figsize=(12.5, 4.8), gridspec_kw=dict(width_ratios=(1.3, 1)))
        _amplitude_panel(ax_amp, amplitudes)
    else:
        fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colours = {"onset": "#d62728", "decay": "#1f77b4"}
    ax.plot(curve["l"], _broken(curve["V_onset_fit"]), color=colours["onset"], lw=1.6, label="onset, fitted model")
    ax.plot(curve["l"], _broken(curve["V_onset_start"]), color=colours["onset"], lw=1.2, ls="--", label="onset, start model")
    decays = res[res["quantity"] == "decay"].groupby("l", as_index=False)[["model_start", "model_fit"]].first()
    ax.plot(
        decays["l"], decays["model_fit"], color=colours["decay"], lw=1.6, marker="s", ms=4, label="decay (fold), fitted model"
    )
    ax.plot(
        decays["l"],
        decays["model_start"],
        color=colours["decay"],
        lw=1.2,
        ls="--",
        marker="s",
        ms=4,
        mfc="none",
        label="decay (fold), start model",
    )
    for q, marker in (("onset", "o"), ("decay", "v")):
        rows = res[res["quantity"] == q]
        err = rows["std"].to_numpy() if rows["std"].notna().all() else None
        ax.errorbar(
            rows["l"],
            rows["measured"],
            yerr=err,
            fmt=marker,
            color=colours[q],
            mfc="white",
            ms=5,
            capsize=2,
            ls="none",
            label=f"{q}, measured",
        )
    ax.set_xlabel("caster length l [m]")
    ax.set_ylabel("towing speed V [m/s]")
    fitted = ", ".join(
        f"{r.parameter} = {r.estimate:.4g}" + (f" ± {r.std_error:.2g}" if r.identified else " (not identified)")
        for r in result.parameters.itertuples()
    )
    ax.set_title(f"shimmy fit {name}: {fitted}", fontsize=9)
    if len(amplitudes):  # two panels: the legends inside
        ax.legend(fontsize=7, loc="best")
    else:
        _legend_outside(ax, ax.get_legend_handles_labels()[0])
    fig.tight_layout()
    return fig


def _amplitude_panel(ax, rows):
    """Measured shimmy amplitudes (with their standard deviations) against V, one colour per
    caster length, the fitted model's at the same speeds solid, the start model's dashed."""
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (l, part) in enumerate(rows.sort_values("V").groupby("l")):
        c = colours[k % len(colours)]
        ax.plot(part["V"], part["model_fit"], color=c, lw=1.5, marker="s", ms=4, label=f"l = {l:g} m, fitted model")
        start = "start model (dashed)" if k == 0 else None
        ax.plot(part["V"], part["model_start"], color=c, lw=1.0, ls="--", marker="s", ms=4, mfc="none", label=start)
        ax.errorbar(part["V"], part["measured"], yerr=part["std"], fmt="o", color=c, mfc="white", ms=5, capsize=2, ls="none")
    ax.plot([], [], "o", color="0.3", mfc="white", label="measured")
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_ylabel("shimmy amplitude ψ_max [rad]")
    ax.set_title("amplitudes", fontsize=9)
    ax.legend(fontsize=7, loc="best")
