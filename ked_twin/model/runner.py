"""A running twin: the model advanced chunk by chunk, with speed ramps and live J2 changes.

What sim_node drives, kept free of ROS so it can be tested and reused. Time t (s) runs from 0
at the start; the drive angle carries over between chunks (the A0 hook), a speed change follows
the drive's ramp (the OMEGA_DOT hook), and the state is never reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import dynamics as d
from . import effects
from .integrate import STEPS_PER_PERIOD, C, Sim, _kinematic_state, highest_frequency
from .machine import Machine

TWO_PI = 2.0 * math.pi


@dataclass
class CycleRecord:
    """One completed cycle: start and end times (s) and every step in between (rows of COLS)."""

    t0: float
    t1: float
    rows: np.ndarray

    @property
    def rpm(self) -> float:
        return 60.0 / (self.t1 - self.t0)

    def per_angle(self, n: int) -> dict[str, np.ndarray]:
        """The cycle on n camshaft angles from the tachometer instant (alpha2 = 0)."""
        a2 = self.rows[:, C["alpha2"]]
        a2 = a2 - TWO_PI * math.floor(a2[0] / TWO_PI + 1e-9)
        grid = np.arange(n) * (TWO_PI / n)
        return {
            "cam_angle": grid,
            "rocker_angle": np.interp(grid, a2, self.rows[:, C["gamma5"]]),
            "rocker_accel": np.interp(grid, a2, self.rows[:, C["ddgamma5"]]),
            "camshaft_speed_rpm": np.interp(grid, a2, self.rows[:, C["dalpha2"]]) * 30 / math.pi,
        }


class Runner:
    """The twin in motion. Speeds in rpm, J2 in kg m^2, ramp in rpm/s."""

    def __init__(self, m: Machine, rpm: float, ramp_rpm_s: float = 200.0,
                 p: np.ndarray | None = None, tab_nodes: np.ndarray | None = None,
                 steps_per_period: float = STEPS_PER_PERIOD):
        if p is None:  # the machine file may carry an effect (close_loop's augmented machine)
            m, p, tab_nodes = effects.apply(m, rpm, effects.from_machine(m))
        self.m = m
        p = p.copy()
        tab = d.cam_coefficients(m.cam_law.table() if tab_nodes is None else tab_nodes)
        dt = 1.0 / (steps_per_period * highest_frequency(m))
        q, v = _kinematic_state(p, tab, 0.0)
        self.sim = Sim(p=p, tab=tab, dt=dt, q=q, v=v)
        self.t = 0.0
        self.target_omega = p[d.OMEGA]
        self.ramp = ramp_rpm_s * TWO_PI / 60.0
        self._cycle_rows: list[np.ndarray] = []
        self._cycle_t0: float | None = None
        self._last: np.ndarray | None = None   # the previous advance's last row
        self._prev: np.ndarray | None = None   # the row before the last advance's first

    @property
    def rpm(self) -> float:
        """The drive's present speed (it may be ramping)."""
        return self.sim.p[d.OMEGA] * 60.0 / TWO_PI

    def set_speed(self, rpm: float) -> None:
        """New target speed: reached through the ramp, without losing the state."""
        if not (math.isfinite(rpm) and rpm > 0):
            raise ValueError(f"speed must be finite and > 0, got {rpm}")
        self.target_omega = rpm * TWO_PI / 60.0
        self.sim.p[d.VS] = d.creep_scale(self.m, rpm)  # the friction law of the new speed

    def set_J2(self, J2: float) -> None:
        """New flywheel inertia, at once; the state is kept (a flywheel clamped on, running)."""
        if not (math.isfinite(J2) and J2 > 0):
            raise ValueError(f"J2 must be finite and > 0, got {J2}")
        self.sim.p[d.J2] = J2

    def advance(self, duration: float) -> tuple[np.ndarray, list[CycleRecord]]:
        """Run `duration` s (rounded to whole steps); every step's row (global t) and new cycles."""
        sim, p = self.sim, self.sim.p
        n = max(1, round(duration / sim.dt))
        span = n * sim.dt
        om = p[d.OMEGA]
        gap = self.target_omega - om
        acc = math.copysign(min(self.ramp, abs(gap) / span), gap) if gap else 0.0
        p[d.OMEGA_DOT] = acc
        sim.t = 0.0
        rows = sim.run(n, 1)
        rows[:, 0] += self.t
        # carry the drive on: phase and speed at the chunk's end become the next chunk's start
        p[d.A0] += (om + 0.5 * acc * span) * span
        p[d.OMEGA] = om + acc * span
        p[d.OMEGA_DOT] = 0.0
        self.t += span
        self._prev, self._last = self._last, rows[-1].copy()
        return rows, self._cut(rows)

    def _crossings(self, rows: np.ndarray) -> list[tuple[int, float]]:
        """(row index before, instant) of each alpha2 crossing of 2*pi*k in these rows, and
        between the previous advance's last row and their first (index -1): a pulse that
        falls between two advances is not lost."""
        both = rows if self._prev is None else np.vstack([self._prev, rows])
        a2 = both[:, C["alpha2"]]
        k = np.floor(a2 / TWO_PI)
        shift = 0 if self._prev is None else 1
        return [(int(i) - shift,
                 float(np.interp(k[i + 1] * TWO_PI, a2[i:i + 2], both[i:i + 2, 0])))
                for i in np.nonzero(np.diff(k) > 0)[0]]

    def _cut(self, rows: np.ndarray) -> list[CycleRecord]:
        """Cycles completed in these rows: alpha2 crossing 2*pi*k (the tachometer instant)."""
        out = []
        start = 0
        for i, tc in self._crossings(rows):
            self._cycle_rows.append(rows[start:i + 1])
            if self._cycle_t0 is not None:
                out.append(CycleRecord(self._cycle_t0, tc, np.concatenate(self._cycle_rows)))
            self._cycle_rows = []
            self._cycle_t0 = tc
            start = i + 1
        self._cycle_rows.append(rows[start:])
        return out

    def tacho_instants(self, rows: np.ndarray) -> np.ndarray:
        """Instants (s) where alpha2 crosses 2*pi*k in rows, the last advance's (from the
        previous advance's last row on)."""
        return np.array([tc for _, tc in self._crossings(rows)])
