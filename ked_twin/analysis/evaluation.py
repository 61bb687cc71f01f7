"""The evaluator: a machine at a speed, on a branch, seen through the tachometer.

It gives the twin's rocker acceleration on the measured cycles' grid (n uniform instants from
the tachometer pulse, which fires at cam angle `offset` rad) for any set of added effects,
warm-started from the branch's own steady state so that a fit never jumps to another branch
(or, once the selection has found the machine with some effects on another response of its
own, from that one: `rebranch`).
`View` puts effects already chosen underneath (what forward selection fits on top of), `Stack`
joins several experiments (speeds, recordings) into one long cycle: the fitters see the same
interface in every case. Accelerations in rad/s^2 (a_t / R_a).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

import numpy as np

from ..model import effects as fx
from ..model.branches import Branch, find_branches, transient
from ..model.effects import Effect, Effects
from ..model.integrate import C, SteadyState, cycle_jacobian, steady_state
from ..model.machine import Machine
from .compare import align_to_tacho

TWO_PI = 2.0 * math.pi
# steps per period of the highest mode for the analysis: twice the live twin's. Against an
# independent nominal machine (the plant, tanh friction) 10 give 0.7 % NRMSE, 20 give 0.3-0.5 %
# (the rest is the regularization itself), at little cost: the shooting dominates
STEPS = 20
NEWTON_TOL = 1e-3      # a fit's shooting: cycles that repeat to 0.1 % ...
NEWTON_TOL_MAX = 5e-3  # ... or as well as the branch's own, up to 0.5 %
STALL_TOL = 1.5e-3     # below this, a step that no longer helps is the scheme's jitter (an
#                        unbalance fit at 251.3 rpm: torque 0.8961 without the rule, 0.8946 at
#                        1.5e-3, 0.9144 at 3e-3, along its flat valley; the truth 0.9)
STALL_OVER_OWN = 1.5   # ... or this times the branch's own cycle-to-cycle change
OWN_REPEAT_CAP = 1e-2  # ... counted up to 1 % (a rattling branch's 5 % is no repeat at all)
RESCUE_OVER = 5e-3     # a fit's solve whose cycles change more (or 3x the branch's own) is
#                        rescued by a transient, and does not repeat if it still does after it
ORBIT_TOL = 1e-5       # the step floor's solves: the orbit, not where a fit's shooting stops


def grid_size(rpm: float, fs: float) -> int:
    """Points per cycle of the comparison grid: about one per sample, 360 .. 4096."""
    return int(np.clip(round(min(fs, 5000.0) * 60.0 / rpm), 360, 4096))


def lowpass(x: np.ndarray, keep: int | None) -> np.ndarray:
    """Keep the first `keep` harmonics of periodic cycles (zero phase); None keeps all."""
    if keep is None:
        return x
    X = np.fft.rfft(x, axis=-1)
    X[..., keep:] = 0
    return np.fft.irfft(X, x.shape[-1], axis=-1)


def align(rec: np.ndarray, rpm: float, offset: float, n: int,
          col: str = "ddgamma5") -> tuple[np.ndarray, ...]:
    """(col, gamma5, cam angle) of a steady cycle on n instants from the tachometer instant,
    alpha2 = offset (mod 2 pi). rec: rows of integrate.COLS over one cycle from t = 0."""
    T = 60.0 / rpm
    tau, rows, cam = align_to_tacho(rec, rpm, offset)
    grid = np.arange(n) * T / n
    # np.interp(..., period=T) on tau, which is sorted in [0, T) already: padded once here
    xp = np.concatenate(([tau[-1] - T], tau, [tau[0] + T]))

    def on_grid(f: np.ndarray) -> np.ndarray:
        return np.interp(grid, xp, np.concatenate(([f[-1]], f, [f[0]])))

    x = on_grid(rows[:, C[col]])
    g5 = on_grid(rows[:, C["gamma5"]])
    return x, g5, np.mod(on_grid(cam + offset), TWO_PI)


_runs = threading.local()


def runs_here() -> int:
    """Model runs (solves) the calling thread has made: one fit's own count, where fits run
    side by side on one evaluator and its `evals` holds them all."""
    return getattr(_runs, "n", 0)


class Evaluator:
    """Machine m (with the effects its file carries) at rpm on one branch, on an n-point grid."""

    def __init__(self, m: Machine, rpm: float, n: int, branch: Branch | None = None,
                 offset: float = 0.0, branches: list[Branch] | None = None,
                 lowpass: int | None = None, steps: int = STEPS):
        self.m, self.rpm, self.n, self.offset = m, rpm, n, offset
        self.lowpass, self.steps = lowpass, steps
        self.own: Effects = fx.from_machine(m)
        if branch is None:
            m0, p, nodes = fx.apply(m, rpm, self.own)
            branches = branches or find_branches(m0, rpm, p, nodes, spp=steps)
            branch = branches[0]
        self.branches = branches or [branch]
        self.branch = branch
        self.x0 = branch.x0
        self._jac: np.ndarray | None = None  # the cycle map's at the branch (shared by fits)
        self._near_jacs: dict[tuple, np.ndarray] = {}  # the cycle map's at each near start
        self._finer: Evaluator | None = None
        self._step_changes: dict[tuple, np.ndarray] = {}  # per model and offset
        self.evals = 0
        self._cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._columns: dict[tuple, np.ndarray] = {}
        # per model solved: its steady cycle, the state it settled on (a near search's start)
        # and its cycle-to-cycle change (repeats); branches are found at STEPS: at another step
        # the branch's cycle is solved again
        self._solved: dict[tuple, tuple[np.ndarray, np.ndarray, float]] = (
            {(): (branch.steady.cycle, branch.x0, branch.change)} if steps == STEPS else {})
        # another steady response, found with some effects, that every model holding their
        # kinds is solved from (rebranch): per set of kinds, (those effects, its state, origin)
        self.rebranched: dict[frozenset[str], tuple[Effects, np.ndarray, str]] = {}
        self._rebranch_jacs: dict[frozenset[str], np.ndarray] = {}
        self.set_offset(offset)

    # the branch's own cycle: the nominal of this evaluator
    @property
    def nominal_periodic(self) -> bool:
        return self.branch.periodic

    @property
    def nominal_change(self) -> float:
        return self.branch.change

    @property
    def newton_tol(self) -> float:
        """Cycle change at which a fit's shooting stops: the branch's own repeat, as a fit's
        machine is a small change of the branch's and repeats no better (at 124.7 rpm the branch
        repeats to 0.6-0.8 %: Newton to 0.1 % stalled at 0.2 % and spent 30 cycles a solve)."""
        return min(max(NEWTON_TOL, self.nominal_change), NEWTON_TOL_MAX)

    @property
    def repeat_tol(self) -> float:
        """Cycle change above which a fit's solve is rescued, and does not repeat if it still
        changes that much after the rescue: RESCUE_OVER, or 3x the branch's own repeat."""
        return max(RESCUE_OVER, 3 * self.nominal_change)

    @property
    def stall_tol(self) -> float:
        """Cycle change below which a fit's shooting that a carried-over Jacobian no longer
        improves has reached the scheme's jitter: STALL_TOL, or the branch's own repeat (x
        STALL_OVER_OWN, up to OWN_REPEAT_CAP) where that is worse. At 124.7 rpm the branch
        repeats to 0.8 %: a fit's solve cannot beat that, and each went on to a fresh Jacobian
        and a five-step line search (313 Jacobians for 302 solves of a process load)."""
        return max(STALL_TOL, STALL_OVER_OWN * min(self.nominal_change, OWN_REPEAT_CAP))

    def set_offset(self, offset: float) -> None:
        """Re-align to a tachometer at cam angle `offset` rad (cheap: no model run)."""
        self.offset = offset
        self._cache.clear()
        self._columns.clear()
        self.nominal, self.gamma5, self.alpha2 = self.predict_all(())

    def nominal_at(self, offset: float) -> np.ndarray:
        """The branch's cycle seen from a tachometer at `offset` rad (for the offset search)."""
        return self.predict_at((), offset)

    def rows(self, effects: Effects, near: Effects | None = None) -> np.ndarray:
        """One steady cycle (rows of COLS) of the machine with effects, on this branch; near:
        a model already solved here whose settled state the solve starts from (a fit's local
        search: its points are small changes of the start's machine, not of the branch's)."""
        return self._solve(effects, near)[0]

    def rows_state(self, effects: Effects) -> np.ndarray:
        """The settled cycle-start state of the machine with effects (on this branch, or the
        response rebranch moved their kinds to)."""
        return self._solve(fx.motion_of(effects))[1]

    def origin_of(self, effects: Effects) -> str:
        """How the response the machine with effects is solved on was reached: the branch's
        origin, or the one rebranch moved their kinds to."""
        kinds = self._rebranch_kinds(fx.motion_of(effects))
        return self.branch.origin if kinds is None else self.rebranched[kinds][2]

    def _solve(self, effects: Effects, near: Effects | None = None
               ) -> tuple[np.ndarray, np.ndarray, float]:
        """(steady cycle, settled cycle-start state, cycle-to-cycle change) of the machine with
        effects (see rows)."""
        key = _key(effects)
        hit = self._solved.get(key)
        if hit is not None:
            return hit
        dyn = fx.motion_of(effects)
        if _key(dyn) != key:  # what the sensors read changes no motion: the motion's solve
            return self._solve(dyn, near)
        out = self._steady(dyn, near)
        if len(self._solved) > 4096:
            self._solved = {(): self._solved[()]}
            self._near_jacs.clear()
        self._solved[key] = out
        return out

    def repeats(self, effects: Effects, near: Effects | None = None) -> bool:
        """Whether the steady cycle of the machine with effects (solved from near's settled
        state where not solved yet) repeats to repeat_tol: a cycle that does not is one sample
        of a response that changes from cycle to cycle."""
        return self._solve(fx.motion_of(effects), near)[2] <= self.repeat_tol

    def _steady(self, dyn: Effects, near: Effects | None
                ) -> tuple[np.ndarray, np.ndarray, float]:
        """The shooting solve behind _solve (uncached): dyn holds no measurement effect."""
        self.evals += 1
        _runs.n = runs_here() + 1
        m2, p, nodes = fx.apply(self.m, self.rpm, self.own + dyn)
        kinds = None if near is not None else self._rebranch_kinds(dyn)
        if kinds is None:
            x0, jac = self._start(near), self._jacobian_at(near)
        else:
            x0, jac = self.rebranched[kinds][1], self._rebranch_jacobian(kinds)
        ss = steady_state(m2, self.rpm, p=p, tab=nodes, x0=x0, max_newton=6,
                          check_cycles=2, steps_per_period=self.steps,
                          jacobian=jac, newton_tol=self.newton_tol,
                          stall_tol=self.stall_tol)
        if ss.change > self.repeat_tol:
            ss = _better(ss, m2, self.rpm, p, nodes, x0, self.steps)
        return ss.cycle, ss.x0, ss.change

    def predict_orbit(self, effects: Effects, x0: np.ndarray) -> np.ndarray:
        """predict() on the orbit itself: solved from the cycle-start state x0 until its cycles
        repeat to ORBIT_TOL (or as near as the scheme's stick-slip lets Newton come),
        uncached. How far the twin's answer moves with its step, without where each solve's
        shooting stops: the near-undamped modes leave a solve stopped at a 0.25 % cycle change
        up to 1.9 % off its orbit, differently from each start and at each step (a fitted
        unbalance at 344.9 rpm: 1.4-1.9 % between the two steps so stopped, 0.3-0.4 % on the
        orbits, as for the nominal twin)."""
        dyn = fx.motion_of(effects)
        self.evals += 1
        _runs.n = runs_here() + 1
        m2, p, nodes = fx.apply(self.m, self.rpm, self.own + dyn)
        ss = steady_state(m2, self.rpm, p=p, tab=nodes, x0=x0, max_newton=12, check_cycles=2,
                          steps_per_period=self.steps, newton_tol=ORBIT_TOL)
        return self.measured(effects, ss.cycle)

    def step_change(self, effects: Effects) -> np.ndarray:
        """The finer twin's reading minus this one's (predict's grid), both on the orbit from
        the settled state of the effects' own solve (predict_orbit), the two solved side by
        side: how far the answer moves with the step, not where two shootings stopped. Kept
        per model and tachometer offset: the selection's floor asks for the nominal twin's in
        every round, and the uncertainty again for the final effects'."""
        key = (_key(fx.motion_of(effects)), _key(effects), self.offset)
        hit = self._step_changes.get(key)
        if hit is None:
            x0 = self.rows_state(effects)
            finer = self.finer()
            with ThreadPoolExecutor(max_workers=2) as pool:
                fine = pool.submit(finer.predict_orbit, effects, x0)
                own = self.predict_orbit(effects, x0)
                hit = self._step_changes[key] = fine.result() - own
        return hit

    def step_move(self, effects: Effects) -> float:
        """Sum of squares of step_change: how far the answer moves with the step."""
        return float(np.sum(self.step_change(effects) ** 2))

    def rebranch(self, effects: Effects, x0: np.ndarray, origin: str) -> None:
        """Solve every model holding the kinds of `effects` from x0 from now on: a steady
        response of the machine with them that is not the continuation of the nominal
        branch's (at 396.4 rpm an unbalance with a meshing error has two; from the branch the
        solves land on the one 4 % from the machine, which a speed ripple was then fitted to)."""
        kinds = self._kinds(effects)
        self.rebranched[kinds] = (tuple(effects), np.array(x0, dtype=float), origin)
        self._rebranch_jacs.pop(kinds, None)
        self._forget_solves()
        if self._finer is not None:
            self._finer.rebranch(effects, x0, origin)

    def unbranch(self, effects: Effects) -> None:
        """Undo rebranch for the kinds of effects: their models continue the branch again."""
        kinds = self._kinds(effects)
        if self.rebranched.pop(kinds, None) is not None:
            self._rebranch_jacs.pop(kinds, None)
            self._forget_solves()
        if self._finer is not None:
            self._finer.unbranch(effects)

    @staticmethod
    def _kinds(effects: Effects) -> frozenset[str]:
        kinds = frozenset(e.name for e in effects if e.name not in fx.MEASUREMENT)
        if not kinds:  # the empty set is held by every model, the nominal's too
            raise ValueError("rebranch: no effect that changes the motion")
        return kinds

    def _forget_solves(self) -> None:
        """Every solve but the branch's own, which may have started elsewhere now. Not while
        fits run: the selection moves responses between its rounds."""
        self._step_changes = {k: v for k, v in self._step_changes.items() if not k[0]}
        self._solved = {(): self._solved[()]} if () in self._solved else {}
        self._near_jacs.clear()
        self.set_offset(self.offset)

    def _rebranch_kinds(self, dyn: Effects) -> frozenset[str] | None:
        """The largest set of rebranched kinds that the model dyn holds, if any (of two as
        large, the one rebranched first)."""
        names = {e.name for e in dyn}
        held = [k for k in self.rebranched if k <= names]
        return max(held, key=len) if held else None

    def _rebranch_jacobian(self, kinds: frozenset[str]) -> np.ndarray:
        jac = self._rebranch_jacs.get(kinds)
        if jac is None:
            effects, x0, _ = self.rebranched[kinds]
            m2, p, nodes = fx.apply(self.m, self.rpm, self.own + effects)
            jac = self._rebranch_jacs[kinds] = cycle_jacobian(m2, self.rpm, x0, p, nodes,
                                                              self.steps)
        return jac

    def measured(self, effects: Effects, rows: np.ndarray, offset: float | None = None
                 ) -> np.ndarray:
        """What the accelerometer reads / R_a on the grid from a cycle (rows of COLS) of the
        machine with effects, through the tachometer at offset rad (default: this one's)."""
        offset = self.offset if offset is None else offset
        acc, g5, _ = align(rows, self.rpm, offset + _extra(effects), self.n)
        return lowpass(fx.measure(self.own + tuple(effects), g5, acc, self.m.R_a) / self.m.R_a,
                       self.lowpass)

    def _start(self, near: Effects | None) -> np.ndarray:
        """Where a solve starts: the settled state of near (solved first if need be), else the
        branch's."""
        return self.x0 if near is None else self.rows_state(near)

    def finer(self) -> Evaluator:
        """This evaluator at twice the integration steps, on the same branch and tachometer: how
        far the twin's answer moves with its own step is a floor under how well it can match
        an independent machine (a few per mille; a few percent where impacts rattle). Its solves
        start from the branch's state, as the twin's own do, so that the move holds the
        shooting's own stop as well as the step's."""
        if self._finer is None:
            finer = Evaluator(self.m, self.rpm, self.n, branch=self.branch,
                              branches=self.branches, offset=self.offset,
                              lowpass=self.lowpass, steps=2 * self.steps)
            for effects, x0, origin in self.rebranched.values():
                finer.rebranch(effects, x0, origin)
            self._finer = finer  # published once it starts where this one does
        if self._finer.offset != self.offset:
            self._finer.set_offset(self.offset)
        return self._finer

    def _jacobian_at(self, near: Effects | None) -> np.ndarray:
        """The Jacobian a solve from near's settled state starts from: the cycle map's there,
        computed once per near start (a local search's points are small changes of that
        machine, whose map differs from the branch's where the effect is large), else the
        branch's."""
        dyn = fx.motion_of(near or ())
        if not dyn:
            return self.jacobian()
        key = _key(dyn)
        jac = self._near_jacs.get(key)
        if jac is None:
            m2, p, nodes = fx.apply(self.m, self.rpm, self.own + dyn)
            jac = self._near_jacs[key] = cycle_jacobian(m2, self.rpm, self._start(dyn), p,
                                                         nodes, self.steps)
        return jac

    def jacobian(self) -> np.ndarray:
        """The branch's cycle-map Jacobian (minus I), computed once: every fit's shooting
        starts from it, as a fit's machine is a small change of the branch's."""
        if self._jac is None:
            m0, p, nodes = fx.apply(self.m, self.rpm, self.own)
            self._jac = cycle_jacobian(m0, self.rpm, self.x0, p, nodes, self.steps)
        return self._jac

    def predict_all(self, effects: Effects, near: Effects | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a_t / R_a, gamma5, cam angle) on the grid with the effects added (solved from
        near's settled state where given, see rows)."""
        key = _key(effects)
        hit = self._cache.get(key)
        if hit is None:
            acc, g5, cam = align(self.rows(effects, near), self.rpm,
                                 self.offset + _extra(effects), self.n)
            a = fx.measure(self.own + tuple(effects), g5, acc, self.m.R_a) / self.m.R_a
            a = lowpass(a, self.lowpass)
            if len(self._cache) > 4096:
                self._cache.clear()
            hit = self._cache[key] = (a, g5, cam)
        return hit

    def predict(self, effects: Effect | Effects | None, near: Effects | None = None
                ) -> np.ndarray:
        """What the accelerometer reads / R_a (rad/s^2) with the effects added."""
        return self.predict_all(fx.as_effects(effects), near)[0]

    def predict_at(self, effects: Effects, offset: float) -> np.ndarray:
        """predict() seen from a tachometer at another offset (no cache: the offset search)."""
        return self.measured(effects, self.rows(effects), offset)

    def column(self, effects: Effects, col: str) -> np.ndarray:
        """A column of the model's cycle (integrate.COLS) on the grid, with effects added;
        kept, as the fitters' screens ask for the same one many times."""
        key = (_key(effects), col)
        hit = self._columns.get(key)
        if hit is None:
            hit = self._columns[key] = align(self.rows(effects), self.rpm, self.offset, self.n,
                                             col)[0]
        return hit


def _better(ss: SteadyState, m: Machine, rpm: float, p, nodes, x0, steps: int) -> SteadyState:
    """Far from the branch's orbit after a warm start: let the machine settle from there first
    (a parameter change, as continuation), never from rest (which may land on another branch)."""
    x = transient(m, rpm, x0, 20.0, p, nodes, steps)
    ss2 = steady_state(m, rpm, p=p, tab=nodes, x0=x, max_newton=8, check_cycles=2,
                       steps_per_period=steps)
    return ss2 if ss2.change < ss.change else ss


def _extra(effects: Effects) -> float:
    """The tachometer correction (rad) a tacho_offset nuisance in effects adds."""
    return sum(math.radians(e.parameters["deg"]) for e in effects if e.name == "tacho_offset")


def _key(effects: Sequence[Effect]) -> tuple:
    return tuple((e.name, *sorted(e.parameters.items())) for e in effects)


class FitView(Protocol):
    """What a fitter sees (View or Stack): the model so far and the model with an effect."""

    m: Machine
    nominal: np.ndarray
    gamma5: np.ndarray
    alpha2: np.ndarray
    floor: float  # NRMSE the twin cannot beat on this target (0: not known)

    @property
    def evals(self) -> int: ...

    def predict(self, effect: Effect | Effects | None) -> np.ndarray: ...

    def repeats(self, effect: Effect | Effects | None) -> bool: ...

    def features(self, fn: Callable[[View], np.ndarray]) -> np.ndarray: ...

    def near(self, effect: Effect) -> FitView: ...

    def shifted(self, deg: float) -> FitView: ...

    @property
    def offset_deg(self) -> float: ...

    @property
    def rpms(self) -> tuple[float, ...]: ...


class View:
    """An evaluator with effects already underneath: predict(e) is the model with base + e,
    solved from the branch's state or, in a view near(e0), from base + e0's."""

    def __init__(self, ev: Evaluator, base: Effects = (), start: Effects | None = None,
                 floor: float = 0.0):
        self.ev, self.base, self.start, self.floor = ev, tuple(base), start, floor
        self.m = ev.m
        self.nominal, self.gamma5, self.alpha2 = ev.predict_all(self.base)

    @property
    def evals(self) -> int:
        return self.ev.evals

    def features(self, fn: Callable[[View], np.ndarray]) -> np.ndarray:
        """fn(view) -> regressor on this grid (the fitters' cheap screens)."""
        return fn(self)

    def _with(self, effect: Effect | Effects | None) -> Effects:
        added = tuple(e for e in fx.as_effects(effect))
        names = {e.name for e in added}
        return tuple(e for e in self.base if e.name not in names) + added

    def predict(self, effect: Effect | Effects | None) -> np.ndarray:
        return self.ev.predict(self._with(effect), self.start)

    def repeats(self, effect: Effect | Effects | None) -> bool:
        """Whether the model with the effect repeats (Evaluator.repeats)."""
        return self.ev.repeats(self._with(effect), self.start)

    def near(self, effect: Effect) -> View:
        """This view, its solves started from the settled state of base + effect."""
        start = self._with(effect)
        self.ev.predict(start, self.start)
        return View(self.ev, self.base, start, self.floor)

    @property
    def offset_deg(self) -> float:
        """The tachometer correction (deg) base holds."""
        return math.degrees(_extra(self.base))

    @property
    def rpms(self) -> tuple[float, ...]:
        """The camshaft speed (rpm) of each experiment seen."""
        return (self.ev.rpm,)

    def shifted(self, deg: float) -> View:
        """This view with base's tachometer correction set to deg (no model run)."""
        return View(self.ev, self._with(Effect("tacho_offset", {"deg": float(deg)})), self.start,
                    self.floor)


class Stack:
    """Several experiments as one: predictions concatenated, each block divided by `scale`
    (its measured rms relative to the first's), so that a fast speed does not outweigh a
    slow one."""

    def __init__(self, views: Sequence[View], scales: Sequence[float], floor: float = 0.0):
        self.views, self.scales = list(views), [float(s) for s in scales]
        self.m, self.floor = self.views[0].m, floor
        self.nominal = self._cat([v.nominal for v in self.views])
        self.gamma5 = np.concatenate([v.gamma5 for v in self.views])
        self.alpha2 = np.concatenate([v.alpha2 for v in self.views])

    def _cat(self, parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([p / s for p, s in zip(parts, self.scales, strict=True)])

    @property
    def evals(self) -> int:
        return sum(v.evals for v in self.views)

    def predict(self, effect: Effect | Effects | None) -> np.ndarray:
        return self._cat([v.predict(effect) for v in self.views])

    def repeats(self, effect: Effect | Effects | None) -> bool:
        return all(v.repeats(effect) for v in self.views)

    def features(self, fn: Callable[[View], np.ndarray]) -> np.ndarray:
        return self._cat([fn(v) for v in self.views])

    def near(self, effect: Effect) -> Stack:
        return Stack([v.near(effect) for v in self.views], self.scales, self.floor)

    @property
    def offset_deg(self) -> float:
        return self.views[0].offset_deg

    @property
    def rpms(self) -> tuple[float, ...]:
        return tuple(r for v in self.views for r in v.rpms)

    def shifted(self, deg: float) -> Stack:
        return Stack([v.shifted(deg) for v in self.views], self.scales, self.floor)
