"""Fitting one effect on top of a model: a global search the residual drives, then a local one.

Each fitter takes `ev` (an evaluation.View or Stack: `.nominal` is the model so far, `.predict(e)`
the model with effect e added) and the target (the mean of the fitted cycles, rad/s^2), and
returns the effect's parameters. Positional and discrete parameters (window, centre, width,
order, teeth, element) are searched globally: cheap screens (regressors built from the model's
own trajectory, or superposed sector responses) rank the whole range, the best few are sized on
their linear sensitivity, and the best of those on the full model is refined locally. Bounds are
the effect's own (effects.SPECS). A fitter asks dear(stage) before a costly stage (another
start, a grid, a refinement of a hopeless start): a round's race (selection._fit_all) runs every
fitter first without them, and again in full only where the candidate can still matter.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from functools import partial

import numpy as np
from scipy.optimize import least_squares, minimize, minimize_scalar

from ..model.effects import Effect, bounds
from ..model.modal import natural_frequencies
from .evaluation import FitView, View

TWO_PI = 2.0 * math.pi

# a round's race (selection._fit_all): each fitter runs first without its dear stages (another
# start, a grid), noting each it skipped; the round runs those only where they can still matter
_SKIPPED: ContextVar[list[str] | None] = ContextVar("skipped", default=None)


# stages that stay coarse inside coarse_drifts(), skipped without a note: a drift's fine grid,
# where a pair scan refits the second effect at each size of the first
COARSE_STAGES = frozenset({"the flywheel's fine grid"})
_COARSE: ContextVar[bool] = ContextVar("coarse", default=False)


def dear(stage: str) -> bool:
    """Whether a fitter may run its dear stage `stage` now: always, except inside first_pass(),
    which notes the stage as skipped instead, and for COARSE_STAGES inside coarse_drifts()."""
    if stage in COARSE_STAGES and _COARSE.get():
        return False
    skipped = _SKIPPED.get()
    if skipped is None:
        return True
    skipped.append(stage)
    return False


@contextmanager
def first_pass() -> Iterator[list[str]]:
    """Within (in this thread): fitters skip their dear stages; yields the stages skipped."""
    skipped: list[str] = []
    token = _SKIPPED.set(skipped)
    try:
        yield skipped
    finally:
        _SKIPPED.reset(token)


@contextmanager
def coarse_drifts() -> Iterator[None]:
    """Within (in this thread): the COARSE_STAGES are skipped, as part of the fit."""
    token = _COARSE.set(True)
    try:
        yield
    finally:
        _COARSE.reset(token)


def sse(ev: FitView, target: np.ndarray, name: str, params: dict[str, float]) -> float:
    """Sum of squared errors of the model with the effect against the target."""
    return float(np.sum((ev.predict(Effect(name, params)) - target) ** 2))


def _lsq(cols: list[np.ndarray], r: np.ndarray) -> tuple[np.ndarray, float]:
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, r, rcond=None)
    return coef, float(np.sum((r - A @ coef) ** 2))


def _linear(ev: FitView, make: Callable[[float], Effect], probe: float) -> np.ndarray:
    """Response of the model to an effect of size `probe`, per unit size."""
    return (ev.predict(make(probe)) - ev.nominal) / probe


def normalized_lsq(resid: Callable[[np.ndarray], np.ndarray], x0: Sequence[float] | np.ndarray,
                   lo: Sequence[float] | np.ndarray, hi: Sequence[float] | np.ndarray,
                   max_nfev: int, step: float = 0.01) -> np.ndarray:
    """least_squares over x in [lo, hi], in coordinates scaled to [0, 1]: finite-difference
    steps are a share of each range, whatever its units (an angle near 120 deg, a height of
    1e-3 rad). The model's steady cycle carries the shooting's ~0.1 % noise: steps stay coarse."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    span = np.maximum(hi - lo, 1e-300)
    u0 = np.clip((np.asarray(x0, float) - lo) / span, 0.0, 1.0)

    def f(u):
        return resid(lo + u * span)

    r0 = f(u0)
    r = _lsq_abs(f, u0, step, max_nfev)
    return lo + (r if float(np.sum(f(r) ** 2)) <= float(np.sum(r0**2)) else u0) * span


def polish(resid: Callable[[np.ndarray], np.ndarray], x0: Sequence[float] | np.ndarray,
           lo: Sequence[float] | np.ndarray, hi: Sequence[float] | np.ndarray,
           max_nfev: int) -> np.ndarray:
    """Nelder-Mead from x0 on a simplex of 3 % of each value (at least 0.5 % of its range),
    within bounds: where impacts make the cost rough on the scale of a finite-difference step,
    least squares stalls short of the optimum and a simplex does not."""
    x0, lo, hi = (np.asarray(v, float) for v in (x0, lo, hi))
    h = np.maximum(0.03 * np.abs(x0), 0.005 * (hi - lo))
    h = np.where(x0 + h <= hi, h, -h)

    def cost(x):
        return float(np.sum(resid(np.clip(x, lo, hi)) ** 2))

    simplex = np.vstack([x0, x0 + np.diag(h)])
    r = minimize(cost, x0, method="Nelder-Mead",
                 options={"initial_simplex": simplex, "maxfev": max_nfev, "xatol": 1e-4,
                          "fatol": 1e-12})
    x = np.clip(r.x, lo, hi)
    return x if cost(x) < cost(x0) else x0


def _lsq_abs(f, u0, step, max_nfev):
    """least_squares with an absolute finite-difference step (in the scaled coordinates)."""
    def jac(u):
        f0 = f(u)
        J = np.empty((f0.size, u.size))
        for i in range(u.size):
            h = step if u[i] + step <= 1.0 else -step
            up = u.copy()
            up[i] += h
            J[:, i] = (f(up) - f0) / h
        return J
    return least_squares(f, u0, jac=jac, bounds=(0.0, 1.0), max_nfev=max_nfev,
                         xtol=1e-5, ftol=1e-7).x


def refine(ev: FitView, target: np.ndarray, name: str, names: list[str], x0: list[float],
           lo: list[float], hi: list[float], fixed: dict[str, float],
           max_nfev: int = 30) -> dict[str, float]:
    """Least squares on the full model from x0, within bounds; fixed parameters stay. Each
    point is solved from x0's settled state (a local search: small changes of that machine)."""
    def params(x):
        return {**fixed, **dict(zip(names, (float(v) for v in x), strict=True))}

    ev = ev.near(Effect(name, params(x0)))

    def resid(x):
        return (ev.predict(Effect(name, params(x))) - target) / math.sqrt(target.size)

    return params(normalized_lsq(resid, x0, lo, hi, max_nfev))


def coordinate(ev: FitView, target: np.ndarray, name: str, params: dict[str, float],
               box: dict[str, tuple[float, float]], sweeps: int = 2) -> dict[str, float]:
    """Bounded 1-D searches over one parameter at a time: robust where the cost is rough
    (window edges that move by whole integration steps), where gradients mislead."""
    p = dict(params)
    best = sse(ev, target, name, p)
    for _ in range(sweeps):
        for k, (lo, hi) in box.items():
            def cost(v, k=k):
                return sse(ev, target, name, {**p, k: float(v)})
            r = minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                                options={"xatol": 1e-3 * (hi - lo), "maxiter": 12})
            if r.fun < best:
                best, p[k] = float(r.fun), float(r.x)
    return p


SCALAR_FINE = 9  # points of a linear drift's fine grid over the coarse grid's best bracket


def fit_scalar(ev: FitView, target: np.ndarray, name: str, log: bool = True,
               n_grid: int = 8, brackets: int = 1) -> dict[str, float]:
    """A drifted parameter of the machine: a grid over its range, then, over the best point's
    bracket, a bounded search (log) or a smoothed fine grid (_smoothed_minimum, linear), and
    another over a quarter of the bracket round its answer, where the response is nearer a
    quadratic (at 334.5 rpm Mf2 2.31 after the first, 2.17 after the second, the truth 2.18).
    brackets: log only, the bounded search in each of the grid's best few local minima, and
    once more round the best answer over a quarter of a grid step (a resonance makes a narrow
    hole: at 395 rpm a flywheel of 0.163 kg m^2 leaves 0.005 at the truth and 0.59-0.77 from
    5 % either side, and the grid's best was a shallow 0.63 at 0.04; at 391 rpm the hole is
    1 % wide, and the search over the whole bracket stopped 0.5 % off, at 0.038)."""
    (pname, (lo, hi)), = bounds(name).items()
    lo_g = max(lo, 1e-5) if log else lo

    def cost(v):
        return sse(ev, target, name, {pname: float(v)})

    grid = np.geomspace(lo_g, hi, n_grid) if log else np.linspace(lo, hi, n_grid)
    costs = [cost(v) for v in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
    if not log:
        v = _smoothed_minimum(ev, target, name, pname, a, b)
        w = 0.25 * (b - a)
        return {pname: _smoothed_minimum(ev, target, name, pname, max(v - w, lo), min(v + w, hi))}
    minima = sorted((k for k in range(n_grid)
                     if costs[k] <= min(costs[max(k - 1, 0)], costs[min(k + 1, n_grid - 1)])),
                    key=lambda k: costs[k])[:brackets]

    def search(a: float, b: float) -> tuple[float, float]:
        r = minimize_scalar(lambda u: cost(math.exp(u)), bounds=(math.log(a), math.log(b)),
                            method="bounded", options={"xatol": 1e-3, "maxiter": 14})
        return float(r.fun), float(math.exp(r.x))

    best = min([(costs[i], float(grid[i])),
                *(search(grid[max(k - 1, 0)], grid[min(k + 1, n_grid - 1)]) for k in minima)])
    if brackets > 1:  # a hole 1 % wide in a bracket of 9 %: searched again round the answer
        w = 0.25 * math.log(grid[1] / grid[0])
        best = min(best, search(max(best[1] * math.exp(-w), lo_g), min(best[1] * math.exp(w), hi)))
    return {pname: best[1]}


def _smoothed_minimum(ev: FitView, target: np.ndarray, name: str, pname: str, a: float,
                      b: float) -> float:
    """The parameter in [a, b] whose response, smoothed over a fine grid, fits best.

    Every solve carries the shooting's jitter (cycles repeat to ~0.1 %), near the optimum as
    large as what is left: at 334.5 rpm a friction's sse jumped by half between steps of
    0.05 N m, and a bounded search took a dip at Mf2 2.77 for the valley of the truth's 2.18.
    The fine grid's responses are fitted, sample by sample, by a quadratic in the parameter
    (which averages the jitter out); the answer is kept unless its own solve fits worse than
    the fine grid's best point by more than that jitter. Over a log drift's bracket (x5 in J2,
    g3) the response is far from quadratic: there the bounded search stays."""
    vs = np.linspace(a, b, SCALAR_FINE)
    preds = np.array([ev.predict(Effect(name, {pname: float(v)})) for v in vs])
    fine = np.sum((preds - target) ** 2, axis=1)
    x = (vs - a) / max(b - a, 1e-300)
    coef = np.polynomial.polynomial.polyfit(x, preds, 2)  # (3, samples): one quadratic each
    dense = np.linspace(0.0, 1.0, 401)
    smooth = np.polynomial.polynomial.polyval(dense, coef).T
    v = float(a + dense[int(np.argmin(np.sum((smooth - target) ** 2, axis=1)))] * (b - a))
    k = int(np.argmin(fine))
    return v if sse(ev, target, name, {pname: v}) <= 2.0 * fine[k] else float(vs[k])


def _phase_pair(ev, target, make, probe: float, size_hi: float) -> tuple[float, float, float]:
    """Effects of the form size*sin(x + phase): linear in (size cos phase, size sin phase)."""
    r = target - ev.nominal
    s0 = _linear(ev, lambda a: make(a, 0.0), probe)
    s90 = _linear(ev, lambda a: make(a, math.pi / 2), probe)
    (u, w), err = _lsq([s0, s90], r)
    return float(min(math.hypot(u, w), size_hi)), float(math.atan2(w, u) % TWO_PI), err


RIPPLE_PHASES = 6  # phases each order's linear size is tried at on the full model
RIPPLE_FIRST = 4   # a race's first pass scans the phase of the orders its linear pair ranks first
# where an order's response is far from linear (a ripple on a belt mode: at 282 rpm an order-3
# ripple of 6 mrad swings the camshaft by tens of degrees, and a tenth of it already moves the
# cycle by a fifth), its linear size means nothing: a grid of sizes and phases on the full model
RIPPLE_NONLINEAR = 0.3
RIPPLE_GRID = (12, 8)  # sizes (geometric, 2.5 % of the range up to all of it) x phases
# ... for an order whose frequency is this near a mode of the machine at some speed seen: on
# top of a play every order's response is far from linear (its impacts), and a grid for all
# twelve took 155 s at 247 rpm
RIPPLE_NEAR_MODE = 0.25


def _ripple_grid(ev: FitView, target: np.ndarray, order: int, amp_hi: float
                 ) -> list[tuple[float, dict[str, float]]]:
    """The grid, then a finer one (5 x 5, one step either side) round its best point: the
    valley is narrow (at 350 rpm an order-1 ripple's best grid point, 20 % and 20 deg off the
    truth, left 0.51 of the nominal error, and least squares from it stayed there)."""
    n_a, n_ph = RIPPLE_GRID
    lo = 0.025 * amp_hi
    ratio = (amp_hi / lo) ** (1.0 / (n_a - 1))
    d_ph = TWO_PI / n_ph

    def costed(sizes, phases):
        return [(sse(ev, target, "input_speed_ripple", p), p) for p in
                ({"amplitude": float(a), "order": order, "phase": float(f % TWO_PI)}
                 for a in sizes if a <= amp_hi for f in phases)]

    out = costed(lo * ratio ** np.arange(n_a), np.arange(n_ph) * d_ph)
    best = min(out, key=lambda f: f[0])[1]
    return out + costed(best["amplitude"] * ratio ** np.linspace(-1, 1, 5),
                        best["phase"] + np.linspace(-1, 1, 5) * d_ph)


def fit_ripple(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """A speed ripple: every order's linear pair (size and phase), its phase scanned on the
    full model; a grid where the response is far from linear (a ripple on a belt mode); the
    best three refined. A race's first pass scans the pair's best RIPPLE_FIRST orders and
    refines the best one, where its model repeats."""
    amp_hi = bounds("input_speed_ripple")["amplitude"][1]
    o_lo, o_hi = (round(v) for v in bounds("input_speed_ripple")["order"])
    modes = natural_frequencies(ev.m, "low")[0]

    def make(a, ph, order):
        return Effect("input_speed_ripple", {"amplitude": a, "order": order, "phase": ph})

    pairs = {o: _phase_pair(ev, target, partial(make, order=o), 3e-3, amp_hi)
             for o in range(o_lo, o_hi + 1)}
    ranked = sorted(pairs, key=lambda o: pairs[o][2])
    if not dear("every order's phase scan"):
        ranked = ranked[:RIPPLE_FIRST]
    found: dict[int, tuple[float, dict[str, float]]] = {}
    resonant: list[int] = []  # orders near a mode, far from linear
    for order in ranked:
        a, ph, _ = pairs[order]
        # the phase on the full model: the linear pair's is not where the belts' backlash
        # engages (at 330 rpm an order-2 ripple's pair put it 210 deg off, order 2 ranked
        # last of twelve, and order 10 was fitted; its own phase scan ranks it first)
        found[order] = min(((sse(ev, target, "input_speed_ripple", p), p) for p in
                            [{"amplitude": a, "order": order, "phase": float(f)} for f in
                             (ph, *np.arange(RIPPLE_PHASES) * TWO_PI / RIPPLE_PHASES)]),
                           key=lambda f: f[0])
        near_mode = any(abs(order * rpm / 60.0 / f - 1.0) < RIPPLE_NEAR_MODE
                        for f in modes for rpm in ev.rpms)
        if near_mode and _nonlinear(ev, target, partial(make, order=order), a, ph):
            resonant.append(order)
    # the grid for the one its phase scan ranks first: at 124.7 rpm four orders sit near a mode,
    # and with a grid each the ripple's fit took 63 s of a load's 66 s analysis
    if resonant and dear("ripple grid"):
        order = min(resonant, key=lambda o: found[o][0])
        found[order] = min([found[order], *_ripple_grid(ev, target, order, amp_hi)],
                           key=lambda f: f[0])
    best = sorted(found.values(), key=lambda f: f[0])
    out = []
    for _, p in best[:3 if dear("the runners-up's refinement") else 1]:
        # a point whose model does not repeat is one sample of a response that changes from
        # cycle to cycle, and a local search only chases it (at 124.7 rpm an order-3 ripple on
        # the 6 Hz mode: 18 solves, most of them rescued by a transient, 2.4 s of 22)
        if not ev.repeats(Effect("input_speed_ripple", p)) and not dear(
                "refining a ripple that does not repeat"):
            out.append(p)
            continue
        q = refine(ev, target, "input_speed_ripple", ["amplitude", "phase"],
                   [p["amplitude"], p["phase"]], [0.0, p["phase"] - math.pi],
                   [amp_hi, p["phase"] + math.pi], {"order": p["order"]}, max_nfev=25)
        q["phase"] %= TWO_PI
        out.append(q)
    return min(out, key=lambda q: sse(ev, target, "input_speed_ripple", q))


def _nonlinear(ev: FitView, target: np.ndarray, make: Callable[[float, float], Effect],
               a: float, ph: float, probe: float = 3e-3) -> bool:
    """Whether the model's response to make(a, ph) (a at least the probe) is off the linear
    pair's by RIPPLE_NONLINEAR of its size and by a tenth of the residual: where it is, the
    pair's size and phase say nothing. Three of its four solves are made already."""
    a = max(a, probe)
    lin = a * (math.cos(ph) * _linear(ev, lambda v: make(v, 0.0), probe)
               + math.sin(ph) * _linear(ev, lambda v: make(v, math.pi / 2), probe))
    off = float(np.linalg.norm(ev.predict(make(a, ph)) - ev.nominal - lin))
    return (off > RIPPLE_NONLINEAR * float(np.linalg.norm(lin))
            and off > 0.1 * float(np.linalg.norm(target - ev.nominal)))


def fit_unbalance(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """The linear fit, refined; where the refinement moves far from it and the fit promises
    (the unbalance rattles a play: a cost with holes along a torque-phase valley), refined
    again from a spread of sizes at both phases, the best kept."""
    t_hi = bounds("rocker_unbalance")["torque"][1]

    def make(t, ph):
        return Effect("rocker_unbalance", {"torque": t, "phase": ph})

    def from_(t0: float, ph0: float) -> dict[str, float]:
        q = refine(ev, target, "rocker_unbalance", ["torque", "phase"], [t0, ph0],
                   [0.0, ph0 - math.pi], [t_hi, ph0 + math.pi], {}, max_nfev=20)
        q["phase"] %= TWO_PI
        return q

    def cost(q: dict[str, float]) -> float:
        return sse(ev, target, "rocker_unbalance", q)

    t, ph, _ = _phase_pair(ev, target, make, 0.5, t_hi)
    q = from_(t, ph)
    moved = (abs(q["torque"] - t) > NONLINEAR_MOVE * max(t, 1e-9)
             or abs(math.remainder(q["phase"] - ph, TWO_PI)) > math.radians(20.0))
    if moved and _removes_half(ev, target, cost(q)) and dear("unbalance restarts"):
        # a plain unbalance is only nonlinear (every start lands on one optimum): done once
        # two starts in a row come back to the best without bettering it
        same = 0
        for f, ph0 in NONLINEAR_STARTS:
            r = from_(min(f * q["torque"], t_hi), (ph, q["phase"])[ph0])
            back = (abs(r["torque"] - q["torque"]) <= 0.03 * q["torque"]
                    and abs(math.remainder(r["phase"] - q["phase"], TWO_PI)) <= 0.05)
            same = same + 1 if back else 0
            if cost(r) < cost(q):
                q = r
            if same == 2:
                break
    return q


NONLINEAR_MOVE = 0.3  # a refinement this far from the linear fit is redone from sizes (x its
#                       torque) at the linear fit's phase (0) and the refinement's (1)
NONLINEAR_STARTS = ((1.6, 1), (1.25, 0), (2.0, 1), (0.75, 0), (1.6, 0), (1.25, 1), (2.0, 0),
                    (0.75, 1))


def screen_unbalance(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """The unbalance's linear fit alone (two model runs): for scans that refit it often."""
    def make(t, ph):
        return Effect("rocker_unbalance", {"torque": t, "phase": ph})
    t, ph, _ = _phase_pair(ev, target, make, 0.5, bounds("rocker_unbalance")["torque"][1])
    return {"torque": t, "phase": ph}


def fit_gravity(ev: FitView, target: np.ndarray) -> dict[str, float]:
    r = target - ev.nominal
    (u, w), _ = _lsq([np.cos(ev.gamma5), np.sin(ev.gamma5)], r)
    return {"phase": float(math.atan2(-w, u) % TWO_PI)}


# a refined fit left above the floor tries another start: the truth would reach it (at 1.5x,
# the selection's stop, a load at 340.6 rpm refined 16 deg late to 1.49x was kept; the truth's
# window leaves 0.4x)
ANOTHER_START_FLOOR = 1.0
HOPELESS = 0.8  # a positional fit whose best start leaves this share of the residual's sse
#                 has its refinement as a dear stage (a load at 251.3 rpm beside the unbalance
#                 that explains the recording: 274 model runs, 4.1 s of the round's 10)


def _hopeless(ev: FitView, target: np.ndarray, cost: float, stage: str) -> bool:
    """Whether a positional fit's best start, leaving sse cost, removes less than a fifth of
    the residual and its refinement (its dear stage `stage`) is to be skipped now."""
    return cost > HOPELESS * _left(ev, target) and not dear(stage)


def _worth_another(ev: FitView, target: np.ndarray, cost: float, stage: str,
                   over: float = ANOTHER_START_FLOOR) -> bool:
    """Whether a positional fit refined from its best start, leaving sse cost, is worth
    refining from another (its dear stage `stage`): it matters (removes half of the residual)
    and is still above `over` x the floor (ANOTHER_START_FLOOR), where the truth would reach
    the floor."""
    return (_removes_half(ev, target, cost)
            and cost > (over * ev.floor) ** 2 * float(target @ target)
            and dear(stage))


def _ddt2(x: np.ndarray, view: View) -> np.ndarray:
    """Second time derivative of a periodic signal on a view's grid (1/s^2)."""
    dt = 60.0 / view.ev.rpm / x.size
    return (np.roll(x, -1) - 2 * x + np.roll(x, 1)) / dt**2


def _best_of(ev, target, name, cands: list[dict[str, float]], size: str, probe: float,
             keep: int = 3) -> list[dict[str, float]]:
    """Size each candidate on its linear sensitivity, then rank the best few on the full model."""
    lo, hi = bounds(name)[size]
    r = target - ev.nominal
    sized = []
    for c in cands:
        def make(v: float, c: dict[str, float] = c) -> Effect:
            return Effect(name, {**c, size: v})
        s = _linear(ev, make, probe)
        (k,), err = _lsq([s], r)
        sized.append((err, {**c, size: float(np.clip(k, lo, hi))}))
    sized.sort(key=lambda x: x[0])
    top = [p for _, p in sized[:keep]]
    return sorted(top, key=lambda p: sse(ev, target, name, p))


def fit_profile(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """A bump or dent on the cam: its response at a few widths and coarse centres, each shifted
    over the grid to every centre near it and sized on the linear response (the best centre to
    a grid point); the best of them on the full model, then refined. At speed a narrow bump's
    ringing moves with its centre by a grid point's worth: 5-degree steps at one width had
    mistaken an 11-degree bump at 369 rpm for a dent 7 degrees on (0.13 against 0.03). A bump
    and a dent are screened on responses of their own: the follower answers a dent otherwise
    (at 250 rpm a 0.6 mrad dent's response is 65 % off minus a bump's; screened on the bump's
    alone it was fitted as a bump, at 0.063 NRMSE against the truth's 0.004)."""
    h_lo, h_hi = bounds("cam_profile_error")["height"]
    probe = 1e-3
    r = target - ev.nominal
    rr = float(r @ r)
    sizes = [v.nominal.size for v in getattr(ev, "views", [ev])]  # a Stack's experiments
    dpp = 360.0 / max(sizes)
    reach = round(0.5 * PROFILE_STEP_DEG / dpp) + 1
    lag = _Lagged(r, sizes)
    screened = []
    for w, c0, sign in itertools.product(PROFILE_WIDTHS, np.arange(0.0, 360.0, PROFILE_STEP_DEG),
                                         (1.0, -1.0)):
        def make(v: float, c0: float = float(c0), w: float = w) -> Effect:
            return Effect("cam_profile_error", {"height": v, "center_deg": c0, "width_deg": w})
        s1 = _linear(ev, make, sign * probe)  # a bump's response, or a dent's
        ss = float(s1 @ s1)
        if ss == 0.0:
            continue
        ds = range(-reach, reach + 1)  # the response moved d grid points later
        for d, dot in zip(ds, lag.dots(s1, [d * dpp for d in ds]), strict=True):
            k = float(dot) / ss
            if k * sign > 0.0:  # sized on its own side's response
                screened.append((rr - k * k * ss, {"height": float(np.clip(k, h_lo, h_hi)),
                                                   "center_deg": float((c0 + d * dpp) % 360.0),
                                                   "width_deg": w}))
    screened.sort(key=lambda x: x[0])
    top: list[dict[str, float]] = []
    for _, q in screened:
        if all(o["width_deg"] != q["width_deg"]
               or abs((q["center_deg"] - o["center_deg"] + 180) % 360 - 180) >= 4.0
               for o in top):
            top.append(q)
        if len(top) == PROFILE_KEEP:
            break
    costs = [sse(ev, target, "cam_profile_error", q) for q in top]
    best = top[int(np.argmin(costs))]
    if _hopeless(ev, target, min(costs), "the bump's refinement"):
        return best
    q = _refine_profile(ev, target, best)
    if _worth_another(ev, target, sse(ev, target, "cam_profile_error", q), "the other sign"):
        # the best start of the other sign, refined too: a dent just after a bump's place
        # mimics the bump (a 0.9 mrad bump at 296 deg was refined as a dent at 305 deg)
        other = [(c, t) for c, t in zip(costs, top, strict=True)
                 if t["height"] * best["height"] < 0.0]
        if not other:
            other = [(c, t) for c, t in screened if t["height"] * best["height"] < 0.0][:1]
        if other:
            q2 = _refine_profile(ev, target, min(other, key=lambda x: x[0])[1])
            if sse(ev, target, "cam_profile_error", q2) < sse(ev, target, "cam_profile_error",
                                                              q):
                q = q2
    return _wide_centre(ev, target, q, top, [t for _, t in screened])


PROFILE_WIDE_DEG = 20.0  # a fit short of the floor has each sign's best start's centre scanned


def _wide_centre(ev: FitView, target: np.ndarray, q: dict[str, float],
                 top: list[dict[str, float]], screened: list[dict[str, float]]
                 ) -> dict[str, float]:
    """Where the refined bump or dent is still worth another start, the linear screen's best
    start of each sign (of top, its leading starts, else of all it screened: top may hold one
    sign only) and the refined fit itself with the other sign, each with its centre scanned
    every degree over PROFILE_WIDE_DEG either way (height and width as they are), each scan's
    best point refined, kept where better. A large dent
    does not answer as its linear response does, and its cost is a hole a few degrees wide:
    at 370.4 rpm a 1.9 mrad dent at 103.4 deg, 22 deg wide, leaves 0.005 and 0.13-0.2 from
    3 deg either side; the screen's nearest dent was at 87.8 deg, refined to 86.5 (0.25), and
    a bump at 94.9 deg was taken (0.061)."""
    cost = sse(ev, target, "cam_profile_error", q)
    if not _worth_another(ev, target, cost, "the bump's wide centre scan"):
        return q
    starts = [next((t for t in (*top, *screened) if t["height"] * sign > 0.0), None)
              for sign in (1.0, -1.0)]
    # and the refined fit's own size and width with the other sign, about its place: a deep
    # dent mimics a bump a few degrees on, and its screened start is far off (at 283.3 rpm a
    # 1.6 mrad dent at 50.9 deg, 23.8 wide, was fitted as a 1.4 mrad bump at 60.2, 0.075
    # left, the screen's dent clipped to the bound at 30.3 deg; the truth leaves 0.004 and
    # 0.12 one degree off)
    starts.append({**q, "height": -q["height"]})
    for start in starts:
        if start is None:
            continue
        scanned = [{**start, "center_deg": float(c % 360.0)} for c in start["center_deg"]
                   + np.arange(-PROFILE_WIDE_DEG, PROFILE_WIDE_DEG + 0.1)]
        costs = [sse(ev, target, "cam_profile_error", t) for t in scanned]
        q2 = _refine_profile(ev, target, scanned[int(np.argmin(costs))])
        c2 = sse(ev, target, "cam_profile_error", q2)
        if c2 < cost:
            q, cost = q2, c2
    return q


def _refine_profile(ev: FitView, target: np.ndarray, best: dict[str, float]
                    ) -> dict[str, float]:
    """A screened bump or dent refined on the full model: centre and width within a few
    degrees and a share of the width, the height within its bounds."""
    h_lo, h_hi = bounds("cam_profile_error")["height"]
    w_lo, w_hi = bounds("cam_profile_error")["width_deg"]
    c, w = best["center_deg"], best["width_deg"]
    q = coordinate(ev, target, "cam_profile_error", best, {
        "height": (h_lo, h_hi), "center_deg": (c - 4, c + 4),
        "width_deg": (max(w_lo, w * 0.6), min(w_hi, w * 1.6))}, sweeps=1)
    c, w = q["center_deg"], q["width_deg"]
    q = refine(ev, target, "cam_profile_error", ["height", "center_deg", "width_deg"],
               [q["height"], c, w], [h_lo, c - 3, max(w_lo, w * 0.7)],
               [h_hi, c + 3, min(w_hi, w * 1.4)], {}, max_nfev=15)
    # again in a range about the result: refine's difference steps are a share of each range,
    # and 1 % of the height's whole bound is 8 % of a 0.0012 bump (it stopped 2 % short)
    c, w, h = q["center_deg"], q["width_deg"], q["height"]
    hr = sorted((max(h_lo, min(h_hi, 0.7 * h)), max(h_lo, min(h_hi, 1.3 * h))))
    q = refine(ev, target, "cam_profile_error", ["height", "center_deg", "width_deg"],
               [h, c, w], [hr[0], c - 1, max(w_lo, w * 0.9)],
               [hr[1], c + 1, min(w_hi, w * 1.1)], {}, max_nfev=8)
    q["center_deg"] %= 360.0
    return q


class _Lagged:
    """r (blocks of the given sizes, each one cycle) against x with every block moved by some
    degrees: dots(x, degs)[j] is (x, each block rolled degs[j] later) @ r, every lag from one
    circular correlation per block."""

    def __init__(self, r: np.ndarray, sizes: list[int]):
        self.cuts = np.cumsum(sizes)[:-1]
        self.R = [np.fft.rfft(b) for b in np.split(r, self.cuts)]

    def dots(self, x: np.ndarray, degs: Sequence[float]) -> np.ndarray:
        out = np.zeros(len(degs))
        for b, R in zip(np.split(x, self.cuts), self.R, strict=True):
            n = b.size
            corr = np.fft.irfft(np.conj(np.fft.rfft(b)) * R, n)  # corr[k] = roll(b, k) @ r
            out += corr[[round(d * n / 360.0) % n for d in degs]]
        return out


PROFILE_WIDTHS = (6.0, 9.0, 13.0, 19.0, 28.0, 40.0)  # deg: each 1.4-1.5x the last
PROFILE_STEP_DEG = 30.0   # coarse centres; each shifted over +-half a step
PROFILE_KEEP = 8          # screened candidates ranked on the full model


def _dedupe(cands: list[dict], keys: tuple[str, ...], min_sep: float, k: int) -> list[dict]:
    """The first k candidates at least min_sep apart in the given (angle) keys."""
    out: list[dict] = []
    for c in cands:
        if all(any(abs((c[x] - o[x] + 180) % 360 - 180) >= min_sep for x in keys)
               for o in out):
            out.append(c)
        if len(out) == k:
            break
    return out


def fit_meshing(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """A tooth-meshing error: on belts 1 and 2 screened by the rocker's quasi-static response to
    amplitude*sin(teeth * pulley angle), on belt 4 every tooth count on the model; sized on
    the linear response, refined on the model."""
    a_lo, a_hi = bounds("belt_meshing")["amplitude"]
    t_lo, t_hi = (round(v) for v in bounds("belt_meshing")["teeth"])
    r = target - ev.nominal
    pulley = {1: None, 2: "alpha1"}  # element 1's driving pulley is the input
    cands = []
    for el, col in pulley.items():
        for teeth in range(t_lo, t_hi + 1):
            def feats(view: View, col: str | None = col, teeth: int = teeth,
                      f: Callable[[np.ndarray], np.ndarray] = np.sin) -> np.ndarray:
                ang = (view.ev.column(view.base, "alpha2") if col is None
                       else view.ev.column(view.base, col))
                return _ddt2(f(teeth * ang), view)
            fs = [ev.features(partial(feats, f=g)) for g in (np.sin, np.cos)]
            _, err = _lsq(fs, r)
            cands.append((err, {"element": float(el), "teeth": float(teeth)}))
    cands.sort(key=lambda x: x[0])
    # the follower -> rocker belt is where a meshing error shows, amplified by the belt and
    # rocker modes the screen above ignores: every tooth count runs on the model there
    screened = [p for _, p in cands[:8]] + [{"element": 4.0, "teeth": float(t)}
                                            for t in range(t_lo, t_hi + 1)]
    best = _best_of(ev, target, "belt_meshing", screened, "amplitude", 4e-4)[0]
    return refine(ev, target, "belt_meshing", ["amplitude"], [best["amplitude"]], [a_lo], [a_hi],
                  {"teeth": best["teeth"], "element": best["element"]}, max_nfev=12)


LOAD_OFFSETS_DEG = np.arange(-3.0, 3.01, 0.25)  # the tachometer's corrections screened with a load
OFFSET_KEY = "tacho_offset"  # a fitter's own estimate of the tachometer's correction, deg
SHIFT_GAIN = 0.2  # a load's correction taken where it removes this share of the window's sse
LOAD_SCAN_DEG = 6.0       # a window's edges are scanned this far either side


def _windows(S: np.ndarray, r: np.ndarray, t_hi: float, width: int
             ) -> list[tuple[float, dict[str, float]]]:
    """Every window of whole sectors (S: their responses per unit torque), as (sse of its
    one-column least squares against r, its parameters), best first: a window of k sectors
    from sector i responds with their sum, its fit from the sectors' Gram matrix."""
    ns, half = S.shape[0], S.shape[0] // 2
    G, b, rr = S @ S.T, S @ r, float(r @ r)
    cands = []
    for i in range(ns):
        ids = (i + np.arange(half)) % ns
        ar = np.cumsum(b[ids])
        aa = np.diagonal(np.cumsum(np.cumsum(G[np.ix_(ids, ids)], axis=0), axis=1))
        for k in range(1, half + 1):
            if aa[k - 1] > 0.0 and ar[k - 1] > 0.0:
                c = ar[k - 1] / aa[k - 1]
                cands.append((rr - c * ar[k - 1], {
                    "torque": float(min(c, t_hi)), "from_deg": float(i * width),
                    "to_deg": float(i * width + k * width)}))
    cands.sort(key=lambda x: x[0])
    return cands


JUMP_PAIRS = 5           # the residual's largest jumps (JUMP_PAIRS_APART deg apart) whose
JUMP_PAIRS_APART = 10.0  # pairs are windows of a load's start, where the refined load still
JUMP_PAIRS_OVER = 2.0    # leaves this many times the floor (NRMSE)


def _jump_windows(ev: FitView, target: np.ndarray, q: dict[str, float], t_hi: float
                  ) -> dict[str, float]:
    """Where the refined load still leaves JUMP_PAIRS_OVER x the floor: the windows between two
    of the residual's largest jumps, each sized twice on its own response, the best refined,
    kept where better. A large load does not superpose from its sectors: at 363.8 rpm,
    2.73 N m over 287-13 deg, the screen's best were 135 deg wide at 0.3 N m and the fit
    stopped at 0.64 N m over 275-25 deg (0.055 NRMSE, 2.9x the floor), while the residual
    jumps at both true edges and the response along that window grows with its torque. Those
    solves settle slowly at low speed (18 s at 124.7 rpm), hence only there."""
    cost = sse(ev, target, "process_load", q)
    if not _worth_another(ev, target, cost, "the load's jump windows", JUMP_PAIRS_OVER):
        return q
    r = target - ev.nominal
    edges = _jumps(r, ev.alpha2, JUMP_PAIRS, JUMP_PAIRS_APART)  # not one ringing's steps
    wins = [_sized(ev, r, _sized(ev, r, {"torque": 1.0, "from_deg": a, "to_deg": b}, t_hi),
                   t_hi)  # twice: a large load's response grows faster than its torque
            for a in edges for b in edges if 5.0 <= (b - a) % 360.0 <= 180.0]
    if not wins:
        return q
    costs = [sse(ev, target, "process_load", w) for w in wins]
    if min(costs) >= cost:
        return q
    q2 = _load_local(ev, target, wins[int(np.argmin(costs))], t_hi)
    return q2 if sse(ev, target, "process_load", q2) < cost else q


def _load_start(ev: FitView, target: np.ndarray, windows: list[tuple[float, dict]]
                ) -> list[tuple[float, dict[str, float]]]:
    """The screen's leading windows (and their edges moved onto the residual's jumps, where
    the edges step the acceleration) on the full model, as (sse, parameters), best first."""
    top = _dedupe([p for _, p in windows], ("from_deg", "to_deg"), 5.0, 6)
    jumps = _jumps(target - ev.nominal, ev.alpha2)
    top += [{**p, e: j} for p in top[:3] for e in ("from_deg", "to_deg") for j in jumps
            if abs((j - p[e] + 180) % 360 - 180) < 30]
    costs = [sse(ev, target, "process_load", p) for p in top]
    order = np.argsort(costs, kind="stable")
    return [(costs[i], top[i]) for i in order]


def _other_basin(ev: FitView, target: np.ndarray, starts: list[tuple[float, dict]],
                 q: dict[str, float], t_hi: float) -> dict[str, float]:
    """q, refined from the best start, or the next start out of its edge scan's reach refined
    too, where that fits better and q is worth another start (_worth_another). The cost
    ripples with the rocker's ringing, and the screen ranks windows by a linear superposition
    that a load near the dwell does not obey (at 180 rpm, 0.5 N m over 100-140 deg: the
    response to 0.25 N m, doubled, is 43 % off the response to 0.5). There the best start,
    102-130 deg, was refined to 93-130 at 0.029 NRMSE and the next, 102-140, reaches the
    truth's 0.005."""
    cost = sse(ev, target, "process_load", q)
    if not _worth_another(ev, target, cost, "load's other start"):
        return q
    first = starts[0][1]
    other = next((p for _, p in starts[1:] if max(
        abs((p[k] - first[k] + 180.0) % 360.0 - 180.0) for k in ("from_deg", "to_deg"))
        > LOAD_SCAN_DEG), None)
    if other is None:
        return q
    q2 = _load_local(ev, target, other, t_hi)
    return q2 if sse(ev, target, "process_load", q2) < cost else q


LOAD_WIDE_DEG = 60.0  # a fit short of the floor has each edge scanned this far, every 5 deg


def _sized(local: FitView, r: np.ndarray, p: dict[str, float], t_hi: float
           ) -> dict[str, float]:
    """The load p with its torque sized to the residual r on its own response (one solve: the
    response taken as linear in the torque)."""
    d = local.predict(Effect("process_load", p)) - local.nominal
    dd = float(d @ d)
    if dd <= 0.0:
        return p
    return {**p, "torque": float(np.clip(p["torque"] * float(r @ d) / dd, 0.0, t_hi))}


def _wide_edges(ev: FitView, target: np.ndarray, q: dict[str, float], t_hi: float
                ) -> dict[str, float]:
    """Where the refined window is still worth another start, each edge scanned far on the
    full model (the torque sized at each point on its own response), the best refined, kept
    where better. The screen's superposed sectors miss a window that runs into the dwell,
    where the rocker slows and the load stops acting linearly: at 382 rpm, 1.77 N m over
    270-337 deg, no start lay near it and the best refined to 1.01 N m over 259-307 at
    0.026 NRMSE; scanned, 1.76 N m from 269.7 deg, at the truth's 0.004."""
    cost = sse(ev, target, "process_load", q)
    if not _worth_another(ev, target, cost, "load's wide edge scan"):
        return q
    local = ev.near(Effect("process_load", q))
    r = target - local.nominal
    best, best_c = dict(q), cost
    for _ in range(2):
        for edge in ("to_deg", "from_deg"):
            for v in best[edge] + np.arange(-LOAD_WIDE_DEG, LOAD_WIDE_DEG + 0.1, 5.0):
                p = {**best, edge: float(v)}
                if not 5.0 <= (p["to_deg"] - p["from_deg"]) % 360.0 <= 180.0:
                    continue
                p = _sized(local, r, p, t_hi)
                c = sse(local, target, "process_load", p)
                if c < best_c:
                    best, best_c = p, c
    if best_c >= cost:
        return q
    q2 = _load_local(ev, target, best, t_hi)
    return q2 if sse(ev, target, "process_load", q2) < cost else q


def edge_spans(ev: FitView, target: np.ndarray, q: dict[str, float], rise: float
               ) -> dict[str, float]:
    """How far each edge of the load q can move, the torque resized at each point, before the
    sse rises by the share `rise`: half the span, deg. An edge inside the dwell, where the
    rocker hardly moves, changes nothing there (at 382 rpm the closing edge fitted at 310 deg,
    the truth's at 337, at the same error) and the local covariance does not see it."""
    local = ev.near(Effect("process_load", q))
    r = target - local.nominal
    limit = sse(local, target, "process_load", q) * (1.0 + rise)
    t_hi = bounds("process_load")["torque"][1]
    out = {}
    for edge in ("from_deg", "to_deg"):
        ok = [0.0]
        for sign in (-1.0, 1.0):
            for dv in np.arange(2.5, LOAD_WIDE_DEG + 0.1, 2.5):
                p = {**q, edge: q[edge] + sign * float(dv)}
                if not 2.0 <= (p["to_deg"] - p["from_deg"]) % 360.0 <= 180.0:
                    break
                if sse(local, target, "process_load", _sized(local, r, p, t_hi)) > limit:
                    break
                ok.append(sign * float(dv))
        out[edge] = 0.5 * (max(ok) - min(ok))
    return out


def _load_local(ev: FitView, target: np.ndarray, best: dict[str, float], t_hi: float
                ) -> dict[str, float]:
    """The best window moved a little: its edges scanned finely, then refined with the
    torque."""
    ev = ev.near(Effect("process_load", best))
    # an edge switches T/J5 of acceleration on or off and the rocker rings from it: the cost
    # ripples with the ringing period (a few degrees), so the edges are scanned finely
    q = dict(best)
    for _ in range(2):
        for edge in ("from_deg", "to_deg"):
            grid = q[edge] + np.arange(-LOAD_SCAN_DEG, LOAD_SCAN_DEG + 0.01, 0.5)
            costs = [sse(ev, target, "process_load", {**q, edge: float(v)}) for v in grid]
            q[edge] = float(grid[int(np.argmin(costs))])
        q = coordinate(ev, target, "process_load", q, {
            "torque": (0.0, min(2.5 * q["torque"] + 0.3, t_hi))}, sweeps=1)
    # an edge moved by d leaves a pulse of width d in the acceleration: the cost has a V-shaped
    # notch at the true edge (0.03 there, 0.10 half a degree off at 124.7 rpm), which a
    # gradient step misses and a bracketing search within the grid's step finds
    a, b = q["from_deg"], q["to_deg"]
    q = coordinate(ev, target, "process_load", q, {"from_deg": (a - 0.5, a + 0.5),
                                                   "to_deg": (b - 0.5, b + 0.5)}, sweeps=1)
    a, b, t = q["from_deg"], q["to_deg"], q["torque"]
    q = refine(ev, target, "process_load", ["torque", "from_deg", "to_deg"], [t, a, b],
               [0.0, a - 0.5, b - 0.5], [min(2 * t + 0.3, t_hi), a + 0.5, b + 0.5], {},
               max_nfev=12)
    q["from_deg"] %= 360.0
    q["to_deg"] %= 360.0
    return q


def _best_shift(ev: FitView, target: np.ndarray, q: dict[str, float], view: FitView,
                half: float) -> FitView:
    """ev shifted to the correction within half (deg) of view's that fits the load q best
    (no model run: the tachometer only realigns the cycle)."""
    d0 = view.offset_deg
    r = minimize_scalar(lambda u: sse(ev.shifted(u), target, "process_load", q),
                        bounds=(d0 - half, d0 + half), method="bounded", options={"xatol": 1e-3})
    return ev.shifted(float(r.x)) if r.fun < sse(view, target, "process_load", q) else view


def _removes_half(view: FitView, target: np.ndarray, cost: float) -> bool:
    """Whether a fit on view, leaving sse cost, removes half of what view alone leaves: a
    positional fit that does is worth another start; a load under a tachometer correction
    that does not leaves the correction as the tachometer's own (a nominal machine's offset,
    the selection's nuisance), and no load is fitted under it."""
    return cost < 0.5 * _left(view, target)


def _left(view: FitView, target: np.ndarray) -> float:
    """The sse view alone leaves against the target (what a fit on top of it starts from)."""
    return float(np.sum((view.nominal - target) ** 2))


def _torque_with_shift(ev: FitView, target: np.ndarray, q: dict[str, float], view: FitView,
                       t_hi: float) -> tuple[dict[str, float], FitView]:
    """q's torque searched with, at each torque, the correction within 1.5 deg of view's that
    suits it (one solve a torque, from q's settled state: the correction costs none)."""
    local = ev.near(Effect("process_load", q))

    def profile(t: float) -> tuple[float, dict[str, float], FitView]:
        qt = {**q, "torque": float(t)}
        v = _best_shift(local, target, qt, local.shifted(view.offset_deg), 1.5)
        return sse(v, target, "process_load", qt), qt, v

    hi = min(2.0 * q["torque"] + 0.3, t_hi)
    r = minimize_scalar(lambda t: profile(t)[0], bounds=(0.0, hi), method="bounded",
                        options={"xatol": 1e-3 * hi, "maxiter": 14})
    return profile(r.x)[1:]


def fit_process_load(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """A Coulomb load on the rocker inside a window: the responses of 5-degree sectors,
    superposed, rank every window; the best few run on the full model and are refined.

    A load shifts the whole cycle (a degree at 124.7 rpm), so the tachometer's correction
    estimated before any fit can be off by as much, and a window fitted a degree off is lost.
    So the screen also ranks the windows under every correction within LOAD_OFFSETS_DEG of the
    view's (no model run: the tachometer only realigns the cycle). Where it likes a correction
    better than the view's own, and that correction's best window beats the one fitted as the
    view stands on the full model, the window is refined there too and the better kept. Last,
    the torque is searched with the correction that suits each torque, and taken where that
    removes a fifth of the sse. A correction is returned under OFFSET_KEY (at 124.7 rpm a
    1.5 N m load with the tachometer 3 deg off: the estimate before any fit was 1.9 deg, the
    window fitted there 0.41 NRMSE; now found, with the correction)."""
    t_hi = bounds("process_load")["torque"][1]
    T0, width = 1.0, 5
    def sector(a: float) -> Callable[[float], Effect]:
        return lambda v: Effect("process_load", {"torque": v, "from_deg": a, "to_deg": a + width})

    S = np.array([_linear(ev, sector(float(a)), T0) for a in range(0, 360, width)])
    windows = _windows(S, target - ev.nominal, t_hi, width)
    starts = _load_start(ev, target, windows)
    if _hopeless(ev, target, starts[0][0], "the window's refinement"):
        return starts[0][1]
    q = _other_basin(ev, target, starts, _load_local(ev, target, starts[0][1], t_hi), t_hi)
    q = _wide_edges(ev, target, q, t_hi)
    q = _jump_windows(ev, target, q, t_hi)
    view, cost = ev, sse(ev, target, "process_load", q)
    d0 = ev.offset_deg
    views = {float(d): ev.shifted(d0 + float(d)) for d in LOAD_OFFSETS_DEG if d != 0.0}
    screens = {d: _windows(S, target - v.nominal, t_hi, width) for d, v in views.items()}
    d = min(screens, key=lambda d: screens[d][0][0])
    if screens[d][0][0] < windows[0][0]:  # a correction the screen likes better
        cost_d, start = _load_start(views[d], target, screens[d])[0]
        if cost_d < cost:
            q_d = _load_local(views[d], target, start, t_hi)
            c_d = sse(views[d], target, "process_load", q_d)
            if c_d < cost and _removes_half(views[d], target, c_d):
                q, view, cost = q_d, views[d], c_d
    # the torque with the correction that suits it best: a load's torque shifts the cycle as
    # the tachometer does, so a window fitted under the wrong correction holds its torque back
    q2, v2 = _torque_with_shift(ev, target, q, view, t_hi)
    c2 = sse(v2, target, "process_load", q2)
    if c2 < (1.0 - SHIFT_GAIN) * cost and _removes_half(v2, target, c2):
        q, view = _load_local(v2, target, q2, t_hi), v2
    if view is not ev:
        q[OFFSET_KEY] = view.offset_deg
    return q


def _jumps(r: np.ndarray, alpha2: np.ndarray, k: int = 8, apart: float = 3.0) -> list[float]:
    """Cam angles (deg) of the k largest steps of a residual, `apart` degrees apart."""
    dr = np.abs(np.roll(r, -1) - r)
    ang = np.degrees(alpha2)
    out: list[float] = []
    for i in np.argsort(dr)[::-1]:
        a = float(ang[(i + 1) % r.size])
        if all(abs((a - b + 180) % 360 - 180) > apart for b in out):
            out.append(a)
        if len(out) == k:
            break
    return out


def fit_offset(ev: FitView, target: np.ndarray) -> dict[str, float]:
    """The tachometer's correction (deg): every quarter degree, then a bounded search."""
    lo, hi = bounds("tacho_offset")["deg"]

    def cost(v):
        return sse(ev, target, "tacho_offset", {"deg": float(v)})

    grid = np.arange(lo, hi + 1e-9, 0.25)
    i = int(np.argmin([cost(v) for v in grid]))
    r = minimize_scalar(cost, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]),
                        method="bounded", options={"xatol": 1e-3})
    return {"deg": float(r.x)}


# a cheap global stage of a fitter, where it has one (else a local step stands in)
SCREENS: dict[str, Callable] = {
    "rocker_unbalance": screen_unbalance,
    "sensor_gravity": lambda ev, t: fit_gravity(ev, t),
}

# J2 moves the lowest mode through the cycle's harmonics: at the truth a hole 1-2 % wide between
# walls (262.9 rpm: 0.005 at 0.1866 kg m^2, 1.07 and 1.03 at 0.171 and 0.208, 0.7 far off); on a
# grid 4 % apart a point near it is one of the best few local minima, whose brackets are searched
# (8 points, 47 % apart, missed it there and at 395.1 rpm). A dear stage (its solves near the
# walls settle slowly: 5.7 s at 266.9 rpm), run where the race's leaders leave it in the race;
# coarse in a pair scan's refits (COARSE_STAGES)
FLYWHEEL_GRID = 64

# an effect's parameters whose cost can stay flat far beyond the covariance's reach: half the
# span each moves over before the sse rises by a share (an edge in the dwell)
SPANS: dict[str, Callable] = {"process_load": edge_spans}

FITTERS: dict[str, Callable] = {
    "tacho_offset": fit_offset,
    "cam_backlash": lambda ev, t: fit_scalar(ev, t, "cam_backlash"),
    "input_speed_ripple": fit_ripple,
    "rocker_unbalance": fit_unbalance,
    "sensor_gravity": fit_gravity,
    "process_load": fit_process_load,
    "cam_profile_error": fit_profile,
    "belt_meshing": fit_meshing,
    "flywheel_change": lambda ev, t: (
        fit_scalar(ev, t, "flywheel_change", n_grid=FLYWHEEL_GRID, brackets=3)
        if dear("the flywheel's fine grid") else fit_scalar(ev, t, "flywheel_change")),
    "belt_stiffness_loss": lambda ev, t: fit_scalar(ev, t, "belt_stiffness_loss"),
    "friction_increase": lambda ev, t: fit_scalar(ev, t, "friction_increase", log=False),
}
