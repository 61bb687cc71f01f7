"""Branches: the steady responses a machine has at one speed, found from several starts.

The low modes are almost undamped and the belt backlash is nonsmooth, so at some speeds the
machine has more than one steady response (MODEL.md): which one a run lands on depends on where
it starts. A real machine sits on one of them; `find_branches` collects the distinct ones
reached from the rigid kinematic state (shooting after a short warm-up, and a long transient
as a machine run up from rest), from perturbed and high-amplitude states, from the steady
states of neighbouring speeds (continuation), from the response the machine file says the
machine runs on (close_loop writes it), and, where none of those repeats, from the best of them
with each belt moved onto its other flanks. Angles rad, speeds rpm, accelerations rad/s^2.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np

from . import dynamics as d
from .integrate import (
    STEPS_PER_PERIOD,
    C,
    SteadyState,
    cycle_change,
    make_sim,
    shift_per_cycle,
    steady_state,
)
from .machine import Machine

TRANSIENT_S = 60.0      # machine time of the run-up from rest, s (zeta*omega of the 6 Hz mode
#                         is ~0.09 1/s; friction and backlash damp much faster in practice)
SAME_BRANCH = 0.02      # two responses whose mean cycles differ by less than this are one
CARRY_SPAN = 0.03       # a machine file's response is a start within 3 % of its speed
CARRIED = "the machine file's response"  # the origin of that start begins so


@dataclass
class Branch:
    """One steady response at a speed: its start state, whether it repeats, and its cycles."""

    steady: SteadyState
    origin: str

    @property
    def x0(self) -> np.ndarray:
        return self.steady.x0

    @property
    def periodic(self) -> bool:
        return self.steady.periodic

    @property
    def change(self) -> float:
        return self.steady.change

    @property
    def mean_accel(self) -> np.ndarray:
        """Mean rocker acceleration over the recorded cycles, every step from t = 0."""
        return np.mean([c[:, C["ddgamma5"]] for c in self.steady.cycles], axis=0)

    @property
    def peaks(self) -> list[float]:
        """Peak |rocker acceleration| of each recorded cycle (rad/s^2)."""
        return [float(np.abs(c[:, C["ddgamma5"]]).max()) for c in self.steady.cycles]


def transient(m: Machine, rpm: float, x: np.ndarray | None = None, seconds: float = TRANSIENT_S,
              p: np.ndarray | None = None, tab: np.ndarray | None = None,
              spp: float = STEPS_PER_PERIOD) -> np.ndarray:
    """The cycle-start state after `seconds` of plain running from x (default: from rest)."""
    sim = make_sim(m, rpm, p, tab, steps_per_period=spp)
    n = round(sim.period / sim.dt)
    if x is not None:
        sim.set_state(np.asarray(x, dtype=float), 0.0)
    shift = shift_per_cycle()
    cycles = max(int(np.ceil(seconds / sim.period)), 20)
    x = sim.state()
    for _ in range(cycles):
        sim.set_state(x, 0.0)
        sim.run(n, 0)
        x = sim.state() - shift
    return x


FLANK_SHIFT = 2.5  # backlashes a belt's start is moved by to land on its other flank
FLANK = "flank: "  # the origin of a start flank_starts made begins so


def flank_starts(m: Machine, x: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Starts from the cycle-start state x with one coordinate moved by FLANK_SHIFT of a belt's
    backlash either way, nothing else: alpha1 by belt 1's (it stretches belts 1 and 2 the
    opposite ways), alpha2 by belt 2's (belt 2 and the cam contact), gamma4 with gamma5 by belt
    4's (belt 4 alone). A belt can run on either flank, and which one a machine settles on
    depends on how it was run up: at 396.4 rpm with an unbalance and a meshing error the
    plant's run-up settles with alpha1 two of belt 1's backlashes from where shooting from the
    rigid state and every transient put it, on a response 4 % apart (alpha1 moved by 2 or 3
    backlashes reaches it; by 1 it does not). With the rigid drive alpha1 and alpha2 are the
    drive's: only gamma4 is moved."""
    out = []
    moves = [("gamma4", m.g4, [3, 4])]
    if not m.rigid_drive:
        moves = [("alpha1", m.g1, [0]), ("alpha2", m.g2, [1]), *moves]
    for coord, gap, moved in moves:
        if gap <= 0.0:
            continue
        for sign in (-1.0, 1.0):
            y = np.array(x, dtype=float)
            y[moved] += sign * FLANK_SHIFT * gap
            out.append((f"{FLANK}{coord} moved {sign * FLANK_SHIFT:+g} backlashes", y))
    return out


def carried_start(m: Machine, rpm: float) -> tuple[str, np.ndarray] | None:
    """(origin, cycle-start state) of the response m's file carries nearest rpm, within
    CARRY_SPAN of the response's speed, its rates scaled to rpm. None where it carries none
    there. The state is a start, not a verdict: a machine whose effects or J2 were changed
    since continues from it, as a machine does, and a start that no longer repeats is passed
    over (carried_steady)."""
    near = [r for r in m.responses if rpm > 0.0 and abs(rpm - r.rpm) <= CARRY_SPAN * r.rpm]
    if not near:
        return None
    r = min(near, key=lambda r: abs(r.rpm - rpm))
    x = np.array(r.x0, dtype=float)
    x[5:] *= rpm / r.rpm
    return f"{CARRIED} at {r.rpm:.2f} rpm: {first_origin(r.origin) or 'no origin given'}", x


def first_origin(origin: str) -> str:
    """How a response was first reached, through any number of machine files that carried it
    (a close_loop started from one writes the start it was given back)."""
    while origin.startswith(CARRIED) and " rpm: " in origin:
        origin = origin.split(" rpm: ", 1)[1]
    return origin


def carried_steady(m: Machine, rpm: float, p: np.ndarray | None = None,
                   tab: np.ndarray | None = None) -> SteadyState | None:
    """The steady cycle from the response m's file carries near rpm, where it repeats."""
    start = carried_start(m, rpm)
    if start is None:
        return None
    ss = steady_state(m, rpm, p=p, tab=tab, x0=start[1])
    return ss if ss.periodic else None


def _at_speed(p: np.ndarray, rpm: float, m: Machine) -> np.ndarray:
    """Packed parameters at another speed: the drive's speed changes, and the friction law with
    it where that speed is on the other side of dynamics.creep_scale's line."""
    q = p.copy()
    q[d.OMEGA] = d.rpm_to_omega(rpm)
    q[d.VS] = d.creep_scale(m, rpm)
    return q


def _start_jobs(m: Machine, rpm: float, p, tab, seed: int, neighbours: tuple[float, ...],
                spp) -> list[Callable[[], Iterator[tuple[str, np.ndarray | None]]]]:
    """The starts, as independent jobs each yielding (origin, start state or None for shooting
    from rest): the run-up from rest and the states perturbed from it are one job. Listed in
    the order their branches are collected, whichever job finishes first."""
    def rigid():
        yield "shooting from the rigid state", None

    def from_rest():
        rest = transient(m, rpm, p=p, tab=tab, spp=spp)
        yield "run-up from rest", rest
        rng = np.random.default_rng(seed)
        for k, amp in enumerate((0.05, 0.3)):
            x = rest.copy()
            x[5:] *= 1.0 + amp * rng.standard_normal(5)
            yield f"perturbed {amp:.0%} ({k + 1})", transient(m, rpm, x, 20.0, p, tab, spp)
        x = rest.copy()
        x[6] *= 1.25  # the camshaft swinging hard: the wild side of a multistable speed
        yield "high amplitude", transient(m, rpm, x, 20.0, p, tab, spp)

    def continued(r: float):
        # the same machine, effects and all, at the neighbouring speed
        pr = None if p is None else _at_speed(p, r, m)
        x = steady_state(m, r, p=pr, tab=tab,
                         x0=transient(m, r, seconds=30.0, p=pr, tab=tab, spp=spp),
                         steps_per_period=spp).x0
        yield f"continued from {r:g} rpm", transient(m, rpm, x, 10.0, p, tab, spp)

    def file_says():
        start = carried_start(m, rpm)
        if start is not None:
            yield start

    return [file_says, rigid, from_rest, *(partial(continued, r) for r in neighbours if r > 0)]


def _solver(m: Machine, rpm: float, p, tab, check_cycles: int, spp: float, workers: int
            ) -> Callable[[list], list[Branch]]:
    """Solve start jobs (each yielding (origin, start state)) on `workers` threads (the kernels
    release the GIL), their branches in the jobs' order whichever finishes first."""
    def solve(job) -> list[Branch]:
        return [Branch(steady_state(m, rpm, p=p, tab=tab, x0=x, check_cycles=check_cycles,
                                    steps_per_period=spp), origin) for origin, x in job()]

    def solve_all(jobs) -> list[Branch]:
        if workers > 1:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                return [b for bs in pool.map(solve, jobs) for b in bs]
        return [b for j in jobs for b in solve(j)]

    return solve_all


def find_branches(m: Machine, rpm: float, p: np.ndarray | None = None,
                  tab: np.ndarray | None = None, seed: int = 0,
                  neighbours: tuple[float, ...] | None = None,
                  check_cycles: int = 6, spp: float = STEPS_PER_PERIOD,
                  workers: int = 1) -> list[Branch]:
    """The distinct steady responses of machine m at rpm, periodic ones first, then by change.

    spp: integration steps per period of the highest mode (integrate.STEPS_PER_PERIOD).
    workers: threads the starts are solved on; the branches and their order are the same for
    any number. Where none of those starts repeats, each belt is also started on its other
    flanks (flank_branches) from the best response they found, unless friction creeps (there a
    belt's place in its gap is the balance of creep, not the flank it was thrown on, and the
    flanks' solves cost a minute a speed)."""
    if neighbours is None:
        neighbours = (rpm - 15.0, rpm + 15.0)
    solve_all = _solver(m, rpm, p, tab, check_cycles, spp, workers)
    found = _distinct([], solve_all(_start_jobs(m, rpm, p, tab, seed, neighbours, spp)))
    creeps = (d.creep_scale(m, rpm) if p is None else p[d.VS]) > 0.0
    if found[0].periodic or creeps:
        return found
    # none repeats: the belts of the best response found, each on its other flanks
    return _distinct(found, solve_all(_flank_jobs(m, found[0].x0)))


def flank_branches(m: Machine, rpm: float, x: np.ndarray, p: np.ndarray | None = None,
                   tab: np.ndarray | None = None, check_cycles: int = 6,
                   spp: float = STEPS_PER_PERIOD, workers: int = 1) -> list[Branch]:
    """The distinct steady responses reached from the cycle-start state x with each belt on
    its other flanks (flank_starts), as find_branches orders them: another response of a
    machine one of whose is known (a fit's settled state)."""
    solve_all = _solver(m, rpm, p, tab, check_cycles, spp, workers)
    return _distinct([], solve_all(_flank_jobs(m, x)))


def _flank_jobs(m: Machine, x: np.ndarray) -> list[Callable[[], Iterator[tuple[str, np.ndarray]]]]:
    return [partial(iter, [start]) for start in flank_starts(m, x)]


def _distinct(found: list[Branch], new: list[Branch]) -> list[Branch]:
    """found with the responses of new that differ from every one in it, periodic first, then
    by change; a response reached twice keeps the solve that repeats (a shooting can stall a
    hair off a speed where another start converges onto the same cycle)."""
    found = list(found)
    for b in new:
        a = b.mean_accel
        same = [k for k, o in enumerate(found) if cycle_change(a, o.mean_accel) <= SAME_BRANCH]
        if not same:
            found.append(b)
        elif b.periodic and not found[same[0]].periodic:
            found[same[0]] = b
    found.sort(key=lambda b: (not b.periodic, b.change))
    return found
