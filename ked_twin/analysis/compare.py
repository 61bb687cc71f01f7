"""Measured cycle against the twin at the measured speed and phase.

The tachometer marks alpha2 = 0 mod 2*pi; the twin's steady cycle is rotated to start at the
same camshaft angle and stretched to the measured cycle's duration, so the comparison sees the
model's error, not a phase or speed offset. Accelerations in rad/s^2 (a_t / R_a).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..model import effects
from ..model.branches import carried_steady, find_branches
from ..model.integrate import C, steady_state
from ..model.machine import Machine

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class TwinCycle:
    """The twin's steady cycle from the tachometer instant: tau in [0, period) s."""

    rpm: float
    tau: np.ndarray
    ddgamma5: np.ndarray
    periodic: bool
    change: float
    x0: np.ndarray | None = None   # state at the cycle start: continuation to nearby speeds

    @property
    def period(self) -> float:
        return 60.0 / self.rpm

    def at(self, tau: np.ndarray) -> np.ndarray:
        """Rocker acceleration at times tau from the cycle start (periodic)."""
        return np.interp(np.mod(tau, self.period), self.tau, self.ddgamma5, period=self.period)


def align_to_tacho(rec: np.ndarray, rpm: float,
                   offset: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotate a recorded cycle (rows of integrate.COLS, from t = 0) to start at the tachometer
    instant, alpha2 = offset (mod 2 pi; offset rad, the pulse's cam angle).

    Returns (tau, rows, cam): time from the tachometer instant (s, increasing in [0, T)), the
    rows in that order, and the camshaft angle from the tachometer instant (rad, in [0, 2*pi)).
    """
    T = 60.0 / rpm
    t = rec[:, C["t"]] - rec[0, C["t"]]
    a2 = rec[:, C["alpha2"]]
    target = math.ceil((a2[0] - offset) / TWO_PI) * TWO_PI + offset
    t_c = float(np.interp(target, a2, t)) if a2[-1] >= target else 0.0
    tau = np.mod(t - t_c, T)
    order = np.argsort(tau)
    return tau[order], rec[order], np.mod(a2[order] - target, TWO_PI)


def twin_cycle(m: Machine, rpm: float, p: np.ndarray | None = None,
               tab: np.ndarray | None = None, x0: np.ndarray | None = None) -> TwinCycle:
    """The steady cycle of machine m at rpm, as a TwinCycle aligned to the tachometer.

    From the response the machine file says the machine runs on near rpm (close_loop found
    it in a recording), else from x0 (a nearby speed's steady state: continuation, the way a
    machine changes speed), whichever repeats first; otherwise the steadiest of the branches at
    that speed (model.branches), never simply the first response a shooting meets. An effect
    the machine file carries is applied (a measurement one changes what the sensor reads, not
    the rocker's motion compared here).
    """
    if p is None and tab is None:
        m, p, tab = effects.apply(m, rpm, effects.from_machine(m))
    ss = carried_steady(m, rpm, p, tab)
    if ss is None and x0 is not None:
        ss = steady_state(m, rpm, p=p, tab=tab, x0=x0)
    if ss is None or not ss.periodic:
        ss = find_branches(m, rpm, p, tab)[0].steady
    tau, rows, _ = align_to_tacho(ss.cycle, rpm)
    return TwinCycle(rpm=rpm, tau=tau, ddgamma5=rows[:, C["ddgamma5"]], periodic=ss.periodic,
                     change=ss.change, x0=ss.x0)


class TwinCache:
    """Twin cycles by speed, rounded to `resolution_rpm`: a recording's cycles share a few.

    A new speed within 3 % of a cached one continues from it (cheap, and on the same branch)."""

    def __init__(self, m: Machine, resolution_rpm: float = 0.05, maxsize: int = 64):
        self.m = m
        self.res = resolution_rpm
        self.maxsize = maxsize
        self._cache: dict[float, TwinCycle] = {}

    def __call__(self, rpm: float) -> TwinCycle:
        key = round(round(rpm / self.res) * self.res, 6)
        tc = self._cache.get(key)
        if tc is None:
            near = min(self._cache, key=lambda k: abs(k - key), default=None)
            x0 = (self._cache[near].x0 if near is not None and abs(near / key - 1) < 0.03
                  else None)
            if len(self._cache) >= self.maxsize:
                self._cache.pop(next(iter(self._cache)))
            tc = self._cache[key] = twin_cycle(self.m, key, x0=x0)
        return tc


@dataclass(frozen=True)
class CycleComparison:
    """One measured cycle against the twin: errors in rad/s^2."""

    t_start: float
    rpm: float
    nrmse: float
    rms_error: float
    peak_error: float
    measured: np.ndarray   # rad/s^2 on n uniform instants of the cycle
    twin: np.ndarray
    residual: np.ndarray   # measured - twin


def resample(t: np.ndarray, x: np.ndarray, pairs: list[tuple[float, float]],
             n: int) -> np.ndarray:
    """Cycles (k, n) on n uniform instants between their pulses: a cubic spline through the
    samples (linear interpolation would dull the 100-900 Hz ringing by a few percent at a
    2.5 kHz DAQ, and that reads as an effect). t increasing, s."""
    from scipy.interpolate import CubicSpline

    frac = np.arange(n) / n
    out = np.empty((len(pairs), n))
    for k, (a, b) in enumerate(pairs):
        # the samples that cover the cycle, and no others: a live cycle holds just these
        lo = max(int(np.searchsorted(t, a, "right")) - 1, 0)
        hi = int(np.searchsorted(t, b, "left")) + 1
        out[k] = CubicSpline(t[lo:hi], x[lo:hi])(a + frac * (b - a))
    return out


def compare_cycle(t: np.ndarray, ddgamma5: np.ndarray, t0: float, t1: float, twin: TwinCycle,
                  n: int = 720) -> CycleComparison:
    """Compare the measured rocker acceleration between pulses t0 and t1 with the twin."""
    Tm = t1 - t0
    frac = np.arange(n) / n
    meas = resample(t, ddgamma5, [(t0, t1)], n)[0]
    tw = twin.at(frac * twin.period)
    res = meas - tw
    rms_m = float(np.sqrt(np.mean(meas**2)))
    rms_e = float(np.sqrt(np.mean(res**2)))
    return CycleComparison(t_start=t0, rpm=60.0 / Tm, nrmse=rms_e / max(rms_m, 1e-12),
                           rms_error=rms_e, peak_error=float(np.max(np.abs(res))),
                           measured=meas, twin=tw, residual=res)


def complete_cycles(t: np.ndarray, tacho: np.ndarray) -> list[tuple[float, float]]:
    """(t0, t1) of every pulse pair whose cycle the samples cover entirely."""
    if t.size == 0:
        return []
    return [(float(a), float(b)) for a, b in itertools.pairwise(tacho)
            if a >= t[0] and b <= t[-1]]
