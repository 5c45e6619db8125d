"""The windows in (V, l) that the curve stages work in."""

from __future__ import annotations

from ..config import ContinuationSettings, CurveSettings
from ..model.hopf_curves import Window


def curve_window(s: CurveSettings, chart: dict) -> Window:
    """The Hopf curves' window: the settings' bounds, each left out taken from the chart's
    settings (`chart`: its recorded settings)."""

    def pick(name):
        value = getattr(s, name)
        return float(chart[name] if value is None else value)

    return Window(pick("v_min"), pick("v_max"), pick("l_min"), pick("l_max"))


def domain_window(cs: ContinuationSettings, hopf_window: Window) -> Window:
    """The continuation's window (where the fold curves live) within the Hopf curves' window."""
    l_lo = min([cs.l_min, *(cs.caster_lengths or ())])
    l_hi = max([cs.l_max, *(cs.caster_lengths or ())])
    return Window(
        max(cs.v_min, hopf_window.v_min),
        min(cs.v_max, hopf_window.v_max),
        max(l_lo, hopf_window.l_min),
        min(l_hi, hopf_window.l_max),
    )


def window_notes(model, sections, branches, chart, v_window) -> list[str]:
    """What a continuation leaves out, as notes: every section without a branch (and why: no
    Hopf point in the speed window, straight rolling stable or unstable at all its speeds), and
    the linear chart's unstable points outside the sections' span of the second axis. sections:
    the sections' values; branches: the branches table; chart: the chart table (None: not
    checked); v_window: (v_min, v_max) m/s."""
    from ..model import linear
    from ..model.plane import coordinate

    notes = []
    with_branches = set(branches["l"].round(12))
    lo, hi = v_window
    for x in sections:
        if round(float(x), 12) in with_branches:
            continue
        # no crossing in the window: one certified count says how it is at every speed there
        state = "stable" if linear.unstable_pairs_at(model, lo, x) == 0 else "unstable"
        notes.append(
            f"section {coordinate(model, x)}: no Hopf point at {lo:g}-{hi:g} m/s (straight rolling {state} at every "
            "speed there): no branch"
        )
    if chart is not None and len(sections):
        span = (min(sections), max(sections))
        unstable = chart[(~chart["stable"].astype(bool)) & (chart["V"] >= lo) & (chart["V"] <= hi)]
        outside = unstable[(unstable["l"] < span[0]) | (unstable["l"] > span[1])]
        if len(outside):
            notes.append(
                f"the linear chart is unstable at {len(outside)} grid points of {lo:g}-{hi:g} m/s outside the sections' span "
                f"{coordinate(model, span[0])} to {coordinate(model, span[1])} (from {coordinate(model, outside['l'].min())} "
                f"to {coordinate(model, outside['l'].max())}): widen the sections to see the cycles there"
            )
    return notes
