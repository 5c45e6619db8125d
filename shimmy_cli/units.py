"""The unit of every column the stages write, by column name (SI; "1" for a dimensionless
number, "" for labels, counts and flags). `store.write_table` puts it into each Parquet field's
metadata (key `unit`), and `shimmy info` prints it."""

from __future__ import annotations

UNITS = {
    # speeds and lengths of the (V, l) plane
    "V": "m/s",
    "V_exact": "m/s",
    "V_curve": "m/s",
    "V_chart": "m/s",
    "V_chart_exact": "m/s",
    "V_hopf": "m/s",
    "V_hopf_start": "m/s",
    "V_hopf_end": "m/s",
    "V_onset": "m/s",
    "V_decay": "m/s",
    "V_onset_std": "m/s",
    "V_decay_std": "m/s",
    "V_onset_model": "m/s",
    "V_decay_model": "m/s",
    "dV_onset": "m/s",
    "dV_decay": "m/s",
    "l": "m",
    "l_hopf": "m",
    "x": "m",
    "q": "m",
    # time, angles, rates
    "t": "s",
    "T": "s",
    "psi": "rad",
    "psi_max": "rad",
    "amplitude": "rad",
    "Omega": "rad/s",
    "omega": "rad/s",
    "omega_2": "rad/s",
    "omega_exact": "rad/s",
    "frequency": "rad/s",
    "growth_rate": "1/s",
    "phi": "rad",
    # Hopf quantities
    "dmu_dV": "1/m",
    "delta": "1/(s rad)",
    "cone_slope": "rad/(m/s)",
    # dimensionless numbers
    "spectral_radius": "1",
    "rel_error": "1",
    "chart_rel_error": "1",
    "rel_err_onset": "1",
    "rel_err_decay": "1",
    "rel_difference": "1",
    "mu_max": "1",
    "mu_re": "1",
    "mu_im": "1",
    "multiplier_re": "1",
    "multiplier_im": "1",
    "trivial_error": "1",
    "residual": "1",
    "sliding_fraction": "1",
    "agreement": "1",
    "gap": "window units",
    # areas in the (V, l) plane
    "area": "m/s * m",
    "area_span": "m/s * m",
    "area_sections": "m/s * m",
}


def unit_of(column: str) -> str:
    """The unit of a column ("" where it has none: labels, counts, flags, ids)."""
    return UNITS.get(column, "")
