"""Choosing the effects: forward selection on held-out cycles, a joint refit, uncertainties.

Cycles of each experiment (one speed of one recording) are split in time order three ways:
the fit cycles fit the candidates, the select cycles choose among them, the evaluated cycles
report the error and are used for nothing else. An effect is added only if, on the select
cycles, it removes at least half of the current model's mean-square error above the floor
(the measured cycle-to-cycle spread, the twin's own, and its floor against a real machine:
a twin whose cycle repeats to 0.8 % near a bifurcation matches no better); when no
single effect does but one removes a fifth, pairs of effects are tried (a worn machine rarely
has one fault), and so they are where the first removes half but not nine tenths, or leaves
25 times the floor's mean square with its own step sensitivity (a play fitted without the
unbalance that rattles it takes a wrong size, and what it rattles against does not help
alone). Where the nominal twin leaves 25 times the floor's mean square, or a lone play's pair
scan leaves more than the stop, a play and an unbalance are also fitted together in widening
bands (_impact_pair): their cost is smooth only below the ringing. At most three; then every
parameter is refined jointly. Where the machine does not repeat its cycle at the recorded
speed, no effect is blamed for the spread.
Once effects are taken, the floor for the next grows by what they add to the twin's own step
sensitivity (its answer at twice the integration steps): a play's impacts make the twin's
cycle a few percent uncertain against any other machine, and a next effect must not be fitted
to that (a pair's own fit, and the shake, are judged without it: at a pair's rim it is large).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from ..model import effects as fx
from ..model.branches import SAME_BRANCH, Branch, flank_branches
from ..model.effects import Effect, Effects
from ..model.integrate import C, cycle_change
from ..model.machine import Machine
from .evaluation import Evaluator, Stack, View, lowpass, runs_here
from .fitters import (
    FITTERS,
    OFFSET_KEY,
    SCREENS,
    SPANS,
    coarse_drifts,
    first_pass,
    normalized_lsq,
    polish,
)
from .offset import correlation_length

MODEL_FLOOR = 0.015    # NRMSE of the nominal twin against an independent nominal machine
NO_REPEAT_SPREAD = 0.03
MAX_EFFECTS = 3
ADD_SHARE = 0.5        # share of the error above the floor an added effect must remove
PAIR_SHARE = 0.2       # a first effect that removes this much is tried in pairs
LATER_SHARE = 0.5      # an effect added to others must also halve what is left ...
DARK_SHARE = 0.75      # ... and remove three quarters of it if it did not rank in the first
PROMISING = 4          # round's best four (a friction increase under a lone backlash took
                       # 63 % of the impact's model error; under a cam bump, 80 % of its own)
WELL_SHARE = 0.9       # a first effect that removes less is tried with every second ...
LEFT_OVER = 25.0       # ... as is one that leaves this many times the floor's mean square,
                       # its own step sensitivity in it (a play fitted 7 % large without the
                       # unbalance that rattles it, 255.1 rpm: 93 % of the error above the
                       # floor removed, 0.17 left, 53x the floor with the play, 0.024)
OWN_REPEAT_MAX = 0.01  # the twin's own cycle-to-cycle change joins the floor, up to this
STEP_FLOOR_MAX = 0.05  # a play's impacts move the twin 1-4 % at twice its steps; more is the
                       # finer twin on another steady response (0.48 at 200 rpm on one machine)
STOP = 1.5             # a model whose mean square error is below STOP x the floor's leaves
                       # nothing to explain: the selection stops there
# a round's race: a candidate's dear stages (fitters.dear) are skipped where another candidate
# already leaves no more than the selection's stop and its own first pass leaves RACE_BEHIND x
# that one's mean square: it can no longer tie (at 124.7 rpm a ripple's grid, 0.25 NRMSE
# behind a load at 0.028, took 23 s of the round's 38)
RACE_BEHIND = 10.0


@dataclass
class Experiment:
    """One speed of one recording: cycles (k, n) in rad/s^2 split three ways, and its twin."""

    source: str
    rpm: float
    fit: np.ndarray
    select: np.ndarray
    eval: np.ndarray
    spread: float                 # cycle-to-cycle rms about the mean, relative to its rms
    twin: Evaluator | None = None  # attached by pipeline.attach_twins
    notes: list[str] = field(default_factory=list)
    lowpass: int | None = None    # harmonics kept where the DAQ rate is too low for the modes

    @property
    def ev(self) -> Evaluator:
        """The twin this experiment is compared with (on its branch, at its offset)."""
        if self.twin is None:
            raise RuntimeError("no twin attached to this experiment yet")
        return self.twin

    @property
    def fit_mean(self) -> np.ndarray:
        return self.fit.mean(axis=0)

    @property
    def scale(self) -> float:
        return float(np.sqrt(np.mean(self.fit_mean**2)))


def split(cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, str | None]:
    """Time order, no leakage: half to fit, a fifth to select, the rest to evaluate."""
    k = cycles.shape[0]
    if k < 3:
        return cycles[:1], cycles[:1], cycles[1:], ("only 2 cycles: the effects are chosen on "
                                                    "the fitted cycle")
    k_sel = max(1, round(0.2 * k))
    k_fit = max(1, min(round(0.5 * k), k - k_sel - 1))
    return cycles[:k_fit], cycles[k_fit:k_fit + k_sel], cycles[k_fit + k_sel:], None


def spread(cycles: np.ndarray) -> float:
    """Cycle-to-cycle rms spread about the mean, relative to the mean's rms."""
    mean = cycles.mean(axis=0)
    scale = float(np.sqrt(np.mean(mean**2)))
    if scale == 0.0:  # no motion at all (a dead channel): no spread to speak of
        return math.inf
    return float(np.sqrt(np.mean((cycles - mean) ** 2)) / scale)


def nrmse(meas: np.ndarray, pred: np.ndarray) -> float:
    """rms(measured - model) / rms(measured) over all rows of meas (cycles)."""
    meas = np.atleast_2d(meas)
    return float(np.sqrt(np.mean((meas - pred) ** 2)) / np.sqrt(np.mean(meas**2)))


def _fit_err(exps: list[Experiment], effects: Effects) -> float:
    """The effects' pooled, weighted NRMSE on the fit cycles (what every search minimizes)."""
    return pooled(exps, "fit", effects, weighted=True)[0]


def pooled(exps: list[Experiment], part: str, effects: Effects,
           weighted: bool = False) -> tuple[float, float]:
    """(nrmse, rms error rad/s^2) over one part of every experiment together; weighted: each
    experiment divided by its scale (the selection's measure)."""
    num = den = 0.0
    count = 0
    for e in exps:
        cyc = getattr(e, part)
        w = 1.0 / e.scale**2 if weighted else 1.0
        pred = e.ev.predict(effects)
        num += w * float(np.sum((cyc - pred) ** 2))
        den += w * float(np.sum(cyc**2))
        count += cyc.size
    return math.sqrt(num / den), math.sqrt(num / max(count, 1))


@dataclass
class Candidate:
    """One effect fitted on top of `base`: its parameters and its errors."""

    name: str
    parameters: dict[str, float]
    base: Effects
    fit_nrmse: float = math.inf
    select_nrmse: float = math.inf
    seconds: float = 0.0
    evals: int = 0
    error: str | None = None   # the fitter raised, or it was never fitted: reported, never
    #                            chosen
    skipped: list[str] = field(default_factory=list)  # dear stages left out (the race)

    @property
    def effect(self) -> Effect:
        return Effect(self.name, self.parameters)

    @property
    def model(self) -> Effects:
        return (*self.base, self.effect)


def floor2_of(exps: list[Experiment]) -> float:
    """Mean square NRMSE the twin cannot beat: the cycles' spread, the twin's own repeat and
    its floor against an independent machine (not its step sensitivity with effects)."""
    return float(np.mean([e.spread**2 + min(e.ev.nominal_change, OWN_REPEAT_MAX)**2
                          for e in exps])) + MODEL_FLOOR**2


def _fit_view(exps: list[Experiment], base: Effects):
    """What a fitter sees: the model with base underneath over every experiment (one View, or
    a Stack weighted by scale), with the floor, and the fit cycles' means it is fitted to."""
    floor = math.sqrt(floor2_of(exps))
    views = [View(e.ev, base, floor=floor) for e in exps]
    s0 = exps[0].scale
    ev = views[0] if len(views) == 1 else Stack(views, [e.scale / s0 for e in exps], floor)
    return ev, np.concatenate([e.fit_mean / (e.scale / s0) for e in exps])


def fit_candidate(exps: list[Experiment], name: str, base: Effects, dear_stages: bool = True,
                  coarse: bool = False) -> Candidate:
    """Fit one effect on top of base on the fit cycles of every experiment (without the
    fitter's dear stages where dear_stages is False: a race's first pass, the stages it
    skipped noted in the candidate's `skipped`; coarse: a drift's fine grid left out, as a
    pair scan refits the second effect at each size of the first)."""
    t0 = time.perf_counter()
    ev, target = _fit_view(exps, base)
    e0 = runs_here()
    skipped: list[str] = []
    try:
        with coarse_drifts() if coarse else nullcontext():
            if not dear_stages:
                with first_pass() as skipped:
                    params = FITTERS[name](ev, target)
            else:
                params = FITTERS[name](ev, target)
    except Exception as err:  # one candidate that cannot be fitted must not end the analysis
        return Candidate(name, {}, base, seconds=time.perf_counter() - t0,
                         error=f"{type(err).__name__}: {err}")
    if OFFSET_KEY in params:  # the fitter estimated the tachometer's correction with its effect
        off = Effect("tacho_offset", {"deg": params.pop(OFFSET_KEY)})
        base = (off, *(e for e in base if e.name != off.name))
    c = Candidate(name, params, base, skipped=list(dict.fromkeys(skipped)))
    c.fit_nrmse = _fit_err(exps, c.model)
    c.select_nrmse = pooled(exps, "select", c.model, weighted=True)[0]
    c.seconds, c.evals = time.perf_counter() - t0, runs_here() - e0
    return c


@dataclass
class Selection:
    effects: Effects
    reason: str
    rounds: list[list[Candidate]]
    floor: float
    ambiguous: list[str] = field(default_factory=list)   # every effect's ties together
    ties: list[list[str]] = field(default_factory=list)   # per effect
    uncertainty: list[dict[str, float]] = field(default_factory=list)
    unexplained: str = ""  # what is left is LEFT_OVER x the floor's mean square or more


# the fitters from the dearest (model runs and seconds, measured): started first, so that the
# two workers finish together
DEAREST_FIRST = ("process_load", "rocker_unbalance", "input_speed_ripple", "cam_profile_error",
                 "belt_meshing", "flywheel_change", "friction_increase", "cam_backlash",
                 "belt_stiffness_loss")


class _Round:
    """A round's candidates fitted on top of base: with floor2, a race (first passes now, the
    full fits of those still in it when complete() is asked, against the best so far, which
    may be a pair scanned in between); without it, full fits at once. Names in `defer` are
    fitted only when more() is asked (a pair search's positional seconds)."""

    def __init__(self, exps, names, base: Effects, workers: int, floor2: float | None = None,
                 defer: tuple[str, ...] = ()):
        self.exps, self.base, self.workers, self.floor2 = exps, base, workers, floor2
        self.deferred = [n for n in names if n in defer]
        self._done = floor2 is None
        self.fits = self._first([n for n in names if n not in defer])

    def _first(self, names: list[str]) -> list[Candidate]:
        """The names fitted, the dearest started first: first passes while the race is on,
        full fits once it is done (or where there is none)."""
        rank = {n: i for i, n in enumerate(DEAREST_FIRST)}
        names = sorted(names, key=lambda n: rank.get(n, len(rank)))
        return self._map(lambda n: fit_candidate(self.exps, n, self.base, self._done), names)

    def more(self) -> list[Candidate]:
        """The deferred candidates, fitted once (the cheap ones in full: cheap_in_full): the
        candidates new to the round; [] once asked."""
        names, self.deferred = self.deferred, []
        if not names:
            return []
        self.fits += self._first(names)
        self.cheap_in_full()
        return [c for c in self.fits if c.name in names]

    def _map(self, fn, items) -> list:
        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            return list(pool.map(fn, items))

    def _refit(self, which: Callable[[Candidate], bool], coarse: bool = False) -> None:
        self._refit_these([c for c in self.fits if c.skipped and which(c)], coarse)

    def _refit_these(self, again: list[Candidate], coarse: bool = False) -> None:
        full = self._map(lambda c: fit_candidate(self.exps, c.name, self.base, coarse=coarse),
                         again)
        redone = {c.name: _after(c, f) for c, f in zip(again, full, strict=True)}
        self.fits = [redone.get(c.name, c) for c in self.fits]

    def cheap_in_full(self) -> list[Candidate]:
        """Every candidate whose first pass counted fewer than CHEAP_RUNS model runs, in full
        (a pair scan's cheap second effects: a full fit counts no fewer runs than its first
        pass, so no dearer one can be cheap)."""
        if not self._done:
            self._refit(lambda c: c.evals < CHEAP_RUNS, coarse=True)
        return self.fits

    def complete(self, best: float = math.inf) -> list[Candidate]:
        """The candidates, every one still in the race against the round's best so far and
        `best` (select nrmse) fitted in full, the leading first passes first (as many as there
        are workers), the race judged again after them; the others keep their first pass. A
        cam dent's first pass left 0.069 at 305 rpm and held every other candidate in the race;
        in full it leaves 0.004, and a flywheel's fine grid (4.5 s) is not needed."""
        if not self._done and self.floor2 is not None:
            floor2 = self.floor2
            pending = sorted((c for c in self.fits if c.skipped and c.error is None),
                             key=lambda c: c.select_nrmse)
            for batch in (slice(0, self.workers), slice(self.workers, None)):
                best = min([best, *(c.select_nrmse for c in self.fits if c.error is None)])
                self._refit_these([c for c in pending[batch] if _in_race(c, best, floor2)])
            self._done = True
        return self.fits

    def pairable(self) -> list[Candidate]:
        """complete()'s candidates a pair scan may take as second effects, the deferred ones
        fitted first."""
        self.more()
        return _pairable(self.complete())

    def more_pairable(self) -> list[Candidate]:
        """more()'s candidates a pair scan may take as second effects."""
        return _pairable(self.more())

    def unfitted(self) -> list[Candidate]:
        """The deferred candidates never fitted, as the report lists them: no parameters, no
        nrmse (inf: null in the report), the reason as their error."""
        return [Candidate(n, {}, self.base, error=UNFITTED) for n in self.deferred]

    def said(self, say: Callable[[str], None]) -> list[Candidate]:
        """The completed candidates, each said, best first; then the deferred ones never
        fitted, if any."""
        for c in self.complete():
            say(f"  {'+'.join(e.name for e in c.base) + ' + ' if c.base else ''}{c.name:20s} "
                f"select nrmse {c.select_nrmse:.4f}  ({c.seconds:.2f} s, {c.evals} model runs) "
                f"{_fmt(c.parameters)}"
                + (f"  [far behind: no {', '.join(c.skipped)}]" if c.skipped else ""))
        if self.deferred:
            say(f"  not fitted on top of {_names(real_of(self.base))}: "
                f"{', '.join(self.deferred)} ({UNFITTED_WHY})")
        return sorted(self.fits, key=lambda c: c.select_nrmse)


def _fit_all(exps, names, base, say, workers, floor2: float | None = None) -> list[Candidate]:
    """Every candidate fitted on top of base, best first. With floor2, a race: all first
    without their dear stages, then again in full those that can still matter (_in_race);
    the others keep their first pass, its skipped stages noted."""
    return _Round(exps, names, base, workers, floor2).said(say)


def _in_race(c: Candidate, best: float, floor2: float) -> bool:
    """Whether c's dear stages can still matter: unless the round's best first pass (select
    nrmse `best`) is already at the selection's stop and c's leaves RACE_BEHIND x its mean
    square."""
    return not (best**2 < STOP * floor2 and c.select_nrmse**2 > RACE_BEHIND * best**2)


JOINT_TOP = 4  # a later round's best candidates refined jointly with the effects taken


def _joint_refits(exps: list[Experiment], fits: list[Candidate], say: Callable[[str], None],
                  workers: int) -> list[Candidate]:
    """A later round's best JOINT_TOP real candidates, each with every continuous parameter
    refined jointly with the effects taken (the nuisance underneath as it is), kept where the
    fit cycles agree, best first. Fitted alone, the first effect took part of the second's
    share, and the second fitted on top of it was judged short (396.4 rpm, an unbalance under
    a meshing error: its torque 19 % low, and the meshing then removed 62 % of what was left,
    needing 75)."""
    top = [c for c in fits if c.error is None and c.name not in fx.NUISANCE][:JOINT_TOP]

    def one(c: Candidate) -> Candidate:
        t0, e0 = time.perf_counter(), runs_here()
        nuis = tuple(e for e in c.base if e.name in fx.NUISANCE)
        model = (*nuis, *joint_refine(exps, real_of(c.model), nuis, check=False,
                                      polished=False))
        err = _fit_err(exps, model)
        if err >= c.fit_nrmse:
            return c
        j = _refit_of(exps, c, model, t0, e0, err)
        say(f"  {_names(real_of(j.model))} refined jointly: select nrmse {j.select_nrmse:.4f}"
            f"  {' '.join(_fmt(e.parameters) for e in real_of(j.model))}")
        return j

    with ThreadPoolExecutor(max_workers=workers) as pool:
        joint = {id(c): j for c, j in zip(top, pool.map(one, top), strict=True)}
    return sorted((joint.get(id(c), c) for c in fits), key=lambda c: c.select_nrmse)


def _refit_of(exps: list[Experiment], c: Candidate, model: Effects, t0: float, e0: int,
              fit_err: float | None = None) -> Candidate:
    """Candidate c refitted as `model` (its own effect last, what is under it before), with
    its errors, and the seconds and model runs since (t0, e0) added to c's."""
    return Candidate(c.name, model[-1].parameters, model[:-1],
                     fit_nrmse=_fit_err(exps, model) if fit_err is None else fit_err,
                     select_nrmse=pooled(exps, "select", model, weighted=True)[0],
                     seconds=c.seconds + time.perf_counter() - t0,
                     evals=c.evals + runs_here() - e0, skipped=c.skipped)


def _after(first: Candidate, full: Candidate) -> Candidate:
    """The full fit, with the first pass's seconds and model runs added (its solves are reused
    from the evaluator's cache)."""
    full.seconds += first.seconds
    full.evals += first.evals
    return full


def select(exps: list[Experiment], candidates: tuple[str, ...] = fx.NAMES,
           progress: Callable[[str], None] | None = None, workers: int = 2) -> Selection:
    """Forward selection (module docstring) over the experiments' select cycles."""
    say = progress or (lambda s: print(s, file=sys.stderr))
    floor2 = floor2_of(exps)
    floor = math.sqrt(floor2)
    if any(not e.ev.nominal_periodic and e.spread > NO_REPEAT_SPREAD for e in exps):
        return Selection((), "no repeating cycle at this speed: the machine's cycles differ by "
                         f"{100 * max(e.spread for e in exps):.1f} % and so do the twin's; no "
                         "effect is blamed for that", [], floor)
    chosen: Effects = ()
    rounds: list[list[Candidate]] = []
    cur = pooled(exps, "select", chosen, weighted=True)[0]
    say(f"nominal twin: select nrmse {cur:.4f}, floor {floor:.4f}")
    reason = ""
    partial = False  # the first effect removed less than WELL_SHARE of the excess, or left
    #                  LEFT_OVER x the floor with it (judged once that floor is known)
    took_first = False  # the first effect was taken in the last round, alone
    ties: dict[str, list[str]] = {}  # per effect taken: the candidates as good in its round
    free_offset = "tacho_offset" in candidates  # the tachometer's correction a nuisance here
    floor2_0 = floor2
    floored: set[str] = set()  # the effects whose step sensitivity floor2 holds
    freed_tried = False  # a round has fitted the candidates with the correction freed
    while len(real_of(chosen)) < MAX_EFFECTS:
        moved = (other_branch(exps, chosen, say, workers)
                 if real_of(chosen) and cur**2 >= STOP * floor2 else None)
        if moved is not None:
            there = joint_refine(exps, moved)
            cur_there = pooled(exps, "select", there, weighted=True)[0]
            if cur_there < cur:
                chosen, cur = there, cur_there
                say(f"  {_names(real_of(chosen))} on that response, refined: select nrmse "
                    f"{cur:.4f}  {' '.join(_fmt(e.parameters) for e in real_of(chosen))}")
            else:  # the select cycles disagree: back on the response continued
                for e in exps:
                    e.ev.unbranch(moved)
                say(f"  on that response the select cycles leave {cur_there:.4f}: not used")
        if real_of(chosen):  # what the effects taken add to the twin's own floor
            floor2 = _floor_with(exps, chosen, floor2_0, say)
            floored = {e.name for e in real_of(chosen)}
            say(f"  floor with {_names(real_of(chosen))}: "
                f"{math.sqrt(floor2):.4f} (the twin's own step sensitivity with them)")
        within = cur**2 < STOP * floor2
        if within:
            why = "" if floor2 == floor2_0 else (
                f", {math.sqrt(floor2 - floor2_0):.4f} of it the twin's own step sensitivity "
                f"with {_names(real_of(chosen))}")
            reason = (f"the remaining error ({cur:.4f}) is within the floor "
                      f"({math.sqrt(floor2):.4f}{why}): nothing left to explain")
            # a correction taken with the effects can hold what a next one shifts (a friction
            # under a cam bump): that is looked at once, with the correction freed
            if freed_tried or _correction(chosen) is None:
                break
        if took_first and len(real_of(chosen)) == 1:
            partial = partial or cur**2 >= LEFT_OVER * floor2
        took_first = False
        names = [n for n in candidates if n not in {e.name for e in chosen}]
        if not names:
            break
        if within:  # only the candidates with the correction freed, judged on what is left
            pair, unfitted, freed_tried = None, [], True
            fits = _offset_freed(exps, [], names, chosen, say, workers, floor2)
        elif partial and len(real_of(chosen)) == 1:
            # the first effect left much: fitted alone it took a wrong size (a play without
            # what rattles it), so its size is scanned under each second, against its rescan
            # alone (at its take); the round's dear full fits wait for that scan, which they
            # rarely beat (at 200 rpm a play and an unbalance: 90 s of them, behind the pair)
            # (the positional seconds only where the others' pairs leave more than the floor,
            # as in _best_pair)
            rnd = _Round(exps, names, chosen, workers, floor2, defer=fx.POSITIONAL)
            # a pair's own fit is judged against the floor without the lone effect's step
            # sensitivity: that grows the floor for a next effect, and at a pair's rim (the
            # bench's play and unbalance at 200 rpm: 0.033, the hole beside it 0.0075) it is
            # large where impacts are marginal
            pair = _scan_pairs(exps, _pairable(rnd.cheap_in_full()), say, workers, floor2_0,
                               full=rnd.pairable, more=rnd.more_pairable)
            if pair is None or pair.fit_nrmse**2 >= STOP * floor2_0:
                pair = _better_pair(pair, _impact_pair(exps, rounds[0], say, workers,
                                                       real_of(chosen)[0].name, free_offset))
            rnd.complete(pair.select_nrmse if pair is not None else math.inf)
            fits = rnd.said(say)
            unfitted = rnd.unfitted()
        else:
            pair, unfitted = None, []
            fits = _fit_all(exps, names, chosen, say, workers, floor2)
            if chosen:
                fits = _joint_refits(exps, fits, say, workers)
                fits = _offset_freed(exps, fits, names, chosen, say, workers, floor2)
                freed_tried = freed_tried or _correction(chosen) is not None
            if not chosen and free_offset:
                fits = _offset_refits(exps, fits, say, workers, floor2)
                fits = _offset_undone(exps, fits, names, say, workers, floor2)
        if within and not any(cur**2 - c.select_nrmse**2 >= _later_share(c, rounds[0])
                              * cur**2 for c in fits):
            break  # nothing freed removes its share of what is left: the floor's reason stands
        rounds.append(fits + unfitted)
        excess, best = cur**2 - floor2, fits[0]
        if pair is not None and pair.select_nrmse < best.select_nrmse:
            rounds.append([pair])
            best = pair
        gain = cur**2 - best.select_nrmse**2
        if chosen:  # the best candidate that passes its own share of what is left
            best = next((c for c in (best, *fits) if cur**2 - c.select_nrmse**2
                         >= _later_share(c, rounds[0]) * cur**2), best)
            gain = cur**2 - best.select_nrmse**2
        if gain >= ADD_SHARE * excess and (not chosen or gain >= _later_share(best, rounds[0])
                                           * cur**2):
            first = not chosen
            ties[best.name] = _ties(fits, best, floor2)
            prev, chosen, cur = cur, best.model, best.select_nrmse
            if len(chosen) > 1:  # settle them together (an offset with its effect too)
                chosen = shake(exps, joint_refine(exps, chosen), floor2_0, workers)
                cur = pooled(exps, "select", chosen, weighted=True)[0]
            if first and cur**2 >= STOP * floor2:
                # fitted alone, an impact's size can stop in a hole of its cost beside the
                # truth's: its size is rescanned alone before anything is fitted on top (a
                # play at 247 rpm fitted 14 % large left 0.166, and a ripple was taken for
                # that; rescanned, 0.007)
                lone = _rescan_alone(exps, chosen)
                cur_lone = pooled(exps, "select", lone, weighted=True)[0]
                if cur_lone < cur:
                    say(f"  {real_of(lone)[0].name} rescanned alone: select nrmse "
                        f"{cur_lone:.4f}  {_fmt(real_of(lone)[0].parameters)}")
                    chosen, cur = lone, cur_lone
            gain = prev**2 - cur**2
            partial, took_first = first and gain < WELL_SHARE * excess, first
            reason = (f"{_names(real_of(chosen))} remove"
                      f"{'s' if len(real_of(chosen)) == 1 else ''} "
                      f"{100 * gain / excess:.0f} % of the error above the floor"
                      if not within else
                      f"{_names(real_of(chosen))} remove {100 * gain / prev**2:.0f} % of what "
                      "was left within the floor, with the tachometer correction freed")
        elif not chosen and (gain >= PAIR_SHARE * excess
                             or (cur**2 >= LEFT_OVER * floor2 and _impact_ready(fits))):
            # pairs: for the first step only (a play with what rattles it need not show alone)
            pair = _best_pair(exps, fits, say, workers, floor2) \
                if gain >= PAIR_SHARE * excess else None
            if cur**2 >= LEFT_OVER * floor2 and (
                    pair is None or pair.fit_nrmse**2 >= STOP * floor2):
                pair = _better_pair(pair, _impact_pair(exps, fits, say, workers,
                                                       free_offset=free_offset))
            gain2 = cur**2 - pair.select_nrmse**2 if pair else 0.0
            if pair is None or gain2 < ADD_SHARE * excess:
                reason = (f"no effect or pair removes half of the error above the floor (best "
                          f"{best.name}: {100 * gain / excess:.0f} %)")
                break
            rounds.append([pair])
            chosen, cur = pair.model, pair.select_nrmse
            reason = (f"{_names(chosen)} remove {100 * gain2 / excess:.0f} "
                      "% of the error above the floor")
        elif chosen and gain >= ADD_SHARE * excess:  # the share of what is left decides
            reason = (f"the best candidate on top of {_names(real_of(chosen))}"
                      f", {best.name}, removes only {100 * max(gain, 0) / cur**2:.0f} % of what "
                      f"is left on select cycles (needs {100 * _later_share(best, rounds[0]):.0f}"
                      " %)")
            break
        else:
            reason = (f"the best candidate, {best.name}, removes only "
                      f"{100 * max(gain, 0) / excess:.0f} % of the error above the floor on "
                      "select cycles (needs 50 %)")
            break
        # later rounds try every candidate again: what is left need not resemble what any
        # of them explained alone (a friction under a cam bump, what a play rattles against)
    if not chosen and not reason:
        reason = "no candidate"
    sel = Selection(chosen, reason, rounds, floor)
    if len(real_of(chosen)) > 1:
        sel.effects = prune(exps, refined(exps, chosen, floor2_0, workers), floor2_0, say)
        if len(real_of(sel.effects)) < len(real_of(chosen)):
            kept = real_of(sel.effects)
            sel.reason += (f"; refined together, {_names(kept)} explain"
                           f"{'s' if len(kept) == 1 else ''} as much without the others")
    if {e.name for e in real_of(sel.effects)} != floored:  # a third taken, or one pruned
        floor2 = _floor_with(exps, sel.effects, floor2_0, lambda _s: None)
    sel.unexplained = _unexplained(exps, sel.effects, floor2)
    sel.ties = [ties.get(e.name, []) for e in sel.effects]
    sel.ambiguous = list(dict.fromkeys(n for t in sel.ties for n in t))
    sel.uncertainty = uncertainties(exps, sel.effects)
    return sel


def _floor_with(exps: list[Experiment], effects: Effects, floor2_0: float,
                say: Callable[[str], None]) -> float:
    """The floor's mean square with what the effects add to the twin's own step sensitivity
    (step_floor2) on top of floor2_0, that part capped at STEP_FLOOR_MAX: a larger move is the
    finer twin on another steady response, not a step error (said)."""
    if not real_of(effects):
        return floor2_0
    step2 = step_floor2(exps, effects)
    if step2 > STEP_FLOOR_MAX**2:
        say(f"  the twin at twice its steps with {_names(real_of(effects))} moved "
            f"{math.sqrt(step2):.4f} (another steady response): its step sensitivity "
            f"taken as {STEP_FLOOR_MAX}")
        step2 = STEP_FLOOR_MAX**2
    return floor2_0 + step2


def _unexplained(exps: list[Experiment], effects: Effects, floor2: float) -> str:
    """Where what the effects taken leave on the select cycles is LEFT_OVER x the floor's mean
    square or more (floor2: with their own step sensitivity, where any are taken), a sentence
    that says so: there is more in the recording than they explain.
    Not a silent none: at 252.7 rpm a play of 1.58 mrad rattled by an unbalance of 1.73 N m
    left the nominal twin 0.495 NRMSE, 32x the floor, until the pair was fitted in widening
    bands (_impact_pair): each alone explains nothing (the play at its true size 0.481, the
    unbalance 0.503) and the truth is a hole of 0.008 whose walls rise to 0.15-0.4 at a tenth
    off in any parameter, which no search of sizes found."""
    left = pooled(exps, "select", effects, weighted=True)[0]
    if left**2 < LEFT_OVER * floor2:
        return ""
    real = real_of(effects)
    what = (f"{_names(real)} explain{'s' if len(real) == 1 else ''} only part of the recording"
            if real else "nothing tried explains it")
    with_ = ", the twin's own step sensitivity with them in it" if real else ""
    return (f"unexplained: what is left on the select cycles ({left:.4f} NRMSE) is "
            f"{left / math.sqrt(floor2):.0f}x the floor's NRMSE ({math.sqrt(floor2):.4f}"
            f"{with_}); {what}: the machine has something more (effects at once in a narrow "
            "hole of the twin's cost, or one the twin does not hold)")


def refined(exps: list[Experiment], effects: Effects, floor2: float, workers: int = 2
            ) -> Effects:
    """Effects taken one by one (each take refined them jointly), backfitted and refined
    together at the end; where their fit error is already below the selection's stop, as they
    are: what is left is noise (the bench's play and unbalance at 200 rpm: 24 s that moved
    nothing)."""
    if _fit_err(exps, effects) ** 2 < STOP * floor2:
        return tuple(effects)
    return shake(exps, joint_refine(exps, backfit(exps, effects, sweeps=2)), floor2, workers)


def prune(exps: list[Experiment], effects: Effects, floor2: float,
          say: Callable[[str], None] = lambda _s: None) -> Effects:
    """The backward step: an effect is dropped, the last chosen first, where the others leave
    nothing to explain without it, or it no longer removes half of the error above the floor
    that they leave (what it explained was taken over by an effect chosen after it, and its
    size refined to nearly nothing). An effect that passed its admission rule and kept its
    size passes this one."""
    effs = tuple(effects)
    for e in reversed(real_of(effs)):
        if len(real_of(effs)) < 2:
            break
        rest = tuple(x for x in effs if x is not e)
        cur = pooled(exps, "select", effs, weighted=True)[0]
        without = pooled(exps, "select", rest, weighted=True)[0]
        if (without**2 < STOP * floor2  # the rest leave nothing to explain (select's stop)
                or without**2 - cur**2 < ADD_SHARE * (without**2 - floor2)):
            say(f"  {e.name} dropped: without it select nrmse {without:.4f}, with it "
                f"{cur:.4f}")
            effs = rest
    return effs


REBRANCH_SHARE = 0.5  # another steady response with the effects is used where it leaves this
                      # share of the fit cycles' sse at most ...
REBRANCH_OFFSET_DEG = 1.0  # ... each seen from the tachometer correction within this of the
                           # model's own that suits it (the correction estimated on the wrong
                           # response is pulled: 0.38 deg at 396.3 rpm)


def _offset_deg(effects: Effects) -> float:
    return sum(e.parameters["deg"] for e in effects if e.name == "tacho_offset")


def _with_offset(effects: Effects, deg: float) -> Effects:
    return (Effect("tacho_offset", {"deg": float(deg)}),
            *(e for e in effects if e.name != "tacho_offset"))


def _seen_best(ev: Evaluator, effects: Effects, rows: np.ndarray, fit: np.ndarray
               ) -> tuple[float, float]:
    """(sse against the fit cycles, correction deg) of a cycle of the machine with effects,
    seen from the tachometer correction within REBRANCH_OFFSET_DEG of effects' own that suits
    it best (no model run: the tachometer only realigns the cycle)."""
    d0 = _offset_deg(effects)

    def cost(d: float) -> float:
        return float(np.sum((fit - ev.measured(_with_offset(effects, d), rows)) ** 2))

    lo, hi = fx.bounds("tacho_offset")["deg"]
    r = minimize_scalar(cost, bounds=(max(d0 - REBRANCH_OFFSET_DEG, lo),
                                      min(d0 + REBRANCH_OFFSET_DEG, hi)),
                        method="bounded", options={"xatol": 1e-3})
    c0 = cost(d0)
    return (float(r.fun), float(r.x)) if r.fun < c0 else (c0, d0)


REBRANCH_STRETCH = (1.0, 1.1, 0.9)  # the effects' sizes the other responses are looked for at


def stretched(m: Machine, effects: Effects, s: float) -> Effects:
    """The effects with each one's size (its first magnitude: not an integer, not an angle;
    a drift's change from the machine's own value) times s, within its bounds."""
    out = []
    for e in effects:
        spec = fx.SPECS[e.name]
        size = next((q for q in spec.params if not q.integer and not q.angle), None)
        if e.name in fx.NUISANCE or size is None:
            out.append(e)
            continue
        v = e.parameters[size.name]
        v0 = float(getattr(m, size.name)) if e.name in fx.DRIFTS else 0.0
        v = float(np.clip(v0 + s * (v - v0), size.lo, size.hi))
        out.append(Effect(e.name, {**e.parameters, size.name: v}))
    return tuple(out)


def other_branch(exps: list[Experiment], effects: Effects, say: Callable[[str], None],
                 workers: int = 2) -> Effects | None:
    """The effects, with the tachometer correction that suits it, where the machine with them
    has, at an experiment's speed, another steady response than the one its solves reach from
    the nominal branch (a belt on its other flanks), which repeats as the recording does and
    leaves at most REBRANCH_SHARE of the fit cycles' sse: every later solve of a model holding
    them then starts from it (Evaluator.rebranch). None where there is none. A real machine
    sits on one of its responses, and with an effect there can be two where the nominal has
    one (396.3 rpm, an unbalance with a meshing error: from the branch 0.042 NRMSE from the
    plant, from the plant's own state 0.0035; a speed ripple was named for the difference).
    Such a response can exist only beyond a size (there from an unbalance of about 1.9 N m),
    and effects fitted on the other stop short of it (1.82 N m): where none is found at their
    sizes, it is looked for at sizes 10 % larger and smaller (REBRANCH_STRETCH), and the
    effects are returned at the size it was found at."""
    dyn = fx.motion_of(real_of(effects))
    if not dyn:
        return None
    found: list[tuple[Experiment, float, float, Branch, float, Effects, Effects]] = []
    for e in exps:
        ev = e.ev
        cost, _ = _seen_best(ev, effects, ev.rows(effects), e.fit)
        for s in REBRANCH_STRETCH:
            model = stretched(ev.m, effects, s)
            sized = fx.motion_of(real_of(model))
            m2, p, nodes = fx.apply(ev.m, e.rpm, ev.own + sized)
            best = None
            here = ev.rows(model)[:, C["ddgamma5"]]  # the response the solves continue to
            for b in flank_branches(m2, e.rpm, ev.rows_state(model), p, nodes, spp=ev.steps,
                                    workers=workers):
                if (b.change > max(3 * e.spread, NO_REPEAT_SPREAD)
                        or cycle_change(b.mean_accel, here) <= SAME_BRANCH):
                    continue
                c, d = _seen_best(ev, model, b.steady.cycle, e.fit)
                if c <= REBRANCH_SHARE * cost and (best is None or c < best[0]):
                    best = (c, b, d)
            if best is not None:
                found.append((e, cost, *best, model, sized))
                break
    if not found:
        return None
    found.sort(key=lambda f: f[2] / f[1])  # the experiment it helps most sets size and offset
    for e, cost, c, b, d, _, sized in found:
        e.ev.rebranch(sized, b.x0, b.origin)
        n = e.fit.size
        e.notes.append(f"with {_names(sized)} the twin has another steady response at "
                       f"{e.rpm:.1f} rpm, closer to the recording than the one continued from "
                       f"the nominal branch: '{b.origin}', used")
        say(f"  {e.rpm:.1f} rpm with {_names(sized)}: '{b.origin}' is another steady response, "
            f"closer to the recording (fit rms {math.sqrt(c / n):.3g} against "
            f"{math.sqrt(cost / n):.3g}, tachometer correction {d:.2f} deg): solved from there "
            "on")
    _, _, _, _, d, model, _ = found[0]
    return _with_offset(model, d) if abs(d - _offset_deg(model)) > 1e-3 else model


def step_floor2(exps: list[Experiment], effects: Effects) -> float:
    """Mean square (relative to the select cycles', as pooled) that the effects add to how far
    the twin's answer moves at twice its integration steps, over the nominal twin's own; both
    on the orbit itself (Evaluator.step_move), so that the move is the step's, not where two
    shootings happened to stop."""
    num = den = 0.0
    for e in exps:
        w = 1.0 / e.scale**2
        num += w * (e.ev.step_move(effects) - e.ev.step_move(())) * e.select.shape[0]
        den += w * float(np.sum(e.select**2))
    return max(num / den, 0.0)


def _later_share(c: Candidate, first: list[Candidate]) -> float:
    """What share of the error left an effect added to others must remove: more where it
    did nothing alone (a candidate that fits what the model gets wrong anywhere is one)."""
    top = [x.name for x in first if x.name not in fx.NUISANCE][:PROMISING]
    return LATER_SHARE if c.name in top or c.name in fx.NUISANCE else DARK_SHARE


TIE_SHARE = 0.1  # a candidate this close (in mean square) to the one taken is as good


def _ties(fits: list[Candidate], taken: Candidate, floor2: float) -> list[str]:
    """The round's other candidates that explain the select cycles as well as the one taken,
    within a tenth of what it leaves above the floor, or of the floor where it is below it:
    the recording cannot tell them apart, and the report says so by name."""
    lead = taken.select_nrmse**2
    margin = TIE_SHARE * max(lead - floor2, floor2)
    return [c.name for c in fits if c.name != taken.name and c.name not in fx.NUISANCE
            and c.error is None and c.select_nrmse**2 - lead < margin]


OFFSET_TOP = 3          # first-round candidates refitted with the tachometer's offset
OFFSET_MOVE_DEG = 0.05  # an offset that moves less on top of a candidate leaves it as fitted
OFFSET_GAIN = 0.2       # ... and one that removes less of its fit error (a compromise) too


def _offset_refits(exps: list[Experiment], fits: list[Candidate], say: Callable[[str], None],
                   workers: int, floor2: float) -> list[Candidate]:
    """The leading candidates refitted with the offset: the offset found before any fit is
    pulled by what the nominal twin lacks (0.5 deg by a cam profile error), and an effect
    fitted half a degree off can lose to a wrong one. Where the offset moves on top of a
    candidate and removes a fifth of what it leaves, the two are backfitted (the offset costs
    no model run) and kept if better. Where the best already leaves nothing to explain (the
    selection's stop), no other can overtake it and only the best is refitted (at 124.7 rpm
    the refit of a ripple far behind a load at the floor took 37 s, alone on one thread)."""
    def one(c: Candidate) -> Candidate:
        off = fit_candidate(exps, "tacho_offset", c.model)
        if (off.error is not None or abs(off.parameters["deg"]) < OFFSET_MOVE_DEG
                or off.fit_nrmse**2 > (1 - OFFSET_GAIN) * c.fit_nrmse**2):
            return c
        t0 = time.perf_counter()
        model = backfit(exps, (off.effect, c.effect), sweeps=2)
        err = pooled(exps, "select", model, weighted=True)[0]
        if err >= c.select_nrmse:
            return c
        say(f"  {c.name:20s} with the offset refitted ({_fmt(model[0].parameters)}): select "
            f"nrmse {err:.4f}  ({time.perf_counter() - t0:.2f} s) {_fmt(model[1].parameters)}")
        return Candidate(c.name, model[1].parameters, model[:1], select_nrmse=err,
                         fit_nrmse=_fit_err(exps, model),
                         seconds=c.seconds + off.seconds + time.perf_counter() - t0,
                         evals=c.evals + off.evals)  # the backfit's own runs are not counted

    alone = next((c.select_nrmse for c in fits if c.name == "tacho_offset"), math.inf)
    # a candidate that explains less than the offset alone leaves the offset's work to it
    lead = [c for c in fits if c.name not in fx.NUISANCE and c.error is None
            and c.select_nrmse < alone][:OFFSET_TOP]
    if lead and lead[0] is fits[0] and fits[0].select_nrmse**2 < STOP * floor2:
        lead = lead[:1]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        redone = dict(zip((c.name for c in lead), pool.map(one, lead), strict=True))
    return sorted((redone.get(c.name, c) for c in fits), key=lambda c: c.select_nrmse)


def _offset_undone(exps: list[Experiment], fits: list[Candidate], names: list[str],
                   say: Callable[[str], None], workers: int, floor2: float) -> list[Candidate]:
    """Where the tachometer offset found before any fit was applied and no candidate explains
    the recording on it, every candidate is fitted again with it undone, and the better fit of
    each is kept: an effect can shift the whole cycle as a late pulse does (a ripple on a belt
    mode swings the camshaft: at 415.5 rpm an order-2 ripple looked like a tachometer 4.8 deg
    late, and fitted there left 0.33 of 0.41; with the offset undone, 0.005)."""
    degs = {round(math.degrees(e.ev.offset), 9) for e in exps}
    if len(degs) != 1 or degs == {0.0} or fits[0].select_nrmse**2 < STOP * floor2:
        return fits
    deg = degs.pop()
    undo = (Effect("tacho_offset", {"deg": -deg}),)
    say(f"  no candidate explains the recording with the tachometer {deg:.2f} deg off: each "
        "fitted again with that undone")
    by = {c.name: c for c in fits}
    for c in _fit_all(exps, [n for n in names if n not in fx.NUISANCE], undo, say, workers,
                      floor2):
        old = by[c.name]
        if c.error is None and (old.error is not None or c.fit_nrmse < old.fit_nrmse):
            by[c.name] = c
    return sorted(by.values(), key=lambda c: c.select_nrmse)


def _correction(effects: Effects) -> Effect | None:
    """The tachometer correction among effects, where it moves OFFSET_MOVE_DEG or more."""
    off = next((e for e in effects if e.name == "tacho_offset"), None)
    return off if off is not None and abs(off.parameters["deg"]) >= OFFSET_MOVE_DEG else None


def _offset_freed(exps: list[Experiment], fits: list[Candidate], names: list[str],
                  chosen: Effects, say: Callable[[str], None], workers: int, floor2: float
                  ) -> list[Candidate]:
    """Where the effects taken carry a tachometer correction fitted with them (of
    OFFSET_MOVE_DEG or more), every later candidate fitted again on them without it, then the
    correction and every continuous parameter refined jointly, the better fit of each kept.
    An effect that shifts the whole cycle (a friction, a load) looks like a late pulse, and the
    correction fitted with the first effect alone takes its share: at 369.3 rpm a cam bump
    took 0.077 deg, under which a friction increase of Mf2 3.53 was fitted 1.39, left 0.0147
    and lost to a process load (0.0120); without it, the true friction leaves 0.005. Kept, as
    in _joint_refits, where the fit cycles agree."""
    off = _correction(chosen)
    if off is None:
        return fits
    bare = real_of(chosen)
    say(f"  the correction taken with {_names(bare)} ({off.parameters['deg']:.3f} deg) "
        "freed: each candidate fitted again without it")
    again = _fit_all(exps, [n for n in names if n not in fx.NUISANCE], bare, say, workers,
                     floor2)

    def one(c: Candidate) -> Candidate | None:
        if c.error is not None:
            return None
        t0, e0 = time.perf_counter(), runs_here()
        deg = fit_candidate(exps, "tacho_offset", c.model)
        start = c.model if deg.error is not None else _with_offset(c.model, deg.parameters["deg"])
        return _refit_of(exps, c, joint_refine(exps, start, check=False, polished=False),
                         t0, e0)

    by = {c.name: c for c in fits}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for j in pool.map(one, again):
            if j is None:
                continue
            old = by.get(j.name)
            if old is None or old.error is not None or j.fit_nrmse < old.fit_nrmse:
                say(f"  {_names(real_of(j.model))} with the correction freed: select nrmse "
                    f"{j.select_nrmse:.4f}  {' '.join(_fmt(e.parameters) for e in j.model)}")
                by[j.name] = j
    return sorted(by.values(), key=lambda c: c.select_nrmse)


def _pairable(fits: list[Candidate]) -> list[Candidate]:
    """The candidates a pair scan may take as second effects: real ones that were fitted."""
    return [c for c in fits if c.name not in fx.NUISANCE and c.error is None]


def _best_pair(exps, fits: list[Candidate], say, workers, floor2: float) -> Candidate | None:
    """The best second effect on top of the best first one (every other candidate: effects
    that interact strongly need not help alone) and of the runner-up (the promising ones).
    The first effect fitted alone takes more than its share, so its size is scanned with the
    second refitted on each; the best two pairs are refined jointly, the better backfitted.
    The positional seconds to the best and the runner-up's round are fitted only where the
    others' pairs leave more than the floor (_scan_pairs' `more`): the fewer parameters
    that explain a recording to its floor are the explanation (S06, a play with an unbalance at
    200 rpm, whose pair reaches 0.0064 against a floor of 0.017: close_loop's work went from
    295 to 170 CPU seconds, the same answer). The dear full fits of the seconds to the best
    wait for the cheap pairs' scan."""
    first = fits[0]
    rounds = [_Round(exps, [c.name for c in fits if c.name != first.name
                            and c.name not in fx.NUISANCE], first.model, workers, floor2,
                     defer=fx.POSITIONAL)]

    def runners_best() -> list[Candidate]:
        """The runner-up's best second in full (its round completed at once), once built."""
        return sorted(rounds[1].complete(), key=lambda c: c.select_nrmse)[:1] if rounds[1:] \
            else []

    def more() -> list[Candidate]:
        """The positional seconds to the best, and the runner-up's round (built once)."""
        new = rounds[0].more()
        if len(rounds) == 1 and len(fits) > 1:
            runner = fits[1]
            rounds.append(_Round(exps, [c.name for c in fits[:5] if c.name != runner.name
                                        and c.name not in fx.NUISANCE], runner.model,
                                 workers, floor2))
        return _pairable(new + runners_best())

    def full() -> list[Candidate]:
        more()
        return _pairable(rounds[0].complete() + runners_best())

    pair = _scan_pairs(exps, _pairable(rounds[0].cheap_in_full()), say, workers, floor2,
                       full=full, more=more)
    for rnd in rounds:
        rnd.complete(pair.select_nrmse if pair is not None else math.inf)
        rnd.said(say)
    return pair


# a play and what rattles it, fitted in widening bands (continuation in bandwidth): each impact
# rings the rocker's modes, so in full the cost has holes a few percent wide, which neither
# effect fitted alone nor a scan of one under the other's refit finds (252.7 rpm, a play of
# 1.58 mrad with a 1.73 N m unbalance: 0.008 NRMSE at the truth, 0.14 with 7 % less torque, the
# lone fits 0.96 mrad and 0.52 N m), while below the ringing it is a smooth bowl. The partner
# is a torque with a phase (its "torque" and "phase" parameters)
IMPACT_PAIRS = (("cam_backlash", "rocker_unbalance"),)
BANDS_HZ = (40.0, 80.0, 160.0, None)  # each stage's band: about the harmonics below it (None:
#                                       all)
IMPACT_SHARES = (0.12, 0.22, 0.4, 0.67)  # the play's starts, shares of its upper bound
IMPACT_PHASES = 4  # the partner's phase starts around the turn
IMPACT_TOP = 3     # the best starts in the lowest band carried up the bands


def _impact_pairs_of(fits: list[Candidate], only: str | None = None
                     ) -> list[tuple[Candidate, Candidate]]:
    """The impact pairs (IMPACT_PAIRS) whose effects were both fitted alone in fits, as their
    lone fits (only: the pairs holding this effect)."""
    lone = {c.name: c for c in fits if c.error is None}
    return [(lone[a], lone[b]) for a, b in IMPACT_PAIRS
            if a in lone and b in lone and only in (None, a, b)]


def _impact_ready(fits: list[Candidate]) -> bool:
    """Whether both effects of an impact pair were fitted alone in this round."""
    return bool(_impact_pairs_of(fits))


def _better_pair(a: Candidate | None, b: Candidate | None) -> Candidate | None:
    """The pair with the lower select error (either may be missing)."""
    if a is None or b is None:
        return a or b
    return b if b.select_nrmse < a.select_nrmse else a


def _banded(exps: list[Experiment], effects: Effects, hz: float | None,
            wide: bool = False) -> tuple[Effects, float]:
    """effects refined jointly on the fit cycles low-passed to hz (each experiment's harmonics
    up to about it; None: the full band), and their cost there (sum of squares, scaled as
    joint_refine's). wide: angles searched half a turn either way."""
    x0, lo, hi = _pack(effects)
    if wide:
        k = 0
        for e in effects:
            for name in _free(e):
                spec = _spec(e.name, name)
                if spec.angle:
                    half = 0.5 * (spec.hi - spec.lo)
                    lo[k], hi[k] = x0[k] - half, x0[k] + half
                k += 1

    def keep(e: Experiment) -> int | None:
        return None if hz is None else max(3, round(hz * 60.0 / e.rpm))

    target = np.concatenate([lowpass(e.fit_mean, keep(e)) / e.scale for e in exps])

    def resid(x):
        mdl = _unpack(effects, x)
        pred = np.concatenate([lowpass(e.ev.predict(mdl), keep(e)) / e.scale for e in exps])
        return (pred - target) / math.sqrt(target.size)

    x = normalized_lsq(resid, x0, lo, hi, max_nfev=10 * len(x0))
    return _unpack(effects, x), float(np.sum(resid(x) ** 2))


def _wrapped(effects: Effects) -> Effects:
    """effects with their phases (angles in rad) brought back into their declared turn; angles
    in degrees are left as they are (a window's edges hold its span: 350-370 deg is no
    20-degree window round 0)."""
    out = []
    for e in effects:
        p = dict(e.parameters)
        for k in _free(e):
            spec = _spec(e.name, k)
            if spec.angle and spec.unit == "rad":
                p[k] = spec.lo + (p[k] - spec.lo) % (spec.hi - spec.lo)
        out.append(Effect(e.name, p))
    return tuple(out)


def _impact_pair(exps: list[Experiment], fits: list[Candidate], say, workers: int,
                 only: str | None = None, free_offset: bool = True) -> Candidate | None:
    """An impact pair (IMPACT_PAIRS) fitted by continuation in bandwidth: from a grid of starts
    (the play's size across its range, the partner's phase around the turn, its torque as
    fitted alone, within 0.5-2.5 N m) in the lowest band, the best IMPACT_TOP carried up band
    by band to the full one; the best there, or None where the pair's effects were not both
    fitted alone (only: a pair holding this effect). free_offset: the tachometer's correction
    fitted with them, from the lone play's."""
    best: Candidate | None = None
    for play, partner in _impact_pairs_of(fits, only):
        t0, e0 = time.perf_counter(), sum(e.ev.evals for e in exps)
        (size,) = _free(play.effect)
        top = fx.bounds(play.name)[size][1]
        p0 = dict(partner.parameters)
        p0["torque"] = float(np.clip(p0["torque"], 0.5, 2.5))
        # the tachometer's correction free too: the bands below the ringing see it as the
        # play's timing (a 0.8 deg one left every start of that draw at the lone sizes)
        off = (Effect("tacho_offset", {"deg": _offset_deg(play.base)}),) if free_offset else ()
        starts = [(*off, Effect(play.name, {size: f * top}),
                   Effect(partner.name, {**p0, "phase": 2.0 * math.pi * j / IMPACT_PHASES}))
                  for f in IMPACT_SHARES for j in range(IMPACT_PHASES)]
        with ThreadPoolExecutor(max_workers=workers) as pool:
            low = list(pool.map(lambda m: _banded(exps, m, BANDS_HZ[0], wide=True), starts))
        low.sort(key=lambda r: r[1])

        def climb(mdl: Effects) -> Effects:
            for hz in BANDS_HZ[1:]:
                mdl = _banded(exps, mdl, hz)[0]
            return mdl

        with ThreadPoolExecutor(max_workers=workers) as pool:
            ends = list(pool.map(climb, [m for m, _ in low[:IMPACT_TOP]]))
        model = _wrapped(min(ends, key=lambda m: _fit_err(exps, m)))
        if off and abs(model[0].parameters["deg"]) < OFFSET_MOVE_DEG:  # no correction to speak of
            model = model[1:]
        err = pooled(exps, "select", model, weighted=True)[0]
        seconds, runs = time.perf_counter() - t0, sum(e.ev.evals for e in exps) - e0
        say(f"  {_names(model)} fitted in widening bands ({len(starts)} starts, "
            f"{seconds:.1f} s, {runs} model runs): "
            f"select nrmse {err:.4f}  {' '.join(_fmt(e.parameters) for e in model)}")
        cand = Candidate(model[-1].name, model[-1].parameters, model[:-1], select_nrmse=err,
                         fit_nrmse=_fit_err(exps, model), seconds=seconds, evals=runs)
        best = _better_pair(best, cand)
    return best


UNFITTED_WHY = "a pair with a cheaper second reached the floor"
UNFITTED = f"not fitted: {UNFITTED_WHY}"  # a deferred candidate's error in the report


def _scan_pairs(exps, pairs: list[Candidate], say, workers, floor2: float,
                full: Callable[[], list[Candidate]] | None = None,
                more: Callable[[], list[Candidate]] | None = None) -> Candidate | None:
    """Pairs (second effects fitted on top of a first) with the first's size scanned under
    each, the best two refined jointly, the better backfitted. The best-ranked cheap pairs
    (one per worker) are settled first: where that reaches the floor, what is left is noise,
    and the others are not scanned, nor are more() pairs fitted; else more()'s cheap pairs
    join the scan, and its dear ones come with full(), which holds them too. Where pairs holds
    a race's first passes (the cheap ones in full), full() gives the full fits, asked for only
    where the dear pairs are scanned."""
    # ranked at the first effect's lone size, a pair says little: every pair whose second
    # effect is cheap to refit is scanned, the dearer ones only when they already rank well
    # and the cheap ones leave more than the floor (a race's first pass, with stages skipped,
    # counts fewer runs than the fit)
    def cheap_of(cands: list[Candidate]) -> list[Candidate]:
        return sorted((c for c in cands if c.evals < CHEAP_RUNS and not c.skipped),
                      key=lambda c: c.select_nrmse)

    pairs = sorted(pairs, key=lambda c: c.select_nrmse)
    cheap = cheap_of(pairs)

    def dear() -> list[Candidate]:
        ranked = sorted(full(), key=lambda c: c.select_nrmse) if full else pairs
        return [c for c in ranked[:4] if c.evals >= CHEAP_RUNS]

    if not cheap and more is not None:
        cheap, more = cheap_of(more()), None
    if not cheap and not dear():
        return None

    def above_floor(mdl: Effects) -> bool:
        return _fit_err(exps, mdl) ** 2 >= STOP * floor2

    def scan(c: Candidate, dense: bool) -> Effects:
        """c's pair scanned (_profile_scan), said as it ends: a scan can take minutes where
        the twin with the pair does not repeat (a play at low speed)."""
        t0 = time.perf_counter()
        mdl = _profile_scan(exps, c.model, dense, workers)
        say(f"  pair {_names(real_of(c.model))} scanned: fit nrmse {_fit_err(exps, mdl):.4f}"
            f" ({time.perf_counter() - t0:.1f} s)")
        return mdl

    model: Effects | None = None
    with ThreadPoolExecutor(max_workers=workers) as pool:
        models = list(pool.map(lambda c: scan(c, True), cheap[:workers]))
        if models:
            model = _settle(exps, models, floor2, workers)
        if model is None or above_floor(model):
            later = cheap_of(cheap[workers:] + (more() if more is not None else []))
            models += list(pool.map(lambda c: scan(c, True), later))
            if all(above_floor(mdl) for mdl in models) and (far := dear()):
                models += list(pool.map(lambda c: scan(c, False), far))
            rest = _settle(exps, models, floor2, workers)
            if model is None or _fit_err(exps, rest) < _fit_err(exps, model):
                model = rest
    err = pooled(exps, "select", model, weighted=True)[0]
    say(f"  {_names(model)} scanned, refined, backfitted: select nrmse "
        f"{err:.4f}  {' '.join(_fmt(e.parameters) for e in model)}")
    last = model[-1]
    return Candidate(last.name, last.parameters, model[:-1], select_nrmse=err,
                     fit_nrmse=_fit_err(exps, model))


def _settle(exps, models: list[Effects], floor2: float, workers: int) -> Effects:
    """The best two scanned pairs refined jointly, the better backfitted and shaken."""
    models = sorted(models, key=lambda mdl: _fit_err(exps, mdl))
    refined = [joint_refine(exps, mdl, check=False) for mdl in models[:2]]
    refined = [r if _fit_err(exps, r) <= _fit_err(exps, mdl) else mdl
               for r, mdl in zip(refined, models, strict=False)]
    model = backfit(exps, min(refined, key=lambda mdl: _fit_err(exps, mdl)), sweeps=2)
    return shake(exps, model, floor2, workers)


# a second effect refitted in fewer model runs is scanned densely: the one-parameter drifts
# (22-52 runs of their own), not the unbalance (73-169) or the shaped effects (100-700); the
# split the count had when it also held the fits beside it (S06 with the unbalance dense: 330 s
# for 143)
CHEAP_RUNS = 60
DENSE = tuple(np.geomspace(0.4, 2.5, 25))   # 8 % steps: alone, the first took more or less
COARSE = (0.6, 0.75, 0.9, 1.1)


def _profile_scan(exps: list[Experiment], model: Effects, cheap: bool = False,
                  workers: int = 1) -> Effects:
    """The first effect's size scaled down and up, the second refitted on each: where its fit
    is cheap, every factor of a dense grid is screened (an impact effect's cost has narrow
    holes) by the second's cheap global stage (fitters.SCREENS) or else a few Gauss-Newton
    steps, and the best four get its whole fit; else a coarse grid, refined locally. A
    nuisance in the model (the offset refitted with the first) stays underneath as it is.
    The sizes are fitted side by side on `workers` threads: each fit's solves start from the
    branch's state or from its own model's, never from another size's, so the answer is the
    one-thread scan's."""
    nuis = tuple(e for e in model if e.name in fx.NUISANCE)
    real = real_of(model)
    if len(real) != 2:
        return model
    first, second = real
    best: tuple[float, Effects] = (_fit_err(exps, model), model)

    def refit(scaled: Effect) -> tuple[float, Effects]:
        under = (*nuis, scaled)
        cand: Effects
        if cheap and second.name in SCREENS:
            cand = (*under, _screened(exps, second.name, under))
        else:
            cand = (*under, *joint_refine(exps, (second,), under, max_nfev=6 if cheap else 12,
                                          check=False, polished=False))
        return _fit_err(exps, cand), cand

    with ThreadPoolExecutor(max_workers=workers) as pool:
        scored = list(pool.map(refit, _resized(first, DENSE if cheap else COARSE)))
        scored.sort(key=lambda x: x[0])
        if cheap:
            refits = list(pool.map(lambda sc: fit_candidate(exps, second.name, sc[1][:-1],
                                                            coarse=True), scored[:4]))
            scored += [(c.fit_nrmse, c.model) for c in refits if c.error is None]
    for err, cand in scored:
        if err < best[0]:
            best = (err, cand)
    return best[1]


def _resized(e: Effect, factors: tuple[float, ...]) -> list[Effect]:
    """e with its size (first continuous parameter) times each factor, within its bound; the
    factor 1 (e itself) left out."""
    size = _free(e)[0]
    top = fx.bounds(e.name)[size][1]
    return [Effect(e.name, {**e.parameters, size: e.parameters[size] * f}) for f in factors
            if abs(f - 1.0) >= 0.02 and e.parameters[size] * f <= top]


def _rescan_alone(exps: list[Experiment], model: Effects) -> Effects:
    """A lone effect's size over the dense grid, the best refined locally: the fair baseline
    for a second effect whose pair scan also moves the first (the cost of an impact effect
    has narrow holes, and a fit can stop beside one)."""
    nuis = tuple(e for e in model if e.name in fx.NUISANCE)
    if len(real_of(model)) != 1:  # a nuisance taken alone has no size to rescan
        return model
    (first,) = real_of(model)
    best = (_fit_err(exps, model), model)
    for scaled in _resized(first, DENSE):
        cand = (*nuis, scaled)
        err = _fit_err(exps, cand)
        if err < best[0]:
            best = (err, cand)
    if best[1] is model:
        return model
    refined = (*nuis, *joint_refine(exps, real_of(best[1]), nuis, check=False))
    return min((best[1], refined), key=lambda m: _fit_err(exps, m))


def _names(effects: Effects) -> str:
    return " + ".join(e.name for e in effects)


def real_of(effects: Effects) -> Effects:
    """The effects that are the machine's (not a nuisance of the measurement)."""
    return tuple(e for e in effects if e.name not in fx.NUISANCE)


def _screened(exps: list[Experiment], name: str, base: Effects) -> Effect:
    """The effect sized by its fitter's cheap global stage on top of base."""
    return Effect(name, SCREENS[name](*_fit_view(exps, base)))


def backfit(exps: list[Experiment], effects: Effects, sweeps: int = 4) -> Effects:
    """Refit each effect on top of the others, in turn, while the fit error falls: effects
    that interact (a backlash and what it rattles against) are found together, not one at a
    time (a first effect fitted alone absorbs part of the second)."""
    model = tuple(effects)
    cur = _fit_err(exps, model)
    best = (cur, model)
    for _ in range(sweeps):
        prev = cur
        for i in range(len(model)):
            c = fit_candidate(exps, model[i].name, model[:i] + model[i + 1:])
            if c.error is None:  # plain backfitting: each refit is taken, the best kept
                model, cur = (*model[:i], c.effect, *model[i + 1:]), c.fit_nrmse
                if cur < best[0]:
                    best = (cur, model)
        if abs(cur - prev) < 2e-3 * prev:  # converged
            break
    return best[1]


def _free(e: Effect) -> list[str]:
    """The continuous parameters of an effect (integers stay as found)."""
    return [p.name for p in fx.SPECS[e.name].params if not p.integer]


def _target(exps):
    return np.concatenate([e.fit_mean / e.scale for e in exps])


def _model(exps, effects: Effects) -> np.ndarray:
    return np.concatenate([e.ev.predict(effects) / e.scale for e in exps])


def _pack(effects: Effects) -> tuple[list[float], list[float], list[float]]:
    x, lo, hi = [], [], []
    for e in effects:
        b = fx.bounds(e.name)
        for k in _free(e):
            v = e.parameters[k]
            a, c = b[k]
            if _spec(e.name, k).angle:
                a, c = v - (c - a) / 12, v + (c - a) / 12
            x.append(float(np.clip(v, a, c)))
            lo.append(a)
            hi.append(c)
    return x, lo, hi


def _spec(name: str, key: str) -> fx.Param:
    """The declared parameter `key` of effect `name`."""
    return fx.SPECS[name].param(key)


def _unpack(effects: Effects, x) -> Effects:
    out, i = [], 0
    for e in effects:
        p = dict(e.parameters)
        for k in _free(e):
            p[k] = float(x[i])
            i += 1
        out.append(Effect(e.name, p))
    return tuple(out)


def joint_refine(exps: list[Experiment], effects: Effects, base: Effects = (),
                 max_nfev: int | None = None, check: bool = True,
                 polished: bool = True) -> Effects:
    """Every continuous parameter of every effect at once, on the fit cycles, with `base`
    underneath unchanged: least squares, then a simplex polish (fitters.polish). check: keep
    the result only if the select cycles agree."""
    x0, lo, hi = _pack(effects)
    target = _target(exps)

    def resid(x):
        return (_model(exps, base + _unpack(effects, x)) - target) / math.sqrt(target.size)

    x = normalized_lsq(resid, x0, lo, hi, max_nfev=max_nfev or 8 * len(x0))
    if polished:
        x = polish(resid, x, lo, hi, max_nfev=30 * len(x0))
    refined = _unpack(effects, x)
    if not check:
        return refined
    before = pooled(exps, "select", base + effects, weighted=True)[0]
    after = pooled(exps, "select", base + refined, weighted=True)[0]
    return refined if after <= before * 1.01 else effects


SHAKE_POINTS = 16      # per free parameter, in the box around a settled model
SHAKE_BOX = 0.1        # sizes +-10 %, phases +-0.1 rad
SHAKE_DEG = 6.0        # angles in degrees
SHAKE_ROUNDS = 2


def shake(exps: list[Experiment], effects: Effects, floor2: float,
          workers: int = 2) -> Effects:
    """Effects that interact through impacts (a play and what rattles it) have a cost with
    narrow holes, and a settled fit can stop beside one, above the floor (S06: 0.034, the truth
    beside it 0.006). Where the fit error is above the floor: a seeded cloud of points in a
    small box around it, one model run each, and the best refined jointly; taken if better."""
    model = tuple(effects)
    real = real_of(model)
    nuis = tuple(e for e in model if e.name in fx.NUISANCE)
    if len(real) < 2:
        return model
    cur = _fit_err(exps, model)
    rng = np.random.default_rng(0)
    for _ in range(SHAKE_ROUNDS):
        if cur**2 < STOP * floor2:
            break
        x0, lo, hi = (np.asarray(v) for v in _pack(real))
        box = np.array([_box(e.name, k, e.parameters[k]) for e in real for k in _free(e)])
        pts = np.clip(x0 + rng.uniform(-1.0, 1.0, (SHAKE_POINTS * x0.size, x0.size)) * box,
                      lo, hi)

        def cost(x, real=real):
            return _fit_err(exps, (*nuis, *_unpack(real, x)))

        with ThreadPoolExecutor(max_workers=workers) as pool:
            costs = list(pool.map(cost, pts))
        start = _unpack(real, pts[int(np.argmin(costs))])
        tried = (*nuis, *joint_refine(exps, start, nuis, check=False))
        err = _fit_err(exps, tried)
        if err >= cur:
            break
        model, real, cur = tried, real_of(tried), err
    return model


def _box(name: str, key: str, value: float) -> float:
    """The half-width of shake's box for one parameter."""
    spec = _spec(name, key)
    if spec.angle:
        return SHAKE_BOX if spec.unit == "rad" else SHAKE_DEG
    return SHAKE_BOX * max(abs(value), 1e-3 * (spec.hi - spec.lo))


def _step(v: float, lo: float, hi: float) -> float:
    """A parameter's finite-difference step: 2 % of it, at least 0.2 % of its range."""
    return max(abs(v) * 0.02, (hi - lo) * 2e-3)


def _models(exps: list[Experiment], models: list[Effects]) -> list[np.ndarray]:
    """_model of each, solved on two threads: each solve starts from the branch's state (or
    the response its kinds were moved to), whatever was solved before, so the answers are
    one thread's."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda mdl: _model(exps, mdl), models))


def sensitivity(exps: list[Experiment], effects: Effects) -> np.ndarray:
    """d(model)/d(parameter) of the effects' free parameters (_pack's order), by central
    differences: columns on the experiments' stacked, scaled grid (_model)."""
    x0, lo, hi = _pack(effects)
    models, hs = [], []
    for i, v in enumerate(x0):
        h = _step(v, lo[i], hi[i])
        xp, xm = list(x0), list(x0)
        xp[i], xm[i] = v + h, v - h
        models += [_unpack(effects, xp), _unpack(effects, xm)]
        hs.append(h)
    preds = _models(exps, models)
    return np.column_stack([(preds[2 * i] - preds[2 * i + 1]) / (2 * h)
                            for i, h in enumerate(hs)])


JITTER_STEPS = (-3, -2, -1, 0, 1, 2, 3)  # x _step: where a size or phase response is sampled


def jitter(exps: list[Experiment], effects: Effects) -> np.ndarray:
    """Per free parameter (_pack's order), how far the solves' own jitter moves it: for a size
    or a phase (a response smooth in it: a drift of the machine, a torque, a height, an
    amplitude), the model over JITTER_STEPS about the optimum, fitted sample by sample by a
    quadratic in it; the rms of what is left, projected on the response's slope there. Each
    solve stops once its cycles repeat (~0.1 %), a little off the true orbit, differently for
    each parameter value: where an effect shows little (a friction at 0.03 NRMSE) or a play's
    impacts make the cost rough (S06's unbalance phase with a cam backlash: 0.0009 rad from
    the noise, 0.37 deg off the key, a jitter of 0.0073), that is the valley's roughness,
    which no noise shows (at 334.5 rpm the noise gave Mf2 0.006 N m, the jitter about 0.015,
    the fit 0.01 off). 0 for a place or a width on the cam (deg: a load's edges have their
    spans), whose response moves with the rocker's ringing, not by a quadratic."""
    x0, lo, hi = _pack(effects)
    out = np.zeros(len(x0))
    smooth = [not _spec(e.name, k).on_cam for e in effects for k in _free(e)]
    for i in np.flatnonzero(smooth):
        h = _step(x0[i], lo[i], hi[i])
        xs = np.clip(x0[i] + h * np.array(JITTER_STEPS), lo[i], hi[i])
        preds = np.array(_models(exps, [_unpack(effects, [*x0[:i], float(v), *x0[i + 1:]])
                                        for v in xs]))
        u = (xs - x0[i]) / h
        coef = np.polynomial.polynomial.polyfit(u, preds, 2)
        left = preds - np.polynomial.polynomial.polyval(u, coef).T
        slope = coef[1]  # d(response)/du at the optimum
        ss = float(slope @ slope)
        if ss > 0.0:
            out[i] = h * math.sqrt(float(np.mean((left @ slope / ss) ** 2)))
    return out


# an sse rise a parameter of fitters.SPANS (a load's edge) must cause to count as resolved:
# below it is the shooting's own jitter (at 382 rpm +-7 % between points 2.5 deg apart along
# a closing edge in the dwell)
EDGE_RISE = 0.1


def uncertainties(exps: list[Experiment], effects: Effects) -> list[dict[str, float]]:
    """One standard uncertainty per parameter: the Gauss-Newton covariance s^2 (J^T J)^-1 at
    the optimum, s^2 the fit residual's mean square, inflated by the residual's correlation
    length (neighbouring grid points are not independent); in quadrature with how far the
    parameters move where the truth is the twin at twice its integration steps (pinv(J) of
    that answer's change, both on the orbit: Evaluator.step_change, not where two shootings
    stopped), a floor under the model's own form error that no noise shows, and with the
    solves' own jitter (jitter(): a size or a phase whose cost is rough)."""
    out: list[dict[str, float]] = []
    if not effects:
        return out
    x0 = _pack(effects)[0]
    base = _model(exps, effects)
    res = _target(exps) - base
    J = sensitivity(exps, effects)
    s2 = float(np.mean(res**2))
    L = correlation_length(res)
    moved_by_step = np.concatenate([e.ev.step_change(effects) / e.scale for e in exps])
    try:
        cov = s2 * L * np.linalg.pinv(J.T @ J)
        moved = np.linalg.pinv(J) @ moved_by_step
        u = np.sqrt(np.clip(np.diag(cov), 0, None) + moved**2 + jitter(exps, effects)**2)
    except np.linalg.LinAlgError:
        u = np.full(len(x0), math.nan)
    i = 0
    for e in effects:
        d: dict[str, float] = {}
        for p in fx.SPECS[e.name].params:
            if p.integer:
                d[p.name] = 0.0
            else:
                d[p.name] = float(u[i])
                i += 1
        span = SPANS.get(e.name)
        if span is not None:
            ev, target = _fit_view(exps, tuple(x for x in effects if x is not e))
            spans = span(ev, target, e.parameters, max(L / res.size, EDGE_RISE))
            d.update({k: max(v, d[k]) for k, v in spans.items()})
        out.append(d)
    return out


def _fmt(p: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in p.items())


def transfer(exps: list[Experiment], effects: Effects) -> list[dict]:
    """Each speed predicted by the effects fitted at the other speeds only: an effect that is
    physics holds at a speed it was not fitted at, a curve fit does not. One entry per
    experiment (none with fewer than two, or no effects): its evaluated cycles' NRMSE with the
    nominal twin, with the effects as found, and with them refitted without this experiment."""
    if len(exps) < 2 or not effects:
        return []
    out = []
    for i, e in enumerate(exps):
        others = exps[:i] + exps[i + 1:]
        refit = joint_refine(others, effects, check=False, polished=False)
        out.append({"source": e.source, "speed_rpm": round(e.rpm, 3),
                    "fitted_at_rpm": [round(o.rpm, 3) for o in others],
                    "nrmse_before": pooled([e], "eval", ())[0],
                    "nrmse_all_speeds": pooled([e], "eval", effects)[0],
                    "nrmse_held_out": pooled([e], "eval", refit)[0],
                    "parameters_held_out": [x.to_dict()["parameters"] for x in refit]})
    return out
