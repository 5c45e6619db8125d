"""Parameters from treadmill measurements (`shimmy fit`): weighted least squares on the measured
onset and decay speeds, with standard errors, intervals and what the data cannot identify.

The model's onset at a caster length l is the exact loss-of-stability speed (`linear.onset_speed`,
no grid); its decay the fold of the limit cycles below it: at the start found on a section
(the branch born at the onset's Hopf point, its lowest fold), then at every new parameter value
solved directly from the last fold cycle as the turning point of the cycles in V
(`kink_folds.fold_on_line`); where that fails, the section again. Where the onset is
supercritical the cycles have no fold below it: the decay is the onset (no hysteresis).

Amplitudes (optional, a second file): the model's amplitude at a measured (l, V) is the ψ_max
of the stable cycle there, the branch above the decay's fold followed by continuation from the
fold cycle up to V (the first time), then solved directly at V from the last one.

Residuals (measured - model) / std, std from the file's `_std` columns (else 1 and the errors
scaled by the residuals' own variance; amplitudes always carry their std). scipy's trust-region
reflective least squares within bounds, from several starts, with the Jacobian from the model's
sensitivities at the orbits each evaluation solved (`sensitivity`). Identifiability (`unidentified`):
a parameter whose doubling moves the model's speeds by less than 1 mm/s, or with weight in a
direction of the scaled Jacobian whose singular value is below IDENTIFIED_RATIO of the largest,
is `identified = False` and held at its start (speeds alone cannot tell mu or F_z: onsets do
not move with them, folds by ~1e-5 relative for a doubling, through the yaw angle's geometry
only). Intervals: the linearised ones, est ± 1.96 standard errors; where the model's χ² at
their ends misses the linear prediction by more than 25 % they are said to be unreliable, and
with profile = "auto" taken from the profile likelihood (`profile`).
Units: SI, speeds m/s.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from ..errors import ShimmyInputError
from ..model import linear
from ..model.parameters import ModelParameters
from .sensitivity import jac_option, restrict

IDENTIFIED_RATIO = 1e-4  # a singular value below this share of the largest: a direction the data do not see
NULL_WEIGHT = 0.1  # a parameter with more than this weight in such a direction is not identified
# A fold at a kink: its cycle on the kink surface (|h| at most KINK_MARGIN, `kink_folds.kink_margin`)
# and V's slope in A = Ω(0) there, dV/dln A, above CORNER_SLOPE × V (at a smooth minimum found to
# FOLD_TOL in A it is ~1e-5 V): the branch turns at a corner, not at a smooth minimum.
KINK_MARGIN = 1e-3
CORNER_SLOPE = 1e-3
PREDICTED_ITERATIONS = 6  # Newton from a cycle predicted along its tangent; beyond, from the last cycle
# an amplitude's cycle starts next to the one solved there at the previous x: one Jacobian
# (5 ms on 40 intervals) serves several iterations (a residual: 0.5 ms); a solve that stops
# contracting (next to a fold) gives up after CHORD_STALL iterations that do not halve it
CHORD, CHORD_STALL = 4, 3
# an evaluation whose caster lengths took less than this [s] all together the last time runs
# here: sending one task a caster length to the workers and back costs ~13 ms (four tasks with
# their caches, 2 workers); on the example fit of a, b_t and mu the evaluations (~0.4 s) went
# to the workers 45 s against 56-67 s with 0.5 s here (interleaved runs, 2 cores)
POOL_WORTH = 0.05
FOLD_TOL = 1e-5  # relative tolerance in Ω(0) of the fold's turning point (V to ~1e-10)
PARAMETER_COLUMNS = ["parameter", "start", "estimate", "std_error", "ci_low", "ci_high", "identified", "unit", "note"]
RESIDUAL_COLUMNS = ["l", "run", "quantity", "V", "measured", "std", "model_start", "model_fit", "residual"]
Z95 = 1.959964  # two-sided 95 % normal quantile
# model evaluations a start may take: the config's values (the first start) 100; each further
# start, a check for a lower minimum 10 % away, 40 (on the example fit of a, b_t and mu one
# crawled 60 evaluations along a valley of χ² to end above the first start's minimum, which the
# other starts reach in 16-24)
MAX_EVALUATIONS, MORE_STARTS_EVALUATIONS = 100, 40


@dataclass
class SpeedModel:
    """The model's onset and decay speeds [m/s] at caster lengths `ls` [m] for values x of the
    free parameters `names` (the rest from `base`); continuation settings `cont` (mesh, speed
    window) and Hopf settings `hopf` for the sections. Keeps each caster length's last fold
    cycle to start the next solve from (None: no fold there) and the range of onsets met."""

    base: ModelParameters
    names: tuple
    ls: tuple
    cont: object
    hopf: object
    folds: dict = field(default_factory=dict)
    onset_range: dict = field(default_factory=dict)  # l -> (lowest, highest) onset met [m/s]
    points: tuple = ()  # (l, V) of the measured amplitudes
    cycles: dict = field(default_factory=dict)  # (l, V) -> the last stable cycle solved there
    executor: object = None  # where the caster lengths of an evaluation go (None: all here)
    task_seconds: float = math.inf  # what the last evaluation's caster lengths took [s] (`POOL_WORTH`)
    evaluations: int = 0  # calls of predict
    scale: tuple = ()  # each free parameter's size, for the difference steps (default max(|x|, 1e-3))
    predicted: dict = field(default_factory=dict)  # l -> (onset, decay, amplitudes there) of the last evaluation
    last_x: np.ndarray | None = None  # where the last evaluation was
    kinks: dict = field(default_factory=dict)  # l -> x_split [m] of its fold at a kink (None: a smooth fold)
    tangents: dict = field(default_factory=dict)  # (l, V) -> (x, u, du/dx) of the cycle there (`jacobian`)

    def params(self, x) -> ModelParameters:
        return replace(self.base, **{n: float(v) for n, v in zip(self.names, x, strict=True)})

    def onset(self, p, l) -> float:
        return linear.onset_speed(p, l, self.cont.v_min, self.cont.v_max)

    def speeds(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(onsets, decays) at each caster length [m/s]; nan where the model has none."""
        p = self.params(x)
        onsets = np.array([self.onset(p, l) for l in self.ls])
        for l, V in zip(self.ls, onsets, strict=True):
            if np.isfinite(V):
                lo, hi = self.onset_range.get(l, (V, V))
                self.onset_range[l] = (min(lo, V), max(hi, V))
        decays = np.array([self.decay(p, l, V) for l, V in zip(self.ls, onsets, strict=True)])
        return onsets, decays

    def predict(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(onsets, decays) at each caster length [m/s] and the amplitude [rad] at each of
        `points`; nan where the model has none. With an executor each caster length is one
        task (its caches go with it and come back: what each length solves depends on its
        own earlier solves alone, so the numbers are those of an evaluation here), unless the
        last evaluation took under POOL_WORTH seconds: then all here."""
        if self.last_x is not None and np.array_equal(self.last_x, x) and len(self.predicted) == len(self.ls):
            return self.predict_last()  # the same x again (the fit's start, then least_squares' first call)
        self.evaluations += 1
        self.last_x = np.array(x, dtype=float)
        if self.executor is None or len(self.ls) < 2 or self.task_seconds < POOL_WORTH:
            t0 = time.perf_counter()
            out = self._predict(x)
            self.task_seconds = time.perf_counter() - t0
            return out
        self.task_seconds = 0.0
        for caches, seconds in self.executor.submit(_predict_at, [(self._at(l), x) for l in self.ls])():
            self._merge(caches)
            self.task_seconds += seconds
        return self.predict_last()

    def predict_last(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(onsets, decays, amplitudes) of the last evaluation (`predict`'s, not solved again)."""
        onsets = np.array([self.predicted[l][0] for l in self.ls])
        decays = np.array([self.predicted[l][1] for l in self.ls])
        amplitudes = np.full(len(self.points), np.nan)
        for l in self.ls:
            amplitudes[self._rows_at(l)] = self.predicted[l][2]
        return onsets, decays, amplitudes

    def _rows_at(self, l) -> list[int]:
        """Indices in `points` of the amplitude points at caster length l."""
        return [k for k, pt in enumerate(self.points) if pt[0] == l]

    def jacobian(self, x) -> np.ndarray:
        """∂(onsets, decays, amplitudes)/∂x at x, rows in `predict`'s order concatenated, from
        the orbits the evaluation at x solved (`sensitivity`; x is evaluated first where the last
        evaluation was elsewhere). A row whose prediction is nan is zero. With an executor each
        caster length is one task, as in `predict`."""
        x = np.array(x, dtype=float)
        if self.last_x is None or not np.array_equal(self.last_x, x):
            self.predict(x)
        n_l = len(self.ls)
        out = np.zeros((2 * n_l + len(self.points), x.size))
        if self.executor is None or n_l < 2:
            parts = [_jacobian_at((self._at(l), x)) for l in self.ls]
        else:
            parts = self.executor.submit(_jacobian_at, [(self._at(l), x) for l in self.ls])()
        for i, (l, ((on, de, amp), caches)) in enumerate(zip(self.ls, parts, strict=True)):
            self._merge(caches)
            out[i], out[n_l + i] = on, de
            out[2 * n_l + np.array(self._rows_at(l), dtype=int)] = amp
        # a prediction that ends within a difference step (an onset leaving the window) has none
        return np.where(np.isfinite(out), out, 0.0)

    def _steps(self, x) -> np.ndarray:
        return np.asarray(self.scale, float) if len(self.scale) else np.maximum(np.abs(x), 1e-3)

    def _jacobian(self, x):
        """(onset row, decay row, amplitude rows) at this model's one caster length."""
        from ..model import kink_folds as kf
        from ..numerics.collocation import PeriodicMesh
        from . import sensitivity as sens

        (l,), size = self.ls, self._steps(x)
        onset, decay, amplitudes = self.predicted[l]
        d_onset = np.zeros(x.size)
        if np.isfinite(onset):
            d_onset = sens.residual_sensitivity(lambda y: np.array([self.onset(self.params(y), l)]), x, 1e-5 * size)[0]
        mesh = PeriodicMesh(self.cont.intervals, self.cont.degree)
        orbit = kf.Orbits(self.params(x), mesh).at(l)
        resolved = functools.cache(lambda: self._resolved_differences(x, size))
        fold = self.folds.get(l)
        if not np.isfinite(decay):
            d_decay = np.zeros(x.size)
        elif decay == onset:  # no fold: the onset is the decay
            d_decay = d_onset
        elif fold is not None and fold[1] == decay:
            try:
                d_decay = self._fold_row(x, orbit, *fold)
            except np.linalg.LinAlgError:  # a singular system at this fold: differences
                d_decay = resolved()[1]
        else:  # the fold solved is not the decay predicted (a section's fallback): differences
            d_decay = resolved()[1]
        d_amp, seen = np.zeros((len(self.points), x.size)), {}
        for k, (pt, A) in enumerate(zip(self.points, amplitudes, strict=True)):
            u = self.cycles.get(pt)
            if not np.isfinite(A):
                continue
            # a point measured in several runs is solved once a run, from the last: equal to ~1e-14
            if u is not None and abs(peak_amplitude(orbit, u) - A) <= 1e-9 * A:
                if pt not in seen:
                    F_theta = self._residual_sensitivity(x, orbit, u, pt[1], sens.REL_STEP * size)
                    try:
                        seen[pt], du = sens.amplitude_sensitivity(orbit, u, pt[1], F_theta, peak_amplitude)
                        self.tangents[pt] = (x.copy(), u, du)
                    except np.linalg.LinAlgError:  # the cycle sits on a fold: differences
                        seen[pt] = resolved()[2][k]
                d_amp[k] = seen[pt]
            else:
                d_amp[k] = resolved()[2][k]
        return d_onset, d_decay, d_amp

    def _residual_sensitivity(self, x, orbit, u, V, steps, sides=None):
        """∂F/∂x of the collocation residual at the fixed orbit u at V (`sensitivity`)."""
        from ..model.orbit import OrbitProblem
        from . import sensitivity as sens

        l, mesh = orbit.caster_length, orbit.mesh
        return sens.residual_sensitivity(lambda y: OrbitProblem(self.params(y), l, mesh).residual(u, V), x, steps, sides)

    def _fold_row(self, x, orbit, u, V):
        """dV/dx of the decay's fold (u, V): at a smooth minimum of V over A = Ω(0), or at a kink
        (`fold_kind`), the steps in x kept on the fold cycle's side of the kink surface."""
        from ..model import kink_folds as kf
        from . import sensitivity as sens

        split, h, h_grad = fold_kind(orbit, u, V, any_fold=True)
        l, N = orbit.caster_length, orbit.N
        size = self._steps(x)
        if h_grad is None:  # no kink condition (`fold_kind`): central differences, a smooth fold
            F_theta = self._residual_sensitivity(x, orbit, u, V, sens.REL_STEP * size, None)
            return sens.smooth_fold_sensitivity(orbit, u, V, F_theta)[0]
        h_theta = sens.residual_sensitivity(
            lambda y: np.array([kf.kink_margin(self.params(y), u, V, l, N, split)]), x, sens.REL_STEP * size
        )[0]
        steps, sides = sens.one_sided_steps(sens.REL_STEP * size, h, h_theta)
        F_theta = self._residual_sensitivity(x, orbit, u, V, steps, sides)
        d_V, _ = sens.smooth_fold_sensitivity(orbit, u, V, F_theta)
        if self.kinks.get(l) is not None:
            d_V = sens.kink_fold_sensitivity(orbit, u, V, F_theta, h_grad, h_theta)
        return d_V

    def _resolved_differences(self, x, steps):
        """(onset row, decay row, amplitude rows) by central differences of this caster length's
        predictions, each side solved again on a copy of the caches (the fallback where no solved
        orbit gives the derivative)."""
        on, de, amp = [], [], []
        for j in range(x.size):
            e = np.zeros(x.size)
            e[j] = 1e-5 * steps[j]
            (o1, d1, a1), (o0, d0, a0) = (self._at(self.ls[0])._predict(x + s * e) for s in (1.0, -1.0))
            on.append((o1[0] - o0[0]) / (2 * e[j]))
            de.append((d1[0] - d0[0]) / (2 * e[j]))
            amp.append((a1 - a0) / (2 * e[j]))
        return np.array(on), np.array(de), np.column_stack(amp) if self.points else np.zeros((0, x.size))

    def _at(self, l) -> SpeedModel:
        """The model at caster length l alone, with its caches there (a worker's task)."""
        here = {name: {k: v for k, v in getattr(self, name).items() if _length(k) == l} for name in CACHES}
        points = tuple(pt for pt in self.points if pt[0] == l)
        return SpeedModel(self.base, self.names, (l,), self.cont, self.hopf, points=points, scale=self.scale, **here)

    def caches(self) -> dict:
        """The caches by name (`CACHES`): what a worker's task sends back."""
        return {name: getattr(self, name) for name in CACHES}

    def _merge(self, caches: dict):
        for name, values in caches.items():
            getattr(self, name).update(values)

    def _predict(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.last_x = np.array(x, dtype=float)  # where the cycles' tangents predict from
        p = self.params(x)
        onsets, decays = self.speeds(x)
        onset_at = dict(zip(self.ls, onsets, strict=True))
        solved = {pt: self.amplitude(p, *pt, onset_at[pt[0]]) for pt in dict.fromkeys(self.points)}  # several runs' point once
        amplitudes = np.array([solved[pt] for pt in self.points])
        for i, l in enumerate(self.ls):
            self.predicted[l] = (onsets[i], decays[i], amplitudes[self._rows_at(l)])
        return onsets, decays, amplitudes

    def amplitude(self, p, l, V, onset: float) -> float:
        """ψ_max [rad] of the stable cycle at (V, l) on the branch above the fold (`folds[l]`,
        set by `speeds`): Newton at V from the cycle predicted along its tangent (`jacobian`'s),
        else from the last cycle there, else the branch followed
        from the fold cycle up to V. nan where there is none (no fold, V below it, the branch
        ends first). A cycle solved from a neighbour counts only on that branch (`_above_fold`,
        with this evaluation's onset [m/s])."""
        from ..model import kink_folds as kf
        from ..numerics.collocation import PeriodicMesh

        fold = self.folds.get(l)
        if fold is not None and V < fold[1]:
            return float("nan")
        orbit = kf.Orbits(p, PeriodicMesh(self.cont.intervals, self.cont.degree)).at(l)
        last = self.cycles.get((l, V))
        tangent = self.tangents.get((l, V))
        if tangent is not None and self.last_x is not None:  # the cycle predicted along its tangent
            x0, u0, du = tangent
            u, ok = orbit.solve(
                V,
                u0 + du @ (self.last_x - x0),
                tol=self.cont.newton_tol,
                max_iter=CHORD * PREDICTED_ITERATIONS,
                reuse=CHORD,
                stall=CHORD_STALL,
            )
            if ok and orbit.amplitude(u) > 0.5 * orbit.amplitude(u0) and _above_fold(orbit, u, V, fold, onset):
                self.cycles[(l, V)] = u
                return peak_amplitude(orbit, u)
        if last is not None:
            u, ok = orbit.solve(V, last, tol=self.cont.newton_tol, max_iter=CHORD * 20, reuse=CHORD, stall=CHORD_STALL)
            if ok and orbit.amplitude(u) > 0.5 * orbit.amplitude(last) and _above_fold(orbit, u, V, fold, onset):
                self.cycles[(l, V)] = u
                return peak_amplitude(orbit, u)
        if fold is None:
            return float("nan")
        u = self._cycle_from_fold(orbit, *fold, V)
        if u is None:
            return float("nan")
        self.cycles[(l, V)] = u
        return peak_amplitude(orbit, u)

    def _cycle_from_fold(self, orbit, u_fold, V_fold, V):
        """The cycle at V on the branch leaving the fold (u_fold, V_fold) towards larger
        amplitude: followed by pseudo-arclength continuation until it passes V, then solved at V
        from the two points around it; None where the branch does not reach V."""
        from ..numerics import continuation as cont
        from ..numerics.newton import NewtonOptions
        from .branches import HopfBranchProblem

        s = self.cont
        amplitude, period = orbit.amplitude(u_fold), float(u_fold[-1])
        options = cont.ContinuationOptions(
            step=s.step,
            step_max=s.step_max,
            step_min=s.step_min,
            max_points=s.max_points,
            p_min=V_fold - 0.5 * (V - V_fold) - 1e-3,
            p_max=V + 0.5 * (V - V_fold) + 1e-3,
            scale=np.append(orbit.scale(amplitude, period, u_fold), 0.05),
            newton=NewtonOptions(tol=s.newton_tol, max_iter=s.newton_max_iter, stall=2),
        )
        problem = HopfBranchProblem(orbit, 0.05 * amplitude)
        branch = cont.continue_branch(problem, u_fold, V_fold, np.append(u_fold, 0.0), options)
        pts = branch.u
        for k in range(1, len(pts)):
            (u0, V0), (u1, V1) = (pts[k - 1, :-1], pts[k - 1, -1]), (pts[k, :-1], pts[k, -1])
            if (V0 - V) * (V1 - V) <= 0 and V1 != V0:
                guess = u0 + (V - V0) / (V1 - V0) * (u1 - u0)
                u, ok = orbit.solve(V, guess, tol=s.newton_tol)
                return u if ok and orbit.amplitude(u) > 0.05 * amplitude else None
        return None

    def decay(self, p, l, onset) -> float:
        if not np.isfinite(onset):
            return float("nan")
        if self.folds.get(l) is not None:
            V = self._fold_from(p, l, *self.folds[l])
            if V is not None and V <= onset * (1 + 1e-6):
                return V
        elif l in self.folds and self._criticality(p, l, onset) == "super":
            return float(onset)  # still no fold: the section is not solved again
        return self._fold_of_section(p, l, onset)

    def _criticality(self, p, l, onset) -> str:
        """The Hopf point's criticality at the onset ('' where none is found there)."""
        from .branches import hopf_points_at

        near = [h for h in hopf_points_at(p, l, None, self.cont, self.hopf) if abs(h[0] - onset) <= 1e-6 * onset]
        return str(near[0][3]) if near else ""

    def _fold_from(self, p, l, u, V0):
        """The fold's speed from the last fold cycle u at V0, or None: where that fold was at a
        kink, Newton on its kink system (F = 0, h = 0) while the branch still turns there; else
        the least V over the cycles near u (`kink_folds.fold_on_line`)."""
        from ..model import kink_folds as kf
        from ..numerics.collocation import PeriodicMesh

        orbits = kf.Orbits(p, PeriodicMesh(self.cont.intervals, self.cont.degree))
        if self.kinks.get(l) is not None:
            found = self._kink_fold(orbits, l, u, V0, self.kinks[l])
            if found is not None:
                self.folds[l] = found
                return found[1]
        try:
            found = kf.fold_on_line(orbits, kf.LineProblem(orbits, (V0, l), (1.0, 0.0)), u, tol=FOLD_TOL)
        except (np.linalg.LinAlgError, ValueError):
            found = None
        if found is None:
            return None
        u, V = found[0], float(found[1])
        self.folds[l] = (u, V)
        self.kinks[l] = fold_kind(orbits.at(l), u, V)[0]
        return V

    def _kink_fold(self, orbits, l, u, V0, split):
        """(u, V) of the fold at a kink by Newton on F = 0, h = 0 from (u, V0) (x_split fixed), or
        None where it does not converge, the cycle collapses or the branch no longer turns at the
        kink there (`kink_folds.side_tangents`)."""
        from ..model import kink_folds as kf
        from ..numerics.newton import NewtonOptions

        problem = kf.KinkFoldProblem(orbits, split, self.cont.v_min, self.cont.v_max, 0.0)
        try:
            r, turns = kf.turning_kink(problem, np.append(u, V0), l, NewtonOptions(tol=1e-10, max_iter=8, stall=2))
        except (np.linalg.LinAlgError, ValueError):
            return None
        if not turns or orbits.at(l).amplitude(r.x[:-1]) < 0.5 * orbits.at(l).amplitude(u):
            return None
        return r.x[:-1], float(r.x[-1])

    def _fold_of_section(self, p, l, onset) -> float:
        """The section at l: the lowest fold of the branch born at the onset's Hopf point
        (the onset where it has none: a supercritical onset)."""
        from .branches import BRANCH_COLUMNS, SectionTask, continue_section, hopf_points_at

        rows, frames = continue_section(SectionTask(p, l, tuple(hopf_points_at(p, l, None, self.cont, self.hopf)), self.cont))
        b = pd.DataFrame(rows, columns=BRANCH_COLUMNS)
        born = b[np.isclose(b["V_hopf_start"], onset, rtol=1e-6, atol=0)]
        folds = born[(born["kind"] == "fold") & (born["V"] <= onset)]
        if folds.empty:
            self.folds[l] = None  # said by `_final_notes` where it holds at the estimate
            return float(onset)
        row = folds.loc[folds["V"].idxmin()]
        orbits = pd.concat(frames, ignore_index=True)
        o = orbits[(orbits["branch_id"] == row["branch_id"]) & (orbits["point"] == row["point"])]
        u = np.concatenate([o["Omega"].to_numpy(), o["psi"].to_numpy(), [row["T"]]])
        V = self._fold_from(p, l, u, float(row["V"]))
        return float(row["V"]) if V is None else V


def fold_kind(orbit, u, V, any_fold=False):
    """(x_split [m] or None, h, ∂h/∂(u, V)) of the fold cycle u at V: x_split where the fold is
    at a kink (its cycle on the kink surface, |h| ≤ KINK_MARGIN, and V's slope in A = Ω(0)
    there, from the bordered system, above CORNER_SLOPE × V: the branch turns at a corner), None
    for a smooth fold; any_fold: x_split either way (the kink margin's, for its derivatives)."""
    from ..model import kink_folds as kf
    from .sensitivity import smooth_fold_sensitivity

    p, l, N = orbit.params, orbit.caster_length, orbit.N
    if not kf.has_kink_condition(p):  # a tyre without the brush's kink condition: a smooth fold
        return None, float("nan"), None
    split = kf.split_between_zones(p, u, V, l, N)
    h, h_grad, _ = kf.kink_margin(p, u, V, l, N, split, gradient=True)
    at_kink = (
        abs(h) <= KINK_MARGIN and abs(smooth_fold_sensitivity(orbit, u, V, np.zeros((u.size, 0)))[1] * u[0]) > CORNER_SLOPE * V
    )
    return (split if at_kink or any_fold else None), h, h_grad


# SpeedModel's caches, each a dict keyed by the caster length or by a tuple that starts with it;
# a one-length model (`SpeedModel._at`) takes its length's entries and sends them back
CACHES = ("folds", "onset_range", "cycles", "predicted", "kinks", "tangents")


def _length(key) -> float:
    return key[0] if isinstance(key, tuple) else key


def _jacobian_at(item):
    """(`SpeedModel._jacobian`, the caches) of a one-length model (`SpeedModel._at`) at x."""
    model, x = item
    return model._jacobian(x), model.caches()


def _predict_at(item):
    """The caches (the prediction among them, `predicted`) of a one-length model at x, and the
    seconds that took."""
    model, x = item
    t0 = time.perf_counter()
    model._predict(x)
    return model.caches(), time.perf_counter() - t0


def _above_fold(orbit, u, V, fold, onset) -> bool:
    """Whether the cycle u at V lies on the branch above the decay's fold (u_fold, V_fold):
    between the fold and the onset, where the unstable cycles from the onset's Hopf point
    coexist with it, its amplitude is at least the fold cycle's (Newton from a neighbour's cycle
    can land on the unstable one: on the example at l = 0.15 m, 0.61 m/s, 0.0081 rad for 0.0131)."""
    if fold is None or not fold[1] <= V <= onset:
        return True
    return orbit.amplitude(u) >= orbit.amplitude(fold[0])


def peak_amplitude(orbit, u) -> float:
    """ψ_max [rad] of a cycle: the parabola's peak through the mesh's largest |ψ| and its two
    neighbours (smooth in the parameters, where the mesh's own maximum jumps between nodes)."""
    t = orbit.mesh.points
    psi = np.abs(orbit.split(u)[1])
    k = int(np.argmax(psi))
    n = psi.size
    idx = [(k - 1) % n, k, (k + 1) % n]
    tt = np.array([t[idx[0]] - (1.0 if k == 0 else 0.0), t[k], t[idx[2]] + (1.0 if k == n - 1 else 0.0)])
    a, b, c = np.polyfit(tt - t[k], psi[idx], 2)
    return float(c - b * b / (4 * a)) if a < 0 else float(psi[k])


@dataclass(frozen=True)
class FitData:
    """Measured rows: caster length l [m], run label, onset and decay speeds [m/s] and their
    standard deviations (1 where the file has none: `weighted` False)."""

    l: np.ndarray
    run: np.ndarray
    onset: np.ndarray
    decay: np.ndarray
    onset_std: np.ndarray
    decay_std: np.ndarray
    weighted: bool
    amplitudes: pd.DataFrame | None = None  # `measurements.read_amplitudes`' table

    @property
    def points(self) -> tuple:
        """(l, V) of the measured amplitudes."""
        a = self.amplitudes
        return () if a is None else tuple(zip(np.round(a["l"], 12).astype(float), a["V"].astype(float), strict=True))

    def amplitude_rows(self):
        """(measured ψ_max, std) [rad] arrays of the amplitude rows (empty without)."""
        a = self.amplitudes
        return (np.zeros(0), np.zeros(0)) if a is None else (a["psi_max"].to_numpy(float), a["psi_max_std"].to_numpy(float))

    @classmethod
    def from_table(cls, m: pd.DataFrame, amplitudes: pd.DataFrame | None = None) -> FitData:
        n = len(m)
        weighted = "V_onset_std" in m and "V_decay_std" in m
        std = {c: m[c].to_numpy(float) if c in m else np.ones(n) for c in ("V_onset_std", "V_decay_std")}
        for c, v in std.items():
            if weighted and not np.all(v > 0):
                rows = ", ".join(str(i + 1) for i in np.flatnonzero(~(v > 0))[:5])
                raise ShimmyInputError(f"measurements: column {c} must be positive to weigh the fit; row(s) {rows}")
        if amplitudes is not None:
            known = {float(v) for v in np.round(m["l"].to_numpy(float), 12)}
            alone = sorted({float(v) for v in np.round(amplitudes["l"], 12)} - known)
            if alone:
                raise ShimmyInputError(
                    f"amplitudes: l = {alone[0]:g} m has no onset and decay in the measurement file "
                    "(an amplitude is read off the branch above that caster length's fold)"
                )
        if amplitudes is not None and not weighted:
            raise ShimmyInputError(
                "measurements: amplitudes are weighed against the speeds by their standard deviations: "
                "the measurement file needs V_onset_std and V_decay_std too"
            )
        run = m["run"].astype(str).to_numpy() if "run" in m else np.full(n, "")
        return cls(
            m["l"].to_numpy(float),
            run,
            m["V_onset"].to_numpy(float),
            m["V_decay"].to_numpy(float),
            std["V_onset_std"],
            std["V_decay_std"],
            weighted,
            amplitudes,
        )

    @property
    def lengths(self) -> tuple:
        return tuple(sorted({float(v) for v in np.round(self.l, 12)}))

    def model_at_rows(self, ls, values) -> np.ndarray:
        index = {l: i for i, l in enumerate(ls)}
        return np.array([values[index[float(v)]] for v in np.round(self.l, 12)])


def residuals(data: FitData, ls, onsets, decays, amplitudes=()) -> np.ndarray:
    """Weighted residuals (measured - model) / std: the onsets, the decays, then the amplitudes."""
    r_on = (data.onset - data.model_at_rows(ls, onsets)) / data.onset_std
    r_de = (data.decay - data.model_at_rows(ls, decays)) / data.decay_std
    measured, std = data.amplitude_rows()
    return np.concatenate([r_on, r_de, (measured - np.asarray(amplitudes, float)) / std])


MISSING = 10.0  # weighted residual where the model has no onset or fold (outside its window)


def _weighted(data: FitData, ls, speeds) -> np.ndarray:
    """`residuals` with MISSING where the model has no onset, fold or cycle."""
    r = residuals(data, ls, *speeds)
    return np.where(np.isfinite(r), r, MISSING)


@dataclass
class Residuals:
    """The weighted residuals as a function of the free parameters (`_weighted`), with their
    Jacobian from the model's sensitivities (`SpeedModel.jacobian`): zero rows where the model
    has no onset, fold or cycle (a constant MISSING there)."""

    model: SpeedModel
    data: FitData

    def __call__(self, x) -> np.ndarray:
        return _weighted(self.data, self.model.ls, self.model.predict(x))

    def jac(self, x) -> np.ndarray:
        m, data = self.model, self.data
        J = m.jacobian(x)
        n_l = len(m.ls)
        on, de = (data.model_at_rows(m.ls, J[k * n_l : (k + 1) * n_l]) for k in (0, 1))
        _, std = data.amplitude_rows()
        rows = np.vstack([on / data.onset_std[:, None], de / data.decay_std[:, None], J[2 * n_l :] / std[:, None]])
        finite = np.isfinite(residuals(data, m.ls, *m.predict_last()))
        return np.where(finite[:, None], -rows, 0.0)


def _residual_function(model: SpeedModel, data: FitData) -> Residuals:
    return Residuals(model, data)


UNSEEN_SPEED = 1e-3  # m/s: a parameter doubled that moves the model speeds by less than this (in all) is not seen
UNSEEN_AMPLITUDE = 1e-3  # the same for amplitudes, relative to the measured ones


def unidentified(J, scale, std, unseen=None) -> np.ndarray:
    """Mask of the parameters the data cannot identify: those whose doubling moves the
    model's predictions by less than their `unseen` levels in all (per row; default
    UNSEEN_SPEED: J's rows are weighted by 1/std), and those with weight above NULL_WEIGHT in
    a right singular vector of J·diag(scale) whose singular value is below IDENTIFIED_RATIO of
    the largest (tied to another parameter)."""
    Js = J * scale
    level = np.full(J.shape[0], UNSEEN_SPEED) if unseen is None else np.asarray(unseen, float)
    unseen = np.linalg.norm(Js * (std / level)[:, None], axis=0) < 1.0
    _, sv, Vt = np.linalg.svd(Js[:, ~unseen], full_matrices=True) if (~unseen).any() else (None, np.zeros(0), np.zeros((0, 0)))
    out = unseen.copy()
    if sv.size:
        sv = np.concatenate([sv, np.zeros(Vt.shape[0] - sv.size)])
        weak = sv < IDENTIFIED_RATIO * sv.max()
        if weak.any():
            out[~unseen] = np.any(np.abs(Vt[weak]) > NULL_WEIGHT, axis=0)
    return out


@dataclass(frozen=True)
class FitResult:
    """parameters (PARAMETER_COLUMNS), residual rows (RESIDUAL_COLUMNS), the correlation matrix
    (rows and columns the free parameters), the estimates by name, the weighted RMS, notes and
    the onset curves of the start and the fitted model (`onset_curve`)."""

    parameters: pd.DataFrame
    residuals: pd.DataFrame
    correlation: pd.DataFrame
    estimates: dict
    rms: float
    notes: list
    curve: pd.DataFrame
    evaluations: int = 0  # calls of the model at a parameter value (all caster lengths and amplitude points each)


def fit_parameters(
    base: ModelParameters,
    measured: pd.DataFrame,
    free,
    bounds: dict,
    cont,
    hopf,
    starts=3,
    seed=0,
    units=None,
    progress=None,
    amplitudes: pd.DataFrame | None = None,
    profile: str = "check",
    executor=None,
) -> FitResult:
    """The weighted least-squares fit of the `free` parameters of `base` to the measurements
    (`measurements.read_measurements`'s table) and, where given, the measured amplitudes
    (`measurements.read_amplitudes`'). bounds: {name: (low, high)}; starts: the number of
    starting points (the config's values, then draws within ±10 % of them); progress(message):
    called between starts; profile (a weighted fit only): "check" the linearised intervals and
    say where they are unreliable, "auto" take those from the profile likelihood, "off";
    executor: each evaluation's caster lengths on its workers (the same numbers as here)."""
    from scipy.optimize import least_squares

    data = FitData.from_table(measured, amplitudes)
    names = tuple(free)
    x_start = np.array([float(getattr(base, n)) for n in names])
    lower = np.array([bounds[n][0] for n in names])
    upper = np.array([bounds[n][1] for n in names])
    scale = np.maximum(np.abs(x_start), 1e-3 * (upper - lower))
    model = SpeedModel(base, names, data.lengths, cont, hopf, points=data.points, executor=executor, scale=tuple(scale))
    f = _residual_function(model, data)
    start_speeds = model.predict(x_start)

    amp_measured, amp_std = data.amplitude_rows()
    std = np.concatenate([data.onset_std, data.decay_std, amp_std])
    unseen = np.concatenate([np.full(2 * len(data.l), UNSEEN_SPEED), UNSEEN_AMPLITUDE * amp_measured])
    hidden = unidentified(f.jac(x_start), scale, std, unseen)
    fit_idx = np.flatnonzero(~hidden)
    x_best = x_start.copy()
    if fit_idx.size:
        f_sub = restrict(f, x_start, fit_idx)
        rng = np.random.default_rng(seed)
        candidates = [x_start[fit_idx]]
        candidates += [x_start[fit_idx] * (1 + rng.uniform(-0.1, 0.1, fit_idx.size)) for _ in range(max(starts, 1) - 1)]
        best = None
        for k, y0 in enumerate(candidates):
            if progress:
                progress(f"start {k + 1} of {len(candidates)}")
            y0 = np.clip(y0, lower[fit_idx] + 1e-12 * scale[fit_idx], upper[fit_idx] - 1e-12 * scale[fit_idx])
            r = least_squares(
                f_sub,
                y0,
                bounds=(lower[fit_idx], upper[fit_idx]),
                x_scale=scale[fit_idx],
                jac=jac_option(f_sub),
                diff_step=1e-5,
                method="trf",
                xtol=1e-10,
                ftol=1e-10,
                gtol=1e-10,
                max_nfev=MAX_EVALUATIONS if k == 0 else MORE_STARTS_EVALUATIONS,
            )
            if best is None or r.cost < best.cost:
                best = r
        x_best[fit_idx] = best.x
    J = f.jac(x_best)
    hidden |= unidentified(J, scale, std, unseen)
    x_best[hidden] = x_start[hidden]  # what the data cannot see stays where it started
    fit_speeds = model.predict(x_best)
    J = f.jac(x_best)  # at x_best as it stands (its unidentified parameters back at their start)
    r_fit = _weighted(data, model.ls, fit_speeds)
    n_res, n_free = r_fit.size, int((~hidden).sum())
    dof = max(n_res - n_free, 1)
    s2 = 1.0 if data.weighted else float(r_fit @ r_fit) / dof
    cov = np.full((len(names), len(names)), np.nan)
    if n_free:
        Ji = J[:, ~hidden]
        try:
            cov_i = s2 * np.linalg.inv(Ji.T @ Ji)
            idx = np.flatnonzero(~hidden)
            cov[np.ix_(idx, idx)] = cov_i
        except np.linalg.LinAlgError:
            hidden[:] = True
    se = np.sqrt(np.diag(cov))
    profiled = {}
    if profile != "off" and data.weighted:  # without std the scale is the residuals' own: no check
        chi2 = float(r_fit @ r_fit)
        profiled = _profiled_intervals(f, x_best, hidden, cov, s2, chi2, lower, upper, scale, names, progress, profile == "auto")
    units = units or {}
    rows = []
    for j, n in enumerate(names):
        estimate, lo, hi, note = x_start[j], np.nan, np.nan, _hidden_note(n, names, hidden, bool(data.points))
        if profiled.get(j) is not None:
            lo, hi, at_bound = profiled[j]
            estimate, note = x_best[j], "95 % interval from the profile likelihood (the linearised one is unreliable here)"
            note += "; it reaches a bound" if at_bound else ""
        elif not hidden[j]:
            estimate, lo, hi, note = _interval(x_best[j], se[j], lower[j], upper[j])
            if j in profiled:
                note = "; ".join(filter(None, [note, UNRELIABLE]))
        rows.append(
            dict(
                zip(
                    PARAMETER_COLUMNS,
                    (n, x_start[j], estimate, se[j], lo, hi, not hidden[j], units.get(n, ""), note),
                    strict=True,
                )
            )
        )
    params = pd.DataFrame(rows, columns=PARAMETER_COLUMNS)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    correlation = pd.DataFrame(corr, columns=list(names)).assign(parameter=list(names))[["parameter", *names]]
    (on0, de0, amp0), (on1, de1, amp1) = start_speeds, fit_speeds
    res_rows = []
    for q, meas, std, m0, m1 in (
        ("onset", data.onset, data.onset_std, on0, on1),
        ("decay", data.decay, data.decay_std, de0, de1),
    ):
        m0r, m1r = data.model_at_rows(model.ls, m0), data.model_at_rows(model.ls, m1)
        for i in range(len(data.l)):
            res_rows.append(
                dict(
                    l=data.l[i],
                    run=data.run[i],
                    quantity=q,
                    V=np.nan,
                    measured=meas[i],
                    std=std[i] if data.weighted else np.nan,
                    model_start=m0r[i],
                    model_fit=m1r[i],
                    residual=meas[i] - m1r[i],
                )
            )
    runs = data.amplitudes["run"].to_numpy(str) if data.points and "run" in data.amplitudes else [""] * len(data.points)
    for i, (l, V) in enumerate(data.points):
        res_rows.append(
            dict(
                l=l,
                run=runs[i],
                quantity="amplitude",
                V=V,
                measured=amp_measured[i],
                std=amp_std[i],
                model_start=amp0[i],
                model_fit=amp1[i],
                residual=amp_measured[i] - amp1[i],
            )
        )
    res = pd.DataFrame(res_rows, columns=RESIDUAL_COLUMNS)
    notes = _final_notes(model, on1, de1)
    for l, V in sorted({pt for pt, a in zip(data.points, amp1, strict=True) if not np.isfinite(a)}):
        notes.append(f"l = {l:g} m, V = {V:g} m/s: the fitted model has no stable cycle there (below its fold or beyond)")
    bias = res[res["quantity"] == "onset"]["residual"]
    if len(bias) > 1:
        notes.append(
            f"measured onsets lie {bias.mean():+.4f} ± {bias.std(ddof=1) / np.sqrt(len(bias)):.4f} m/s from the fitted model's "
            "(a treadmill detects an onset late: a positive mean is its protocol's lag)"
        )
    rms = float(np.sqrt(np.mean(r_fit**2)))
    curve = onset_curve(model, x_start, x_best)
    estimates = dict(zip(names, params["estimate"].astype(float), strict=True))
    return FitResult(params, res, correlation, estimates, rms, notes, curve, model.evaluations)


UNRELIABLE = (
    "the linearised interval is unreliable here (χ² at its ends is off the linear prediction by more than 25 %): "
    "--profile auto takes it from the profile likelihood (minutes)"
)


def _profiled_intervals(f, x_best, hidden, cov, s2, chi2_min, lower, upper, scale, names, progress=None, compute=True) -> dict:
    """{parameter index: (low, high, reaches a bound) or None} of the identified parameters
    whose linearised interval is unreliable (`profile.linear_is_reliable`): with compute, from
    the profile likelihood over the other identified parameters (None where that is not
    found); without, None (the check alone)."""
    from .profile import linear_is_reliable, profile_interval

    idx = np.flatnonzero(~hidden)
    if not idx.size or not np.all(np.isfinite(cov[np.ix_(idx, idx)])):
        return {}

    f_id = restrict(f, x_best, idx)
    cov_i, out = cov[np.ix_(idx, idx)], {}
    for k, j in enumerate(idx):
        if linear_is_reliable(f_id, x_best[idx], k, cov_i, s2, chi2_min):
            continue
        out[j] = None
        if not compute:
            continue
        if progress:
            progress(f"profile likelihood of {names[j]}")
        args = (np.sqrt(cov_i[k, k]), s2, chi2_min, lower[idx], upper[idx], scale[idx], cov_i)
        out[j] = profile_interval(f_id, x_best[idx], k, *args)
    return out


CURVE_POINTS = 41


def onset_curve(model: SpeedModel, x_start, x_fit) -> pd.DataFrame:
    """The onset speed of the start and the fitted model on CURVE_POINTS caster lengths over
    the measured span (widened by a tenth; one length: ±10 %): l, V_onset_start, V_onset_fit."""
    lo, hi = min(model.ls), max(model.ls)
    pad = 0.1 * (hi - lo) if hi > lo else 0.1 * lo
    ls = np.linspace(max(lo - pad, 1e-4), hi + pad, CURVE_POINTS)
    p0, p1 = model.params(x_start), model.params(x_fit)
    return pd.DataFrame(dict(l=ls, V_onset_start=[model.onset(p0, l) for l in ls], V_onset_fit=[model.onset(p1, l) for l in ls]))


TONGUE_JUMP = 1.25  # onsets met at one caster length over this ratio apart: another tongue was met


def _final_notes(model: SpeedModel, onsets, decays) -> list[str]:
    """What the fitted model says at each caster length where it is not a plain onset and
    fold: no loss of stability in the window, a supercritical onset (decay = onset), an onset
    that moved to another tongue between iterates."""
    out = []
    for l, on, de in zip(model.ls, onsets, decays, strict=True):
        if not np.isfinite(on):
            out.append(f"l = {l:g} m: the fitted model does not lose stability in the speed window")
        elif de == on:
            out.append(f"l = {l:g} m: no fold below the onset {on:.4g} m/s (supercritical there): decay = onset")
        lo, hi = model.onset_range.get(l, (on, on))
        if hi > TONGUE_JUMP * lo:
            out.append(
                f"l = {l:g} m: the onset moved between tongues during the fit ({lo:.4g} to {hi:.4g} m/s); "
                f"at the estimate {on:.4g} m/s"
            )
    return out


def _interval(estimate, se, low, high):
    """(estimate, 95 % low, high, note) of an identified parameter: est ± 1.96 se, clipped to
    the bounds [low, high] where it reaches them (said so)."""
    lo, hi, note = estimate - Z95 * se, estimate + Z95 * se, ""
    if lo < low or hi > high:
        note = "the linearised interval reaches a bound: clipped to it"
        lo, hi = max(lo, low), min(hi, high)
    if np.isclose(estimate, low) or np.isclose(estimate, high):
        note = "the estimate sits on a bound"
    return estimate, lo, hi, note


def _hidden_note(name, names, hidden, amplitudes=False) -> str:
    others = [n for n, h in zip(names, hidden, strict=True) if h and n != name]
    if amplitudes and name in ("mu", "Fz"):
        why = "the amplitudes see mu and Fz only as their product mu Fz (speeds see neither)"
    else:
        why = {
            "mu": "onset and fold speeds do not depend on mu (amplitudes scale with mu Fz)",
            "Fz": "onset and fold speeds do not depend on Fz (amplitudes scale with mu Fz)",
        }.get(name, "the measured data do not change with it independently of the other free parameters")
    return "not identified: " + why + (f"; tied to {', '.join(others)}" if others else "")
