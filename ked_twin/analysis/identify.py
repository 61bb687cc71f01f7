"""Fit each candidate effect, score it on held-out cycles, choose one or say none.

Every effect of EFFECTS.md is fitted on the mean of the fitted cycles by least squares, from
starting points the residual's shape suggests: effects that enter linearly for small sizes
(speed ripple, unbalance, gravity, load, profile error, meshing) are first solved on their
linear sensitivities over a grid of their discrete or positional parameters, the drifted
parameters (J2, k4, Mf2, g3) by a bounded scalar search; the best start is then refined on the
full nonlinear model. Scoring is on the evaluated cycles only, which the fit never saw.

Selection (a held-out margin): an effect is named only if, on the evaluated cycles, it removes
at least half of the nominal model's mean-square error above the noise floor (the measured
cycles' spread about their own mean), and the nominal error stands clearly above that floor.
Accelerations in rad/s^2 (a_t / R_a).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from ..model import effects
from ..model.effects import Effect
from ..model.integrate import C, steady_state
from ..model.machine import Machine
from .compare import TWO_PI, align_to_tacho

N_GRID = 720


@dataclass
class CycleData:
    """Measured cycles on N uniform instants of each cycle (rad/s^2), split fit / evaluate."""

    fit: np.ndarray       # (k_fit, N)
    eval: np.ndarray      # (k_eval, N)
    rpm_fit: float
    rpm_eval: float
    spread: float         # cycle-to-cycle rms spread about the mean, relative to its rms

    @property
    def fit_mean(self) -> np.ndarray:
        return self.fit.mean(axis=0)


def split_cycles(cycles: np.ndarray, rpms: np.ndarray) -> CycleData:
    """First 60 % of the cycles to fit, the rest to evaluate (time order: no leakage)."""
    k = cycles.shape[0]
    k_fit = min(max(1, round(0.6 * k)), k - 1)
    fit, ev = cycles[:k_fit], cycles[k_fit:]
    mean = cycles.mean(axis=0)
    spread = float(np.sqrt(np.mean((cycles - mean) ** 2)) / np.sqrt(np.mean(mean**2)))
    return CycleData(fit, ev, float(np.mean(rpms[:k_fit])), float(np.mean(rpms[k_fit:])), spread)


class Evaluator:
    """The twin's steady cycle on the measurement's grid, for an effect; warm-started, cached."""

    def __init__(self, m: Machine, rpm: float, n: int = N_GRID):
        self.m, self.rpm, self.n = m, rpm, n
        ss = steady_state(m, rpm)
        self.x0 = ss.x0
        self.nominal_periodic = ss.periodic
        self.nominal_change = ss.change
        self.evals = 0
        self._cache: dict[tuple, np.ndarray] = {}
        self.nominal, self.gamma5, self.alpha2 = self._cycle(ss.cycle)

    def _cycle(self, rec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ddgamma5, gamma5, cam angle) of a recorded cycle on n instants from the pulse."""
        T = 60.0 / self.rpm
        tau, rows, cam = align_to_tacho(rec, self.rpm)
        grid = np.arange(self.n) * T / self.n
        acc, g5 = (np.interp(grid, tau, rows[:, C[c]], period=T) for c in ("ddgamma5", "gamma5"))
        return acc, g5, np.interp(grid, tau, cam)

    def predict(self, effect: Effect | None) -> np.ndarray:
        """Model rocker acceleration as the accelerometer would report it / R_a (rad/s^2)."""
        if effect is None:
            return self.nominal
        key = (effect.name, *sorted(effect.parameters.items()))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        self.evals += 1
        if effect.name == "sensor_gravity":  # a measurement effect: the dynamics are nominal
            out = effects.measure(effect, self.gamma5, self.nominal, self.m.R_a) / self.m.R_a
        else:
            m2, p, nodes = effects.apply(self.m, self.rpm, effect)
            ss = steady_state(m2, self.rpm, p=p, tab=nodes, x0=self.x0, max_newton=6,
                              check_cycles=2)
            if ss.change > max(5e-3, 3 * self.nominal_change):  # far from the nominal orbit:
                # start over from the machine at rest
                cold = steady_state(m2, self.rpm, p=p, tab=nodes, max_newton=8, check_cycles=2)
                ss = cold if cold.change < ss.change else ss
            acc, g5, _ = self._cycle(ss.cycle)
            out = effects.measure(effect, g5, acc, self.m.R_a) / self.m.R_a
        if len(self._cache) > 4096:
            self._cache.clear()
        self._cache[key] = out
        return out


@dataclass
class Fit:
    name: str
    parameters: dict[str, float]
    fit_nrmse: float
    eval_nrmse: float = float("nan")
    seconds: float = 0.0
    evals: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def effect(self) -> Effect:
        return Effect(self.name, self.parameters)


def nrmse(meas: np.ndarray, pred: np.ndarray) -> float:
    """rms(measured - model) / rms(measured) over all rows of meas (cycles)."""
    meas = np.atleast_2d(meas)
    return float(np.sqrt(np.mean((meas - pred) ** 2)) / np.sqrt(np.mean(meas**2)))


# --- the fitting strategies --------------------------------------------------------------

def _refine(ev: Evaluator, target: np.ndarray, name: str, names: list[str], x0: list[float],
            lo: list[float], hi: list[float], fixed: dict[str, float],
            max_nfev: int = 40, diff_step: float = 0.05) -> dict[str, float]:
    """Least squares on the full model from x0, within bounds; fixed parameters stay.

    The model's steady cycle carries the shooting's own ~0.1 % noise, so gradients are taken
    with a coarse relative step (diff_step), not at machine precision.
    """
    scale = np.maximum(np.abs(np.array(hi) - np.array(lo)), 1e-12)
    x0 = np.clip(x0, lo, hi)

    def params(x):
        return {**fixed, **dict(zip(names, (float(v) for v in x), strict=True))}

    def resid(x):
        return (ev.predict(Effect(name, params(x))) - target) / np.sqrt(target.size)

    r = least_squares(resid, x0, bounds=(lo, hi), x_scale=scale, diff_step=diff_step,
                      max_nfev=max_nfev)
    best = r.x if r.cost <= 0.5 * np.sum(resid(x0) ** 2) else x0
    return params(best)


def _coordinate(ev: Evaluator, target: np.ndarray, name: str, params: dict[str, float],
                bounds: dict[str, tuple[float, float]], sweeps: int = 2) -> dict[str, float]:
    """Bounded 1-D searches over one parameter at a time: robust where the cost is rough
    (window edges that move by whole integration steps), where gradients mislead."""
    p = dict(params)
    best = _sse(ev, target, name, p)
    for _ in range(sweeps):
        for k, (lo, hi) in bounds.items():
            def cost(v, k=k):
                return _sse(ev, target, name, {**p, k: float(v)})
            r = minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                                options={"xatol": 1e-3 * (hi - lo), "maxiter": 12})
            if r.fun < best:
                best, p[k] = float(r.fun), float(r.x)
    return p


def _linear(ev: Evaluator, make: Callable[[float], Effect], probe: float) -> np.ndarray:
    """Response of the model to an effect of size `probe`, per unit size."""
    return (ev.predict(make(probe)) - ev.nominal) / probe


def _lsq(cols: list[np.ndarray], r: np.ndarray) -> tuple[np.ndarray, float]:
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, r, rcond=None)
    return coef, float(np.sum((r - A @ coef) ** 2))


def fit_scalar(ev, target, name, pname, lo, hi, log=True, n_grid=8):
    def cost(v):
        return _sse(ev, target, name, {pname: v})

    grid = np.geomspace(lo, hi, n_grid) if log else np.linspace(lo, hi, n_grid)
    costs = [cost(v) for v in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
    if log:
        r = minimize_scalar(lambda u: cost(math.exp(u)), bounds=(math.log(a), math.log(b)),
                            method="bounded", options={"xatol": 1e-3, "maxiter": 14})
        v = math.exp(r.x)
    else:
        r = minimize_scalar(cost, bounds=(a, b), method="bounded",
                            options={"xatol": 1e-3 * (hi - lo), "maxiter": 14})
        v = r.x
    return {pname: float(v if cost(v) <= costs[i] else grid[i])}


def fit_phase_pair(ev, target, size_name, make, probe, size_hi, extra=None):
    """Effects of the form size*sin(x + phase): linear in (size cos phase, size sin phase)."""
    extra = extra or {}
    r = target - ev.nominal
    s0 = _linear(ev, lambda a: make(a, 0.0), probe)
    s90 = _linear(ev, lambda a: make(a, math.pi / 2), probe)
    (u, w), sse = _lsq([s0, s90], r)
    size = float(min(math.hypot(u, w), size_hi))
    phase = float(math.atan2(w, u) % TWO_PI)
    return {size_name: size, "phase": phase, **extra}, sse


def fit_ripple(ev, target):
    best = []
    for order in range(1, 13):
        def make(a, ph, order=order):
            return Effect("input_speed_ripple", {"amplitude": a, "order": order, "phase": ph})
        p, sse = fit_phase_pair(ev, target, "amplitude", make, 3e-3, 2e-2,
                                {"order": order})
        best.append((sse, p))
    best.sort(key=lambda b: b[0])
    out = []
    for _, p in best[:3]:
        q = _refine(ev, target, "input_speed_ripple", ["amplitude", "phase"],
                    [p["amplitude"], p["phase"]], [0.0, p["phase"] - math.pi],
                    [2e-2, p["phase"] + math.pi], {"order": p["order"]}, max_nfev=25)
        q["phase"] %= TWO_PI
        out.append(q)
    return min(out, key=lambda q: _sse(ev, target, "input_speed_ripple", q))


def fit_unbalance(ev, target):
    def make(t, ph):
        return Effect("rocker_unbalance", {"torque": t, "phase": ph})
    p, _ = fit_phase_pair(ev, target, "torque", make, 0.3, 5.0)
    q = _refine(ev, target, "rocker_unbalance", ["torque", "phase"], [p["torque"], p["phase"]],
                [0.0, p["phase"] - math.pi], [5.0, p["phase"] + math.pi], {}, max_nfev=20)
    t, ph = q["torque"], q["phase"]
    q = _coordinate(ev, target, "rocker_unbalance", q, {
        "torque": (0.3 * t, min(3.0 * t + 0.1, 5.0)), "phase": (ph - 1.0, ph + 1.0)})
    q["phase"] %= TWO_PI
    return q


def fit_gravity(ev, target):
    r = target - ev.nominal
    (u, w), _ = _lsq([np.cos(ev.gamma5), np.sin(ev.gamma5)], r)
    return {"phase": float(math.atan2(-w, u) % TWO_PI)}


def _grid_linear(ev, target, name, pnames, size_name, probe, grid, size_hi):
    """Over a grid of the positional or discrete parameters, the size on its linear
    sensitivity: the grid point and size that fit the residual best."""
    r = target - ev.nominal
    best = None
    for values in grid:
        fixed = dict(zip(pnames, values, strict=True))
        s = _linear(ev, lambda v, fixed=fixed: Effect(name, {size_name: v, **fixed}), probe)
        (c,), sse = _lsq([s], r)
        if best is None or sse < best[0]:
            best = (sse, {size_name: float(np.clip(c, -size_hi, size_hi)), **fixed})
    return best[1]


def residual_jumps(ev: Evaluator, target: np.ndarray, k: int = 6) -> list[tuple[float, float]]:
    """(cam angle deg, size rad/s^2) of the k largest steps in the residual, 3 deg apart.

    A torque switched on or off on J5 steps the rocker acceleration by T / J5 at once: the
    edges of a process-load window stand out as the residual's largest jumps.
    """
    r = target - ev.nominal
    dr = np.abs(np.roll(r, -1) - r)
    ang = np.degrees(ev.alpha2)
    out: list[tuple[float, float]] = []
    for i in np.argsort(dr)[::-1]:
        a = float(ang[(i + 1) % r.size])
        if all(abs((a - b + 180) % 360 - 180) > 3.0 for b, _ in out):
            out.append((a, float(dr[i])))
        if len(out) == k:
            break
    return out


def fit_process_load(ev, target):
    """A Coulomb load sticks in the dwells: far from linear, so candidates run the full model.

    Windows start and end at the residual's largest jumps (residual_jumps), with the torque the
    jump implies; a coarse grid backs them up.
    """
    J5 = ev.m.J5
    jumps = residual_jumps(ev, target)
    cands = []
    for a, size in jumps:
        for b, _ in jumps:
            w = (b - a) % 360
            if 5.0 < w < 180.0:
                for f in (0.7, 1.0, 1.4):
                    cands.append({"torque": min(f * size * J5, 10.0), "from_deg": a,
                                  "to_deg": a + w})
    cands += [{"torque": 1.2, "from_deg": float(a), "to_deg": float(a + w)}
              for a in range(0, 360, 30) for w in (30, 60, 120)]
    p = min(cands, key=lambda c: _sse(ev, target, "process_load", c))
    a, b = p["from_deg"], p["to_deg"]
    q = _coordinate(ev, target, "process_load", p, {
        "torque": (0.0, min(3 * p["torque"] + 0.5, 10.0)), "from_deg": (a - 8, a + 8),
        "to_deg": (b - 8, b + 8)}, sweeps=3)
    q["from_deg"] %= 360.0
    q["to_deg"] %= 360.0
    return q


def fit_profile(ev, target):
    windows = [(c, w) for c in range(0, 360, 5) for w in (8.0, 16.0, 32.0)]
    p = _grid_linear(ev, target, "cam_profile_error", ["center_deg", "width_deg"], "height",
                     1e-3, windows, 5e-3)
    c, w = p["center_deg"], p["width_deg"]
    return _coordinate(ev, target, "cam_profile_error", p, {
        "height": (-5e-3, 5e-3), "center_deg": (c - 6, c + 6),
        "width_deg": (max(2.0, w / 2), w * 2)}, sweeps=3)


def fit_meshing(ev, target):
    p = _grid_linear(ev, target, "belt_meshing", ["element", "teeth"], "amplitude", 1e-4,
                     [(e, t) for e in (1, 2, 4) for t in range(10, 61)], 2e-3)
    # a negative amplitude is the same error half a tooth on: keep the sign the fit wants
    q = _refine(ev, target, "belt_meshing", ["amplitude"], [p["amplitude"]], [-2e-3], [2e-3],
                {"teeth": p["teeth"], "element": p["element"]}, max_nfev=15)
    return q


def _sse(ev, target, name, params):
    return float(np.sum((ev.predict(Effect(name, params)) - target) ** 2))


FITTERS: dict[str, Callable[[Evaluator, np.ndarray], dict[str, float]]] = {
    "cam_backlash": lambda ev, t: fit_scalar(ev, t, "cam_backlash", "g3", 1e-4, 6e-3),
    "input_speed_ripple": fit_ripple,
    "rocker_unbalance": fit_unbalance,
    "sensor_gravity": fit_gravity,
    "process_load": fit_process_load,
    "cam_profile_error": fit_profile,
    "belt_meshing": fit_meshing,
    "flywheel_change": lambda ev, t: fit_scalar(ev, t, "flywheel_change", "J2", 0.03, 0.45),
    "belt_stiffness_loss": lambda ev, t: fit_scalar(ev, t, "belt_stiffness_loss", "k4", 300.0,
                                                    6000.0),
    "friction_increase": lambda ev, t: fit_scalar(ev, t, "friction_increase", "Mf2", 0.0, 6.0,
                                                  log=False),
}


@dataclass
class Identification:
    data: CycleData
    nominal_fit: float
    nominal_eval: float
    nominal_rms: float
    fits: list[Fit]
    chosen: Fit | None
    reason: str
    after_rms: float
    evaluator_fit: Evaluator
    evaluator_eval: Evaluator


def identify(m: Machine, data: CycleData, progress: Callable[[str], None] | None = None,
             candidates: tuple[str, ...] = effects.NAMES,
             ev_fit: Evaluator | None = None) -> Identification:
    """Fit every candidate on data.fit, score on data.eval, choose by the held-out margin.

    ev_fit: the Evaluator of m at data.rpm_fit, when the caller has built it already."""
    say = progress or (lambda s: print(s, file=sys.stderr))
    ev_fit = ev_fit or Evaluator(m, data.rpm_fit)
    ev_eval = ev_fit if abs(data.rpm_eval - data.rpm_fit) < 1e-3 else Evaluator(m, data.rpm_eval)
    target = data.fit_mean
    nom_fit = nrmse(data.fit, ev_fit.nominal)
    nom_eval = nrmse(data.eval, ev_eval.nominal)
    say(f"nominal twin: nrmse {nom_fit:.4f} on fitted cycles, {nom_eval:.4f} on evaluated")
    fits = []
    for name in candidates:
        t0, e0 = time.perf_counter(), ev_fit.evals
        try:
            params = FITTERS[name](ev_fit, target)
            f = Fit(name, params, nrmse(data.fit, ev_fit.predict(Effect(name, params))))
            f.eval_nrmse = nrmse(data.eval, ev_eval.predict(f.effect))
        except Exception as e:  # a candidate that cannot be fitted is reported, not fatal
            f = Fit(name, {}, float("inf"), float("inf"), notes=[f"fit failed: {e}"])
        f.seconds = time.perf_counter() - t0
        f.evals = ev_fit.evals - e0
        fits.append(f)
        say(f"  {name:20s} eval nrmse {f.eval_nrmse:.4f}  ({f.seconds:.2f} s, {f.evals} model "
            f"runs) {_fmt(f.parameters)}")
    fits.sort(key=lambda f: f.eval_nrmse)
    chosen, reason = choose(nom_eval, fits, data.spread)
    rms_meas = float(np.sqrt(np.mean(data.eval**2)))
    after = chosen.eval_nrmse if chosen else nom_eval
    return Identification(data, nom_fit, nom_eval, nom_eval * rms_meas, fits, chosen, reason,
                          after * rms_meas, ev_fit, ev_eval)


def choose(nominal: float, fits: list[Fit], spread: float) -> tuple[Fit | None, str]:
    """The held-out margin rule (module docstring)."""
    floor = spread**2
    mse0 = nominal**2
    if not fits or not math.isfinite(fits[0].eval_nrmse):
        return None, "no candidate could be fitted"
    best = fits[0]
    if mse0 < 1.5 * floor + 1e-6:
        return None, (f"the nominal error ({nominal:.4f}) is within the cycle-to-cycle noise "
                      f"floor ({spread:.4f}): nothing to explain")
    excess = mse0 - floor
    gain = mse0 - best.eval_nrmse**2
    if gain < 0.5 * excess:
        return None, (f"the best candidate, {best.name}, removes only {100 * gain / excess:.0f} % "
                      f"of the error above the noise floor on evaluated cycles (needs 50 %)")
    return best, (f"{best.name} removes {100 * gain / excess:.0f} % of the nominal error above "
                  f"the noise floor on evaluated cycles")


def _fmt(p: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in p.items())
