"""A model seen in the plane (V, p) of another parameter p than the caster length.

Every stage and algorithm works in a plane (V, x) whose second coordinate it calls the caster
length l. `ParameterPlane` is a model (both protocols of `model.interface`) whose second
coordinate x is the value of one of its base model's parameters (joint damping b_t, load Fz,
friction mu, stiffness k, mass, J_C, ...) at a fixed caster length: each call at x is the base
model with that parameter set to x, at the fixed l. So the chart, the Hopf curves, the
continuation and the labels run in (V, b_t) unchanged.

The tables keep the column `l` inside the program; at the file boundary (`to_file`,
`from_file`) it is named after the parameter, and the fixed caster length is a column `l` of
its own. The contact half-length a is no plane parameter: it sets the delay 2a/V that the
semi-discretisation's batches over the second coordinate share.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields, replace

import numpy as np
import pandas as pd

CASTER = "l"  # the second coordinate of the stages' plane by default
NOT_IN_PLANE = {"a": "it sets the delay 2a/V, which the chart's batches over the second axis share"}
RENAMED = ("l", "l_hopf")  # the table columns that hold the second coordinate


@dataclass(frozen=True)
class ParameterPlane:
    """The base model in the plane (V, parameter) at caster length `caster_length` [m]."""

    base: object
    parameter: str
    caster_length: float

    @property
    def tyre(self) -> str:
        return self.base.tyre

    def __getattr__(self, name):
        # a field the algorithms read directly (a, b_t, ...) is the base model's; the plane's
        # own parameter has no single value and is refused
        if name.startswith("__") or name in ("base", "parameter", "caster_length"):
            raise AttributeError(name)
        if name == self.parameter:
            raise AttributeError(f"{name} varies across the plane: ask at(x)")
        return getattr(self.base, name)

    def as_dict(self) -> dict:
        unit = parameter_unit(self.base, self.parameter)
        return self.base.as_dict() | {"plane": self.parameter, "plane_unit": unit, "plane_caster_length": self.caster_length}

    def at(self, x):
        """(the base model with the parameter at x, the caster length [m])."""
        return _model_at(self.base, self.parameter, float(x)), self.caster_length

    def _each(self, x, call, *arrays):
        """call(model at x, *arrays) for scalar x; for an array x (broadcast with the arrays),
        once per distinct value, the results put back in place (a tuple result too)."""
        if np.ndim(x) == 0:
            return call(self.at(x)[0], *arrays)
        shape = np.broadcast_shapes(np.shape(x), *(np.shape(a) for a in arrays))
        xs = np.broadcast_to(x, shape)
        parts = [np.broadcast_to(a, shape) for a in arrays]
        if xs.size == 0:  # nothing to evaluate: the base model gives the empty results' shapes
            return call(self.base, *parts)
        out = None
        for value in np.unique(xs):
            mask = xs == value
            got = call(self.at(value)[0], *(p[mask] for p in parts))
            got = got if isinstance(got, tuple) else (got,)
            if out is None:
                out = [np.empty(shape, dtype=np.result_type(g)) for g in got]
            for o, g in zip(out, got, strict=True):
                o[mask] = g
        return tuple(out) if len(out) > 1 else out[0]

    # the linear part
    def inertia(self, x):
        return self._each(x, lambda m: m.inertia(self.caster_length))

    def delay(self, towing_speed):
        return self.base.delay(towing_speed)

    @property
    def phase_length(self) -> float:
        return self.base.phase_length

    def is_neutral(self, x) -> bool:
        return bool(self.at(x)[0].is_neutral(self.caster_length))

    def characteristic(self, lam, towing_speed, x):
        return self._each(x, lambda m, z: m.characteristic(z, towing_speed, self.caster_length), lam)

    def characteristic_derivatives(self, lam, towing_speed, x):
        return self._each(x, lambda m, z: m.characteristic_derivatives(z, towing_speed, self.caster_length), lam)

    def axis_residual(self, phi, x):
        return self._each(x, lambda m, f: m.axis_residual(f, self.caster_length), phi)

    def frequency_bound(self, x) -> float:
        return float(self.at(x)[0].frequency_bound(self.caster_length))

    def reference_frequency(self, x):
        return self._each(x, lambda m: m.reference_frequency(self.caster_length))

    def linear_system(self, towing_speed, x):
        return self.at(x)[0].linear_system(towing_speed, self.caster_length)

    # the nonlinear part: the base model's at x, at the fixed caster length
    def harmonic_excess(self, towing_speed, x, *args, **kwargs):
        return self.at(x)[0].harmonic_excess(towing_speed, self.caster_length, *args, **kwargs)

    def periodic_torque(self, towing_speed, x, *args):
        return self.at(x)[0].periodic_torque(towing_speed, self.caster_length, *args)

    def periodic_torque_derivatives(self, towing_speed, x, *args):
        return self.at(x)[0].periodic_torque_derivatives(towing_speed, self.caster_length, *args)

    def torque_delay_jacobian(self, towing_speed, x, *args):
        return self.at(x)[0].torque_delay_jacobian(towing_speed, self.caster_length, *args)

    def orbit_monodromy(self, towing_speed, x, *args):
        return self.at(x)[0].orbit_monodromy(towing_speed, self.caster_length, *args)

    def default_time_step(self, towing_speed, x, *args, **kwargs):
        return self.at(x)[0].default_time_step(towing_speed, self.caster_length, *args, **kwargs)

    def rest_state(self, *args):
        return self.base.rest_state(*args)

    def state_on_orbit(self, towing_speed, x, *args, **kwargs):
        return self.at(x)[0].state_on_orbit(towing_speed, self.caster_length, *args, **kwargs)

    def simulate(self, towing_speed, x, *args, **kwargs):
        return self.at(x)[0].simulate(towing_speed, self.caster_length, *args, **kwargs)


@functools.lru_cache(maxsize=4096)
def _model_at(base, parameter: str, value: float):
    return replace(base, **{parameter: value})


def resolve(model, x):
    """(the model at the point x of its plane's second axis, the caster length [m] there)."""
    return model.at(x) if isinstance(model, ParameterPlane) else (model, x)


def in_plane(model, parameter: str, caster_length: float | None):
    """The model in the plane (V, parameter): the model itself for the caster length, else a
    `ParameterPlane` at caster_length [m]. ValueError naming what is wrong."""
    if parameter == CASTER:
        if caster_length is not None:
            raise ValueError("a caster length is given only with a parameter other than l")
        return model
    names = [f.name for f in fields(model)]
    if parameter not in names:
        raise ValueError(f"{parameter!r} is no parameter of the {model.tyre} model (parameters: l, {', '.join(names)})")
    if parameter in NOT_IN_PLANE:
        raise ValueError(f"{parameter!r} cannot be the second axis yet: {NOT_IN_PLANE[parameter]}")
    if parameter in getattr(model, "NONLINEAR_ONLY", ()):
        raise ValueError(
            f"{parameter!r} cannot be the second axis yet: it enters only the nonlinear part (the linear chart and the "
            "Hopf curves do not depend on it; the fold curves in such a plane are not built yet)"
        )
    if caster_length is None:
        raise ValueError(f"the plane (V, {parameter}) needs a caster length to fix")
    return ParameterPlane(model, parameter, float(caster_length))


def check_window(model, low: float, high: float, label) -> None:
    """Refuse a window of the plane's parameter that leaves its physical range (label(key,
    value) names a window end as the user gave it)."""
    if not isinstance(model, ParameterPlane):
        return
    base, name = model.base, model.parameter
    # 0 is no value on a plane's axis even where the model allows it (b_t = 0 is the undamped
    # model's own case: its imaginary-axis residual is another function there)
    positive = name in getattr(base, "POSITIVE", ()) or name in getattr(base, "NON_NEGATIVE", ())
    lo, hi, why = getattr(base, "RANGES", {}).get(name, (-np.inf, np.inf, ""))
    for key, value in (("l_min", low), ("l_max", high)):
        if value is None:
            continue
        if positive and value <= 0:
            raise ValueError(f"{label(key, value)}: {name} must be positive")
        if not lo <= value <= hi:
            raise ValueError(f"{label(key, value)}: {name} must lie in [{lo:g}, {hi:g}] ({why})")


def default_window(model: ParameterPlane) -> tuple[float, float]:
    """The second axis' window where none is given: a quarter to twice the base model's value
    of the parameter (0.01 to 1 in its unit where that value is 0)."""
    value = float(getattr(model.base, model.parameter))
    return (value / 4, 2 * value) if value > 0 else (0.01, 1.0)


def plane_of(record: dict) -> tuple[str, float | None]:
    """(parameter, fixed caster length) of a model record (`provenance.model_record`)."""
    return record.get("plane", CASTER), record.get("plane_caster_length")


def to_file(df: pd.DataFrame, record: dict) -> pd.DataFrame:
    """A table as written: in a parameter plane its second coordinate named after the parameter
    and the fixed caster length a column `l` of its own."""
    parameter, length = plane_of(record)
    if parameter == CASTER or "l" not in df.columns:
        return df
    renamed = df.rename(columns={c: c.replace("l", parameter, 1) for c in RENAMED if c in df.columns})
    renamed.insert(renamed.columns.get_loc(parameter) + 1, "l", length)
    units = {c.replace("l", parameter, 1): record.get("plane_unit", "") for c in RENAMED}
    renamed.attrs = dict(df.attrs) | {"units": dict(df.attrs.get("units", {})) | units}
    return renamed


def from_file(df: pd.DataFrame, record: dict) -> pd.DataFrame:
    """The inverse of `to_file`: the table as the stages use it."""
    parameter, _ = plane_of(record)
    if parameter == CASTER or parameter not in df.columns:
        return df
    return df.drop(columns="l").rename(columns={c.replace("l", parameter, 1): c for c in RENAMED})


def axis_unit(model) -> float:
    """The second axis' unit in the scaled planes where curves are traced and steps measured
    (V / 0.05 m/s against l / 0.01 m): 0.01 m in l; in a parameter plane the same share of its
    base value (1/15, as 0.01 m is of the paper's 0.15 m; 0.01 where that value is 0)."""
    if not isinstance(model, ParameterPlane):
        return 0.01
    value = abs(float(getattr(model.base, model.parameter)))
    return value / 15 if value > 0 else 0.01


def parameter_unit(base, name: str) -> str:
    """The unit of the base model's parameter `name` as its class declares it ('' if none)."""
    return getattr(base, "UNITS", {}).get(name, "")


def axis_symbol_unit(model) -> tuple[str, str]:
    """(the second axis' symbol, its unit): ("l", "m") in the (V, l) plane."""
    if not isinstance(model, ParameterPlane):
        return CASTER, "m"
    return model.parameter, parameter_unit(model.base, model.parameter)


def coordinate(model, value: float, digits: int = 4) -> str:
    """A value of the second axis as a user reads it: "l = 0.15 m", "b_t = 0.61 N m s"."""
    symbol, unit = axis_symbol_unit(model)
    return f"{symbol} = {value:.{digits}g}" + (f" {unit}" if unit else "")


def area_unit(model) -> str:
    """The unit of an area in the plane: "m/s * m" in (V, l)."""
    return f"m/s * {axis_symbol_unit(model)[1] or '1'}"


def axis_label(model) -> str:
    """The second axis' label with its unit."""
    if not isinstance(model, ParameterPlane):
        return "caster length l [m]"
    symbol, unit = axis_symbol_unit(model)
    return f"{symbol} [{unit}]" if unit else symbol
