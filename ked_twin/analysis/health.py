"""Health of a live accelerometer + tachometer feed: is it arriving, and is it clean?

From arrival times (monotonic s, not the stamps: a replay's stamps are old) and the running
fault counts of the stream and the screen, one status a second: STALE when nothing arrives,
ERROR when one sensor goes silent while the other runs (no cycle can be compared), WARN while
faults were counted in the last `recent_s`, OK otherwise. Pure: the node maps it to
diagnostic_msgs.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass

OK, WARN, ERROR, STALE = "OK", "WARN", "ERROR", "STALE"


@dataclass(frozen=True)
class Health:
    level: str                 # OK, WARN, ERROR or STALE
    message: str
    recent: dict[str, int]     # faults counted in the last recent_s, by kind


class InputHealth:
    def __init__(self, accel_stale_s: float = 2.0, tacho_stale_s: float = 5.0,
                 recent_s: float = 10.0):
        self.accel_stale_s = accel_stale_s
        self.tacho_stale_s = tacho_stale_s  # longer than any cycle (the stream's max_cycle_s)
        self.recent_s = recent_s
        self.last_accel: float | None = None
        self.last_tacho: float | None = None
        self.first: float | None = None
        self._history: deque[tuple[float, Counter]] = deque()

    def accel(self, now: float) -> None:
        self.last_accel = now
        self.first = now if self.first is None else self.first

    def tacho(self, now: float) -> None:
        self.last_tacho = now
        self.first = now if self.first is None else self.first

    def status(self, now: float, faults: Mapping[str, int]) -> Health:
        """The feed's health at `now`, given the fault counts so far (by kind)."""
        counts = Counter({k: v for k, v in faults.items() if v})
        self._history.append((now, counts))
        cut = now - self.recent_s
        while len(self._history) > 1 and self._history[1][0] <= cut:
            self._history.popleft()
        base = self._history[0][1] if self._history[0][0] <= cut else Counter()
        recent = dict(counts - base)
        if self.first is None:
            return Health(STALE, "waiting for /rocker/accel and /camshaft/tacho", recent)
        last_a = self.first if self.last_accel is None else self.last_accel
        last_t = self.first if self.last_tacho is None else self.last_tacho
        since_a, since_t = now - last_a, now - last_t
        a_quiet, t_quiet = since_a > self.accel_stale_s, since_t > self.tacho_stale_s
        # one sensor is silent only while the other one runs on: both stopping together (the
        # end of a replay, a machine switched off) is no input, not a fault
        if t_quiet and not a_quiet:
            return Health(ERROR, f"tachometer silent for {since_t:.0f} s while the accelerometer "
                                 f"runs: no cycles to compare", recent)
        if a_quiet and last_t > last_a + self.accel_stale_s / 2:
            return Health(ERROR, f"accelerometer silent for {since_a:.0f} s while the tachometer "
                                 f"runs (wrong message type on /rocker/accel?)", recent)
        if a_quiet:
            return Health(STALE, f"no input for {min(since_a, since_t):.0f} s", recent)
        if recent:
            said = ", ".join(f"{n} {k}" for k, n in sorted(recent.items()))
            return Health(WARN, f"in the last {self.recent_s:.0f} s: {said}", recent)
        return Health(OK, "inputs arriving, clean", recent)
