"""Does the running twin repeat its cycle, and is it on the machine's branch? (ROS-free)

At some speeds the machine has more than one steady response, and some responses never repeat
(model/branches.py). A running twin lands on one by its history: a ramp from 160 to 400 rpm can
leave it swinging 170-645 rpm per cycle where the machine, run up to that speed, repeats. The
sim node feeds every completed cycle here; `status` says OK while the cycle repeats, WARN with
the cycle-to-cycle change when it does not, and, once the branches at that speed are known
(found in a worker thread with the pure core's `find_branches`, the comparator's pick of the
steadiest), whether the machine has a steadier one than the twin's.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..model import dynamics as d
from ..model import effects
from ..model.branches import Branch, carried_steady, find_branches
from ..model.integrate import C, cycle_change
from ..model.machine import Machine

REPEATS = 0.02  # consecutive cycles within 2 %: the cycle repeats (the chunked twin's own
#                 cycle-to-cycle noise on the 720-point angle grid is 0.3-0.9 %)
JUDGED = 3      # cycles in a row that must all differ by more than REPEATS before a WARN
TWO_PI = 2.0 * math.pi


def machine_at(m: Machine, rpm: float,
               J2: float | None = None) -> tuple[Machine, np.ndarray, np.ndarray]:
    """(machine, packed parameters, cam table nodes) of m at rpm with its file's effects, and
    flywheel inertia J2 when given: what the running twin integrates."""
    m2, p, tab = effects.apply(m, rpm, effects.from_machine(m))
    if J2 is not None:
        p[d.J2] = J2
    return m2, p, tab


def steadiest_start(m: Machine, rpm: float, J2: float | None = None) -> np.ndarray:
    """The cycle-start state of the response the comparator's twin uses at rpm: the one the
    machine file says the machine runs on where that repeats, else the steadiest. Where a twin
    of a running machine starts, not from rest."""
    m2, p, tab = machine_at(m, rpm, J2)
    ss = carried_steady(m2, rpm, p, tab)
    return ss.x0 if ss is not None else find_branches(m2, rpm, p, tab)[0].x0


def branch_profile(rows: np.ndarray, n: int) -> np.ndarray:
    """A steady cycle's rocker acceleration on n camshaft angles from alpha2 = 0."""
    a2 = rows[:, C["alpha2"]]
    acc = rows[:, C["ddgamma5"]]
    a2 = np.concatenate([a2, a2 + TWO_PI])  # the cycle repeats: wrap for the grid's ends
    acc = np.concatenate([acc, acc])
    return np.interp(np.arange(n) * (TWO_PI / n), a2, acc)


@dataclass(frozen=True)
class Found:
    """One branch at the searched speed: how it was reached, whether it repeats, its cycle."""

    origin: str
    periodic: bool
    change: float
    profile: np.ndarray  # rocker acceleration on the angle grid


@dataclass(frozen=True)
class Status:
    level: str  # "OK" or "WARN"
    message: str
    values: dict[str, object]


class BranchWatch:
    """The twin's cycles, judged. feed() each cycle, status() once a second."""

    def __init__(self, m: Machine, n: int,
                 search: Callable[[Machine, float, float], list[Branch]] | None = None):
        self.m = m
        self.n = n
        self._search = search or self._find
        self._last: np.ndarray | None = None
        self.changes: deque[float] = deque(maxlen=JUDGED)
        self.speed_range = (math.nan, math.nan)  # rpm, min and max within the last cycle
        self.branches: dict[tuple[float, float], list[Found]] = {}
        self._pending: set[tuple[float, float]] = set()
        self._lock = threading.Lock()

    @staticmethod
    def _find(m: Machine, rpm: float, J2: float) -> list[Branch]:
        m2, p, tab = machine_at(m, rpm, J2)
        return find_branches(m2, rpm, p, tab)

    def reset(self) -> None:
        """A speed or flywheel change: the cycles before it say nothing about the new ones."""
        self._last = None
        self.changes.clear()

    def feed(self, accel: np.ndarray, speed_rpm: np.ndarray, settled: bool = True) -> None:
        """One completed cycle: rocker acceleration and camshaft speed on the angle grid;
        settled False while the drive ramps (those cycles are not judged)."""
        if not settled:
            self.reset()
            return
        if self._last is not None:
            self.changes.append(cycle_change(accel, self._last))
        self._last = np.asarray(accel, dtype=float)
        self.speed_range = (float(np.min(speed_rpm)), float(np.max(speed_rpm)))

    def repeats(self) -> bool | None:
        """True/False once JUDGED changes are in; None before."""
        if len(self.changes) < JUDGED:
            return None
        return min(self.changes) <= REPEATS

    def _start_search(self, key: tuple[float, float]) -> None:
        with self._lock:
            if key in self.branches or key in self._pending:
                return
            self._pending.add(key)

        def run() -> None:
            try:
                found = [Found(b.origin, b.periodic, b.change,
                               branch_profile(b.steady.cycles[-1], self.n))
                         for b in self._search(self.m, *key)]
            except Exception:  # the search is advice: never let it take the sim down
                found = []
            with self._lock:
                self.branches[key] = found
                self._pending.discard(key)
        threading.Thread(target=run, daemon=True).start()

    def status(self, target_rpm: float, J2: float, ramping: bool) -> Status:
        """What to say on /diagnostics now."""
        change = self.changes[-1] if self.changes else math.nan
        lo, hi = self.speed_range
        values: dict[str, object] = {"cycle_change_pct": 100.0 * change,
                                     "cycle_speed_min_rpm": lo, "cycle_speed_max_rpm": hi}
        if ramping:
            return Status("OK", f"running, ramping to {target_rpm:g} rpm", values)
        rep = self.repeats()
        if rep is None:
            return Status("OK", "running", values)
        key = (round(target_rpm, 1), float(J2))
        if rep:
            return Status("OK", f"running, the cycle repeats (change {100 * change:.1f} %)",
                          values)
        self._start_search(key)
        text = (f"no repeating cycle: consecutive cycles differ by {100 * change:.0f} % "
                f"(camshaft {lo:.0f}-{hi:.0f} rpm within a cycle)")
        with self._lock:
            found = self.branches.get(key)
        if found is None:
            return Status("WARN", f"{text}; looking for the machine's branches at "
                                  f"{key[0]:g} rpm", values)
        values["branches_found"] = len(found)
        steady = [f for f in found if f.periodic]
        if self._last is not None and found:
            near = min(found, key=lambda f: cycle_change(self._last, f.profile))
            values["nearest_branch"] = near.origin
            values["nearest_branch_distance_pct"] = 100 * cycle_change(self._last, near.profile)
        if steady:
            b = steady[0]
            values["steadier_branch"] = b.origin
            return Status("WARN", f"{text}; the twin has left the machine's branch: at "
                                  f"{key[0]:g} rpm the machine has a repeating one ({b.origin}, "
                                  f"change {100 * b.change:.1f} %)", values)
        best = min(found, key=lambda f: f.change, default=None)
        tail = (f"; no branch found at {key[0]:g} rpm repeats (steadiest: {best.origin}, "
                f"change {100 * best.change:.1f} %)" if best is not None else "")
        return Status("WARN", text + tail, values)
