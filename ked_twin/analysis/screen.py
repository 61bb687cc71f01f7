"""Screening measured cycles before they are compared: what the tachometer and the DAQ got wrong.

A cycle is left out, with its reason, when its length is far off the others' (a missing or an
extra tachometer pulse: compared at the wrong speed it would give a confident, wrong error) or
when its samples have a hole (dropped samples: it would be compared on interpolation).
close_loop judges a whole recording against its median; the comparator judges live cycles
against the last ones it accepted (`CycleScreen`). Times in s.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

GLITCH_TOL = 0.2   # a cycle more than 20 % longer or shorter than its reference is a glitch
GAP_FACTOR = 3.0   # a sample interval over 3x the typical one is a gap of dropped samples
TACHO_GLITCH = "tachometer glitch"
GAP = "gap of dropped samples"
SCALE_RANGE = (0.25, 4.0)  # measured / twin rms acceleration beyond these: not a cam motion


def largest_gap(t: np.ndarray, t0: float, t1: float) -> float:
    """The longest interval between samples covering [t0, t1] (inf when none cover it)."""
    i0, i1 = np.searchsorted(t, t0) - 1, np.searchsorted(t, t1) + 1
    seg = t[max(i0, 0):i1]
    return float(np.diff(seg).max()) if seg.size > 1 else math.inf


def length_off(length: float, reference: float) -> bool:
    """True when a cycle's length is more than GLITCH_TOL off the reference length."""
    return abs(length / reference - 1.0) > GLITCH_TOL


def glitches(lengths: np.ndarray, k: int = 2) -> np.ndarray:
    """Which cycles of a recording are tachometer glitches: more than GLITCH_TOL off the median
    of their k neighbours on each side (a missing pulse doubles one cycle, an extra one splits
    it; a change of speed moves all the following cycles and so their neighbours too)."""
    n = lengths.size
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        nb = np.concatenate([lengths[max(0, i - k):i], lengths[i + 1:i + 1 + k]])
        out[i] = nb.size > 0 and length_off(float(lengths[i]), float(np.median(nb)))
    return out


def has_gap(t: np.ndarray, t0: float, t1: float, dt: float) -> bool:
    """True when the samples covering [t0, t1] have a hole longer than GAP_FACTOR * dt."""
    return largest_gap(t, t0, t1) > GAP_FACTOR * dt


def not_cam_motion(measured: np.ndarray, twin: np.ndarray, rpm: float) -> str | None:
    """Why a measured cycle is nothing like the cam's motion (a dead sensor, a rocker standing
    still, wrong units), or None; both in rad/s^2. Fitting effects to such a cycle is fiction."""
    rms_m = float(np.sqrt(np.mean(np.square(measured))))
    rms_t = float(np.sqrt(np.mean(np.square(twin))))
    ratio = rms_m / rms_t
    if SCALE_RANGE[0] < ratio < SCALE_RANGE[1]:
        return None
    return (f"the accelerometer reads {ratio:.2g} times the twin's rms acceleration ({rms_m:.3g} "
            f"against {rms_t:.3g} rad/s^2 at {rpm:.1f} rpm): a dead sensor, a loose cable, a "
            f"rocker standing still or wrong units, not a cam motion")


REVERSED_NRMSE = 0.5  # minus the twin this close, plus it far off (2x, +0.3): a reversed sensor


def reversed_sensor(model_at: Callable[[float], np.ndarray], measured: np.ndarray
                    ) -> str | None:
    """Why the measured cycle is the twin's with its sign inverted (an accelerometer mounted
    the other way round, or a DAQ channel with a negative gain), or None.

    model_at(offset) is the twin's cycle seen from a tachometer at that cam angle (rad), as for
    offset.estimate; both sides are matched at their best offset, so a symmetric cam law whose
    inverted cycle is its own shifted copy is no reversal."""
    from . import offset

    energy = float(np.sum(np.square(measured)))
    if energy == 0.0:
        return None
    plus = math.sqrt(offset.estimate(model_at, measured)[2] / energy)
    minus = math.sqrt(offset.estimate(model_at, -measured)[2] / energy)
    if minus < REVERSED_NRMSE and plus > max(2.0 * minus, minus + 0.3):
        return (f"the accelerometer reads minus the twin's acceleration (nrmse {minus:.2f} "
                f"against minus the twin, {plus:.2f} against it): a reversed sensor, mounted "
                "the other way round or with its sign inverted in the DAQ; analysed with its "
                "sign reversed (INTERFACE.md: positive towards increasing gamma5)")
    return None


Cycle = tuple  # (t0, t1, t, a) as stream.CycleStream.ready() hands them out


class CycleScreen:
    """Live screening: each cycle's length against the median of the last accepted ones.

    A cycle off that reference is held, not judged alone: when the next one is back on it, the
    held ones were a tachometer glitch (a missing pulse, or the two halves of an extra one);
    when `settle` held cycles agree with the newest instead, the machine changed speed: they are
    compared (nothing lost) and the held ones that do not agree were the glitches. Before any
    reference the same rule makes the first one, so a glitch among the first cycles seen is
    never compared at a wrong speed.
    """

    def __init__(self, history: int = 5, settle: int = 3):
        self._accepted: deque[float] = deque(maxlen=history)
        self._pending: list[Cycle] = []
        self.settle = settle
        self.speed_steps = 0

    def feed(self, cycle: Cycle) -> tuple[list[Cycle], list[tuple[Cycle, str]]]:
        """(cycles to compare now, oldest first; cycles left out, with the reason)."""
        t0, t1, t, _a = cycle
        if t.size > 2 and has_gap(t, t0, t1, float(np.median(np.diff(t)))):
            return [], [(cycle, GAP)]
        length = t1 - t0
        if self._accepted and not length_off(length, float(np.median(self._accepted))):
            glitches = [(c, TACHO_GLITCH) for c in self._pending]
            self._pending.clear()
            self._accepted.append(length)
            return [cycle], glitches
        self._pending.append(cycle)
        agree = [not length_off(_length(c), length) for c in self._pending]
        if sum(agree) >= self.settle:
            agreed = [c for c, ok in zip(self._pending, agree, strict=True) if ok]
            glitches = [(c, TACHO_GLITCH) for c, ok in zip(self._pending, agree, strict=True)
                        if not ok]
            self.speed_steps += bool(self._accepted)
            self._accepted.clear()
            self._accepted.extend(_length(c) for c in agreed)
            self._pending.clear()
            return agreed, glitches
        if len(self._pending) > 2 * self.settle:  # nothing agrees: give the oldest up
            return [], [(self._pending.pop(0), TACHO_GLITCH)]
        return [], []

    def reset(self) -> None:
        """Forget the reference and what is held (the stream started over)."""
        self._accepted.clear()
        self._pending.clear()


def _length(c: Cycle) -> float:
    return c[1] - c[0]
