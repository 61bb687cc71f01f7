"""Cutting live samples into cycles at tachometer pulses, for the online comparison.

Samples and pulses arrive separately and in any interleaving; a cycle (t0, t1) between two
consecutive pulses is handed out once samples cover it entirely. Whatever came before the first
pulse seen is ignored, so a comparator (re)started mid-stream begins at the next pulse; when
time jumps back (a looping player, a restarted DAQ) the stream starts over the same way.
Times in s, accelerations as given.
"""

from __future__ import annotations

import math

import numpy as np


class CycleStream:
    def __init__(self, margin_samples: int = 4, max_cycle_s: float = 5.0,
                 jump_back_s: float = 0.5):
        self._t: list[float] = []
        self._a: list[float] = []
        self._pulses: list[float] = []
        self.margin = margin_samples
        self.max_cycle_s = max_cycle_s
        self.rejected = 0  # samples or pulses refused (non-finite, going backwards)
        self.jump_back_s = jump_back_s
        self.resyncs = 0   # time jumped back (a looping player, a restarted DAQ): start over

    def _resync(self) -> None:
        self._t.clear()
        self._a.clear()
        self._pulses.clear()
        self.resyncs += 1

    def add_sample(self, t: float, a: float) -> None:
        if self._t and math.isfinite(t) and t < self._t[-1] - self.jump_back_s:
            self._resync()
        if not (math.isfinite(t) and math.isfinite(a)) or (self._t and t <= self._t[-1]):
            self.rejected += 1
            return
        self._t.append(t)
        self._a.append(a)

    def add_pulse(self, t: float) -> None:
        if self._pulses and math.isfinite(t) and t < self._pulses[-1] - self.jump_back_s:
            self._pulses.clear()
        if not math.isfinite(t) or (self._pulses and t <= self._pulses[-1]):
            self.rejected += 1
            return
        self._pulses.append(t)

    def ready(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """Complete cycles (t0, t1, t, a) covered by samples, oldest first; then forget them."""
        out = []
        while len(self._pulses) >= 2 and self._t:
            t0, t1 = self._pulses[0], self._pulses[1]
            if t1 - t0 > self.max_cycle_s or self._t[0] > t0:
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
        if not self._pulses and self._t:
            del self._t[:-self.margin]  # nothing to cut yet: hold only a few samples
            del self._a[:-self.margin]
        return out
