"""Cutting live samples into cycles at tachometer pulses, for the online comparison.

Samples and pulses arrive separately and in any interleaving; a cycle (t0, t1) between two
consecutive pulses is handed out once samples cover it entirely. Whatever came before the first
pulse seen is ignored, so a comparator (re)started mid-stream begins at the next pulse; when
time jumps back (a looping player, a restarted DAQ) the stream starts over the same way.
What it refuses or skips is counted by kind in `faults`. Times in s, accelerations as given.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

# what the stream refuses or skips, by kind (the keys of CycleStream.faults)
NON_FINITE = "non-finite samples"
ABSURD = "absurd samples"
BACKWARDS = "samples stamped backwards"
DUPLICATE = "samples with duplicated stamps"
BAD_PULSE = "pulses out of order or non-finite"
LONG_CYCLE = "cycles too long (machine stopped?)"
QUIET_TACHO = "tachometer went quiet"
RESYNC = "restarts (time jumped back)"
REFUSED = (NON_FINITE, ABSURD, BACKWARDS, DUPLICATE, BAD_PULSE)
EXPECTED = (RESYNC,)  # counted, but no fault: a looping replay restarts every loop


class CycleStream:
    def __init__(self, margin_samples: int = 4, max_cycle_s: float = 5.0,
                 jump_back_s: float = 0.5, absurd: float = math.inf):
        self._t: list[float] = []
        self._a: list[float] = []
        self._pulses: list[float] = []
        self.margin = margin_samples
        self.max_cycle_s = max_cycle_s
        self.jump_back_s = jump_back_s
        self.absurd = absurd  # |a| at or above this is no measurement (units of a)
        self.faults: Counter[str] = Counter()

    @property
    def rejected(self) -> int:
        """Samples and pulses refused, all kinds."""
        return sum(self.faults[k] for k in REFUSED)

    @property
    def resyncs(self) -> int:
        return self.faults[RESYNC]

    def _resync(self) -> None:
        self._t.clear()
        self._a.clear()
        self._pulses.clear()
        self.faults[RESYNC] += 1

    def add_sample(self, t: float, a: float) -> None:
        if not (math.isfinite(t) and math.isfinite(a)):
            self.faults[NON_FINITE] += 1
            return
        if abs(a) >= self.absurd:
            self.faults[ABSURD] += 1
            return
        if self._t and t <= self._t[-1]:
            if t < self._t[-1] - self.jump_back_s:
                self._resync()
            else:
                self.faults[BACKWARDS if t < self._t[-1] else DUPLICATE] += 1
                return
        self._t.append(t)
        self._a.append(a)

    def add_pulse(self, t: float) -> None:
        if self._pulses and math.isfinite(t) and t < self._pulses[-1] - self.jump_back_s:
            self._pulses.clear()
        if not math.isfinite(t) or (self._pulses and t <= self._pulses[-1]):
            self.faults[BAD_PULSE] += 1
            return
        self._pulses.append(t)

    def ready(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Complete cycles (t0, t1, t, a) covered by samples, oldest first; then forget them."""
        out = []
        while len(self._pulses) >= 2 and self._t:
            t0, t1 = self._pulses[0], self._pulses[1]
            if t1 - t0 > self.max_cycle_s or self._t[0] > t0:
                if t1 - t0 > self.max_cycle_s:
                    self.faults[LONG_CYCLE] += 1
                self._pulses.pop(0)  # a stopped machine, or no samples from the cycle start
                continue
            if self._t[-1] < t1:
                break
            t = np.asarray(self._t)
            i0 = max(int(np.searchsorted(t, t0)) - self.margin, 0)
            i1 = min(int(np.searchsorted(t, t1, side="right")) + self.margin, t.size)
            out.append((t0, t1, t[i0:i1], np.asarray(self._a[i0:i1])))
            self._pulses.pop(0)
            keep = max(int(np.searchsorted(t, t1)) - self.margin, 0)
            del self._t[:keep]
            del self._a[:keep]
        if len(self._pulses) == 1 and self._t and self._t[-1] - self._pulses[0] > self.max_cycle_s:
            self._pulses.clear()  # the tachometer went quiet: that pulse starts no cycle
            self.faults[QUIET_TACHO] += 1
        if not self._pulses and self._t:
            del self._t[:-self.margin]  # nothing to cut yet: hold only a few samples
            del self._a[:-self.margin]
        return out
