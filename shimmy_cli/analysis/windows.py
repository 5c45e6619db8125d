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
