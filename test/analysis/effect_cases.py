"""Seeded draws of every effect of EFFECTS.md, at sizes a recording shows above its noise."""

import math
from collections.abc import Sequence

import numpy as np

from ked_twin.model.effects import SPECS, Effect
from ked_twin.model.integrate import steady_state
from ked_twin.model.machine import nominal


def draw(name: str, rng: np.random.Generator) -> Effect:
    u = rng.uniform
    sign = rng.choice([-1.0, 1.0])
    p = {
        "cam_backlash": lambda: {"g3": u(8e-4, 3e-3)},
        # below the belt resonances (orders 1-4): above them the belts filter a ripple away
        "input_speed_ripple": lambda: {"amplitude": u(4e-3, 1.2e-2),
                                       "order": int(rng.integers(1, 4)),
                                       "phase": u(0, 2 * math.pi)},
        "rocker_unbalance": lambda: {"torque": u(0.6, 2.0), "phase": u(0, 2 * math.pi)},
        "sensor_gravity": lambda: {"phase": u(0, 2 * math.pi)},
        "process_load": lambda: (lambda a: {"torque": u(1.0, 3.0), "from_deg": a,
                                            "to_deg": (a + u(30, 90)) % 360})(u(0, 300)),
        "cam_profile_error": lambda: {"height": sign * u(6e-4, 2e-3), "center_deg": u(0, 360),
                                      "width_deg": u(8, 30)},
        # on the follower -> rocker belt: on belts 1 and 2, J1 and J2 filter a meshing error of
        # 10+ teeth per turn below the noise (the fit still tries all three elements)
        "belt_meshing": lambda: {"amplitude": u(4e-4, 1e-3), "teeth": int(rng.integers(15, 46)),
                                 "element": 4},
        "flywheel_change": lambda: {"J2": 0.0922 * rng.choice([u(0.5, 0.75), u(1.4, 2.5)])},
        "belt_stiffness_loss": lambda: {"k4": u(1500.0, 3300.0)},
        "friction_increase": lambda: {"Mf2": u(2.0, 4.0)},
    }[name]()
    return Effect(name, p)


def speed_range(name: str) -> tuple[float, float]:
    """Where the effect can be judged cycle by cycle. Gravity's 9.81 m/s^2 is under 1.5 % of the
    rocker's acceleration above 260 rpm, below the twin's floor against the plant (~0.5-1 %);
    from about 270 rpm the cam-backlash impacts make consecutive cycles differ by tens of percent
    (the paper's Fig. 9 shows one cycle of it), so no cycle repeats to compare with."""
    return {"sensor_gravity": (120.0, 260.0), "cam_backlash": (120.0, 260.0)}.get(
        name, (120.0, 420.0))


def repeating_speed(rng: np.random.Generator, lo: float = 120.0, hi: float = 420.0) -> float:
    """A speed in [lo, hi] where the nominal machine repeats its cycle, and still does 5 rpm either
    side (EFFECTS.md: identification is judged where the cycle repeats; next to a rattling band
    an effect can flip the machine onto another branch)."""
    m = nominal()
    while True:
        rpm = float(rng.uniform(lo, hi))
        if all(_repeats(m, r) for r in (rpm, rpm - 5.0, rpm + 5.0)):
            return rpm


def observable(effect: Effect, rpm: float, min_nrmse: float = 0.03) -> bool:
    """Whether the plant (not the twin under test) shows the effect: its noise-free cycle with
    the effect repeats and differs from its nominal one by min_nrmse. An effect a recording does
    not show cannot be identified (close_loop then says none); a ripple on a belt mode can
    rattle the machine off any repeating cycle, and then no cycle is there to fit."""
    from ked_twin.plant.plant import steady_cycle

    a = steady_cycle(rpm, (), n=720).a_t
    sc = steady_cycle(rpm, (effect,), n=720)
    nrmse = float(np.sqrt(np.mean((a - sc.a_t) ** 2)) / np.sqrt(np.mean(a**2)))
    return sc.converged and nrmse >= min_nrmse


def draw_case(name: str, rng: np.random.Generator) -> tuple[Effect, float]:
    """An effect of EFFECTS.md and a repeating speed where a recording shows it."""
    while True:
        effect = draw(name, rng)
        rpm = repeating_speed(rng, *speed_range(name))
        if observable(effect, rpm):
            return effect, rpm


def _repeats(m, rpm: float) -> bool:
    ss = steady_state(m, rpm, check_cycles=10)
    return ss.periodic and ss.change < 5e-3


def parameters_off(true: Effect, found: dict, rel: float = 0.25, deg: float = 15.0) -> list[str]:
    """Every parameter of a fitted effect against the truth: integers exactly, angles within
    deg degrees, the rest within rel (drifts as their change from nominal). [] when all hold."""
    from ked_twin.analysis.scoring import param_error

    m = nominal()
    off = []
    for k, v in true.parameters.items():
        got = float(found["parameters"].get(k, math.nan))
        ok, how = param_error(true.name, k, float(v), got, m)
        if not ok:  # param_error's own tolerances are the shared recordings' (10 %, 10 deg)
            spec = SPECS[true.name].param(k)
            if spec.integer:
                off.append(f"{k} {how}")
            elif spec.angle:
                scale = 1.0 if k.endswith("_deg") else 180.0 / math.pi
                if abs(((got - v) * scale + 180.0) % 360.0 - 180.0) > deg:
                    off.append(f"{k} {how}")
            elif float(how.rstrip(" %")) > 100 * rel:
                off.append(f"{k} {how}")
    return off


# wear that comes together on a real machine: a play and what rattles it, a tired belt and
# the product's load, a worn cam and its friction, a belt tooth and an unbalance
PAIRS = (("cam_backlash", "rocker_unbalance"), ("belt_stiffness_loss", "process_load"),
         ("cam_profile_error", "friction_increase"), ("belt_meshing", "rocker_unbalance"))


def draw_pair(k: int, rng: np.random.Generator, pairs: Sequence[tuple[str, str]] = PAIRS
              ) -> tuple[tuple[Effect, Effect], float]:
    """Pair k of pairs (PAIRS), drawn like single cases, at a repeating speed both can be
    judged at, where the plant with both still repeats and shows each of the two on top of
    the other."""
    a, b = pairs[k % len(pairs)]
    lo = max(speed_range(a)[0], speed_range(b)[0])
    hi = min(speed_range(a)[1], speed_range(b)[1])
    while True:
        ea, eb = draw(a, rng), draw(b, rng)
        rpm = repeating_speed(rng, lo, hi)
        if _shows_both(ea, eb, rpm):
            return (ea, eb), rpm


def _shows_both(ea: Effect, eb: Effect, rpm: float, min_nrmse: float = 0.03) -> bool:
    from ked_twin.plant.plant import steady_cycle

    sc = steady_cycle(rpm, (ea, eb), n=720)
    if not sc.converged:  # the pair rattles the machine off any repeating cycle
        return False
    both = sc.a_t
    for one in (ea, eb):
        c = steady_cycle(rpm, (one,), n=720).a_t
        if float(np.sqrt(np.mean((both - c) ** 2)) / np.sqrt(np.mean(both**2))) < min_nrmse:
            return False
    return True
