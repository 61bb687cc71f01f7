"""The recording analysis: recordings in, the effects the model lacks out (close_loop's core).

Each recording is cut into cycles at its tachometer pulses and into experiments at its speeds
(a machine restarted at another speed is two experiments, never one average or one noise
floor). For each experiment the twin's branches at that speed are found and the one closest to
the recorded cycles is used; the tachometer's offset is estimated with it. Forward selection
(selection.py) then fits one machine to every experiment at once, and the report gives the
errors on evaluated cycles only, together and per part. Accelerations in rad/s^2 (a_t / R_a).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..model import effects as fx
from ..model.branches import find_branches
from ..model.machine import Machine
from ..model.modal import natural_frequencies
from . import offset as tacho_offset
from . import screen
from .compare import complete_cycles, resample
from .evaluation import STEPS, Evaluator, grid_size
from .evaluation import lowpass as _lowpass
from .recording import InputError, Recording
from .selection import Experiment, Selection, pooled, real_of, select, split, spread, transfer

START_OFFSET_DEG = 1.5  # a tachometer offset above this is applied before any fit
SPEED_STEP = 0.02     # consecutive cycles more than 2 % apart in speed: another experiment
CHECKED_RPM = (100.0, 450.0)  # where the nominal model has been checked (machine.yaml)
HIGH_BAND_EFFECTS = ("cam_backlash", "belt_meshing", "cam_profile_error")


@dataclass
class Analysis:
    """What the analysis found, with everything the report and the figures need."""

    experiments: list[Experiment]
    selection: Selection
    offset: float
    offset_u: float
    notes: list[str]
    candidates: tuple[str, ...]
    seconds: float = 0.0
    branch: dict = field(default_factory=dict)
    transfer: list[dict] = field(default_factory=list)  # selection.transfer, several speeds


def _segments(pairs: list[tuple[float, float]]) -> list[list[tuple[float, float]]]:
    """Runs of consecutive cycles at one speed (a pause at the same speed does not end one)."""
    segs: list[list[tuple[float, float]]] = []
    for a, b in pairs:
        if segs:
            last = segs[-1]
            med = float(np.median([y - x for x, y in last]))
            if abs((b - a) / med - 1) <= SPEED_STEP:
                last.append((a, b))
                continue
        segs.append([(a, b)])
    return segs


def experiments_of(rec: Recording, R_a: float, source: str) -> tuple[list[Experiment], list[str]]:
    """The recording's whole cycles, screened, as experiments (one per speed)."""
    notes: list[str] = []
    pairs = complete_cycles(rec.t, rec.tacho)
    off = screen.glitches(np.array([b - a for a, b in pairs]))
    if off.any():
        notes.append(f"left out {int(off.sum())} cycles whose length is more than "
                     f"{100 * screen.GLITCH_TOL:.0f} % off their neighbours' "
                     f"({screen.TACHO_GLITCH}: missing or extra pulse)")
        pairs = [p for p, bad in zip(pairs, off, strict=True) if not bad]
    dt = float(np.median(np.diff(rec.t)))
    holes = [p for p in pairs if screen.has_gap(rec.t, *p, dt)]
    if holes:
        notes.append(f"left out {len(holes)} cycles with a {screen.GAP}")
    kept = [p for p in pairs if p not in holes]
    exps = []
    for seg in _segments(kept):
        rpm = 60.0 / float(np.median([b - a for a, b in seg]))
        if len(seg) < 2:
            notes.append(f"left out a lone cycle at {rpm:.1f} rpm: nothing to fit it with")
            continue
        n = grid_size(rpm, rec.fs)
        cyc = resample(rec.t, rec.a_t, seg, n) / R_a
        fit, sel, ev, why = split(cyc)
        if why:
            notes.append(why)
        exps.append(Experiment(source, rpm, fit, sel, ev, spread(cyc)))
    if len(exps) > 1:
        notes.append("the speed changed during the recording: " + ", ".join(
            f"{e.rpm:.1f} rpm ({e.fit.shape[0] + e.select.shape[0] + e.eval.shape[0]} cycles)"
            for e in exps) + "; each is compared with the twin at its own speed, one machine "
            "is fitted to all")
    return exps, notes


def attach_twins(exps: list[Experiment], m: Machine, say: Callable[[str], None],
                 workers: int = 1) -> list[tuple[float, float]]:
    """Each experiment's evaluator on the branch closest to its cycles (its starts solved on
    `workers` threads); (offset, uncertainty) rad of the tachometer from each."""
    own = fx.from_machine(m)
    info = []
    for e in exps:
        m0, p, nodes = fx.apply(m, e.rpm, own)
        branches = find_branches(m0, e.rpm, p, nodes, spp=STEPS, workers=workers)
        n = e.fit.shape[1]
        target = e.fit_mean
        # a recording that repeats its cycle is not on a branch that does not: such a branch
        # can still come closest by chance when a large effect keeps every branch far off
        steady = [b for b in branches if b.change <= max(3 * e.spread, 0.03)] or branches
        best = None
        for b in steady:
            ev = Evaluator(m, e.rpm, n, branch=b, branches=branches, lowpass=e.lowpass)
            why = screen.not_cam_motion(target, ev.nominal, e.rpm)
            if why:  # before anything is said or fitted: fitting effects to it is fiction
                raise InputError(f"{e.source}: {why}; nothing to analyse")
            flip = best is None and screen.reversed_sensor(ev.nominal_at, target)
            if flip:  # the sign is the sensor's, not the machine's: compare from the right one
                e.fit, e.select, e.eval = -e.fit, -e.select, -e.eval
                target = e.fit_mean
                e.notes.append(f"{e.source}: {flip}")
            phi, u, cost = tacho_offset.estimate(ev.nominal_at, target)
            if best is None or cost < best[0]:
                best = (cost, ev, phi, u)
        assert best is not None  # find_branches always returns at least one
        _, e.twin, phi, u = best
        e.ev.set_offset(phi)
        e.notes.append(f"{len(branches)} steady response(s) at {e.rpm:.1f} rpm; used "
                       f"'{e.ev.branch.origin}' (closest to the recording)")
        info.append((phi, u))
        say(f"{e.rpm:.1f} rpm: {len(branches)} branch(es), using '{e.ev.branch.origin}' "
            f"(periodic {e.ev.branch.periodic}, change {e.ev.branch.change:.4f}); tacho offset "
            f"{math.degrees(phi):.2f} +- {math.degrees(u):.2f} deg")
    return info


def analyse(recordings: list[tuple[Recording, str]], m: Machine,
            progress: Callable[[str], None] | None = None, workers: int = 2) -> Analysis:
    """The whole analysis of one or more recordings of one machine."""
    say = progress or (lambda s: print(s, file=sys.stderr))
    t_start = time.perf_counter()
    exps: list[Experiment] = []
    notes: list[str] = []
    offsets = []
    candidates = fx.NAMES
    fn_high = float(natural_frequencies(m, "high")[0][3])
    for rec, source in recordings:
        ex, nt = experiments_of(rec, m.R_a, source)
        notes += [f"{source}: {x}" if len(recordings) > 1 else x for x in rec.notes + nt]
        if not ex:
            raise InputError(f"{source}: {_count(rec)} whole cycle(s) between tachometer "
                             "pulses at one speed; need one to fit and one to evaluate")
        if rec.fs < 2.5 * fn_high:
            candidates = tuple(c for c in candidates if c not in HIGH_BAND_EFFECTS)
            notes.append(f"{source}: sampled at {rec.fs:.0f} Hz, below 2.5x the "
                         f"{fn_high:.0f} Hz mode the cam and belt need: compared below "
                         f"{0.4 * rec.fs:.0f} Hz only; {', '.join(HIGH_BAND_EFFECTS)} cannot "
                         "be judged and were not tried")
            for e in ex:
                e.lowpass = max(2, int(0.4 * rec.fs * 60.0 / e.rpm))
                e.fit, e.select, e.eval = (_lowpass(x, e.lowpass)
                                           for x in (e.fit, e.select, e.eval))
        for e in ex:
            if not CHECKED_RPM[0] <= e.rpm <= CHECKED_RPM[1]:
                notes.append(f"{e.rpm:.1f} rpm is outside {CHECKED_RPM[0]:.0f}-"
                             f"{CHECKED_RPM[1]:.0f} rpm, where the nominal model has been "
                             "checked against MODEL.md")
        info = attach_twins(ex, m, say, workers)
        # one tachometer per recording: one offset, the experiments' estimates weighted
        phis = np.array([v[0] for v in info])
        us = np.array([max(v[1], 1e-6) for v in info])
        w = 1 / us**2
        phi = float(np.angle(np.sum(w * np.exp(1j * phis))))
        u = float(1 / math.sqrt(np.sum(w)))
        if abs(math.degrees(phi)) < START_OFFSET_DEG or not _explains(ex, phi):
            phi = 0.0  # left to the selection, with the effects (nuisance)
        for e in ex:
            e.ev.set_offset(phi)
        offsets.append((phi, u))
        exps += ex
    for e in exps:
        notes += e.notes
    phi, u = offsets[0]
    sel = select(exps, candidates + fx.NUISANCE, say, workers)
    if sel.unexplained:
        notes.insert(0, sel.unexplained)
    corr = [e for e in sel.effects if e.name in fx.NUISANCE]
    if corr:
        k = sel.effects.index(corr[0])
        d = math.radians(corr[0].parameters["deg"])
        phi, u = phi + d, math.radians(sel.uncertainty[k]["deg"])
        sel.uncertainty = [x for e, x in zip(sel.effects, sel.uncertainty, strict=True)
                           if e.name not in fx.NUISANCE]
        sel.ties = [x for e, x in zip(sel.effects, sel.ties, strict=True)
                    if e.name not in fx.NUISANCE]
        sel.effects = real_of(sel.effects)
        for e in exps:  # each recording's own tachometer, corrected alike
            e.ev.set_offset(e.ev.offset + d)
    if abs(math.degrees(phi)) > 1.0:
        notes.insert(0, f"the tachometer fires {math.degrees(phi):.1f} deg of cam angle from "
                        "alpha2 = 0 (a mounting offset): every comparison is made from there")
    a = Analysis(exps, sel, phi, u, notes, candidates)
    if len({round(e.rpm) for e in exps}) > 1:
        say("each speed predicted from the others' fit (does the effect transfer?)")
        a.transfer = transfer(exps, sel.effects)
    a.seconds = time.perf_counter() - t_start
    return a


def _explains(exps: list[Experiment], phi: float) -> bool:
    """Whether an offset is what the recording shows: seen from it the nominal twin's error
    at least halves. A twin far from the recording (a large effect) matches it no better at
    any offset, and the best of them is no measurement of the tachometer."""
    def err(f: float) -> float:
        return float(sum(np.sum((e.ev.nominal_at(f) - e.fit_mean) ** 2) for e in exps))
    return err(phi) < 0.25 * err(0.0)


def _count(rec: Recording) -> int:
    return len(complete_cycles(rec.t, rec.tacho))


def errors(a: Analysis) -> dict:
    """error_before / error_after on the evaluated cycles, together and per part."""
    out = {}
    for label, effs in (("before", ()), ("after", a.selection.effects)):
        nr, rms = pooled(a.experiments, "eval", effs)
        parts = [{"source": e.source, "speed_rpm": round(e.rpm, 3),
                  "nrmse": pooled([e], "eval", effs)[0], "rms": pooled([e], "eval", effs)[1]}
                 for e in a.experiments]
        out[label] = {"nrmse": nr, "rms": rms, "parts": parts}
    return out
