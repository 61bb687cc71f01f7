"""The effects of EFFECTS.md: their parameters, and how each changes the model.

An effect changes the machine (a drifted parameter), the packed parameter vector (a hook of
dynamics.py), the cam table, or the measurement; never the integrator. Units as EFFECTS.md:
angles in rad unless the name says deg, torques in N m, inertias in kg m^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import dynamics as d
from .machine import ConfigError, Machine

GRAVITY = 9.81  # m/s^2
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Param:
    """One parameter of an effect: name, unit, a sane range for fitting and drawing."""

    name: str
    unit: str
    lo: float
    hi: float
    integer: bool = False
    angle: bool = False  # a phase: periodic, not bounded

    @property
    def on_cam(self) -> bool:
        """A place or a width on the cam (deg: a load's edge, a profile's centre or width, where
        the tachometer fires), not a size or a phase."""
        return self.unit == "deg"


@dataclass(frozen=True)
class EffectSpec:
    name: str
    params: tuple[Param, ...]
    doc: str

    def param(self, name: str) -> Param:
        """The declared parameter `name`."""
        return next(p for p in self.params if p.name == name)


SPECS: dict[str, EffectSpec] = {s.name: s for s in (
    EffectSpec("cam_backlash", (Param("g3", "rad", 0.0, 6e-3),),
               "a dead zone of width g3 in element 3, no friction inside"),
    EffectSpec("input_speed_ripple", (Param("amplitude", "rad", 0.0, 2e-2),
                                      Param("order", "-", 1, 12, integer=True),
                                      Param("phase", "rad", 0.0, TWO_PI, angle=True)),
               "alpha0 = Omega*t + amplitude*sin(order*Omega*t + phase)"),
    EffectSpec("rocker_unbalance", (Param("torque", "N m", 0.0, 5.0),
                                    Param("phase", "rad", 0.0, TWO_PI, angle=True)),
               "-torque*sin(gamma5 + phase) on J5"),
    EffectSpec("sensor_gravity", (Param("phase", "rad", 0.0, TWO_PI, angle=True),),
               "a_t = R_a*ddgamma5 + 9.81*cos(gamma5 + phase)"),
    EffectSpec("process_load", (Param("torque", "N m", 0.0, 10.0),
                                Param("from_deg", "deg", 0.0, 360.0, angle=True),
                                Param("to_deg", "deg", 0.0, 360.0, angle=True)),
               "-torque*sign(dgamma5) on J5 inside a camshaft-angle window"),
    EffectSpec("cam_profile_error", (Param("height", "rad", -5e-3, 5e-3),
                                     Param("center_deg", "deg", 0.0, 360.0, angle=True),
                                     Param("width_deg", "deg", 2.0, 60.0)),
               "B gains height*(1 + cos(2*pi*(alpha2 - center)/width))/2 inside the window"),
    # a negative amplitude is the same error half a tooth on
    EffectSpec("belt_meshing", (Param("amplitude", "rad", -2e-3, 2e-3),
                                Param("teeth", "-", 8, 80, integer=True),
                                Param("element", "-", 1, 4, integer=True)),
               "delta_i gains amplitude*sin(teeth * angle of its driving pulley)"),
    EffectSpec("flywheel_change", (Param("J2", "kg m^2", 0.03, 0.45),), "J2 differs from nominal"),
    EffectSpec("belt_stiffness_loss", (Param("k4", "N m/rad", 300.0, 6000.0),),
               "the follower -> rocker belt has lost tension"),
    EffectSpec("friction_increase", (Param("Mf2", "N m", 0.0, 6.0),),
               "camshaft bearing or seal friction has grown"),
    # not an effect of the machine: a nuisance of every fit, the tachometer's mounting
    EffectSpec("tacho_offset", (Param("deg", "deg", -5.0, 5.0),),
               "the pulse fires deg of cam angle further than the analysis assumed"),
)}
NUISANCE = ("tacho_offset",)
NAMES = tuple(n for n in SPECS if n not in NUISANCE)
# effects placed on the cycle (a window, a centre, a tooth count, an order): their fits search
# it globally, 100-700 model runs against 20-170 for a size with or without a phase
POSITIONAL = ("process_load", "cam_profile_error", "belt_meshing", "input_speed_ripple")


@dataclass(frozen=True)
class Effect:
    """One named effect of EFFECTS.md with its parameters, validated on creation."""

    name: str
    parameters: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        spec = SPECS.get(self.name)
        if spec is None:
            raise ConfigError(f"effect: unknown name {self.name!r} (known: {', '.join(NAMES)})")
        want = {p.name for p in spec.params}
        if set(self.parameters) != want:
            raise ConfigError(f"effect {self.name}: parameters must be {sorted(want)}, "
                              f"got {sorted(self.parameters)}")
        for k, v in self.parameters.items():
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"effect {self.name}.{k}: must be a finite number, got {v!r}")
        if self.name == "belt_meshing" and int(self.parameters["element"]) not in (1, 2, 4):
            raise ConfigError("effect belt_meshing.element: must be 1, 2 or 4")

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "parameters": dict(self.parameters)}


Effects = tuple[Effect, ...]
MEASUREMENT = ("sensor_gravity", "tacho_offset")  # what the sensors read, not the motion
DRIFTS = {"flywheel_change": "J2", "belt_stiffness_loss": "k4", "friction_increase": "Mf2",
          "cam_backlash": "g3"}  # effects that are a parameter of the machine itself


def motion_of(effects: Effects) -> Effects:
    """The effects that change the motion: effects without what only the sensors read."""
    return tuple(e for e in effects if e.name not in MEASUREMENT)


def as_effects(x: Effect | Effects | list[Effect] | None) -> Effects:
    """None, one Effect or a sequence of them, as a tuple."""
    if x is None:
        return ()
    if isinstance(x, Effect):
        return (x,)
    return tuple(x)


def bounds(name: str) -> dict[str, tuple[float, float]]:
    """The fitting range of each parameter of an effect (written once, in SPECS)."""
    return {p.name: (p.lo, p.hi) for p in SPECS[name].params}


def _effect_from_raw(raw: Any, where: str) -> Effect:
    if not isinstance(raw, dict) or "name" not in raw:
        raise ConfigError(f"{where}: expected a mapping with name and parameters")
    params = raw.get("parameters") or {}
    if not isinstance(params, dict):
        raise ConfigError(f"{where}.parameters: expected a mapping")
    return Effect(str(raw["name"]), dict(params))


def from_machine(m: Machine) -> Effects:
    """The effects a machine file carries (close_loop's augmented machine), validated.

    `effects:` (a list, schema 2) or the older single `effect:`."""
    out: list[Effect] = []
    if m.extra.get("effect") is not None:
        out.append(_effect_from_raw(m.extra["effect"], "effect"))
    raw = m.extra.get("effects") or []
    if not isinstance(raw, list):
        raise ConfigError("effects: expected a list")
    out += [_effect_from_raw(r, f"effects[{i}]") for i, r in enumerate(raw)]
    names = [e.name for e in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"effects: each effect at most once, got {names}")
    return tuple(out)


def machine_with_effects(m: Machine, effects: Effect | Effects | None) -> Machine:
    """m with the effects recorded in it (and its drifted parameters set), for a machine file."""
    effs = tuple(e for e in from_machine(m) if e.name not in {x.name for x in
                                                             as_effects(effects)})
    effs += as_effects(effects)
    if not effs:
        return m
    drifted, _, _ = apply(m, 160.0, effs)
    extra = {k: v for k, v in m.extra.items() if k not in ("effect", "effects")}
    return drifted.with_(extra={**extra, "effects": [e.to_dict() for e in effs]})



def cam_bump_nodes(nodes: np.ndarray, height: float, center_deg: float,
                   width_deg: float) -> np.ndarray:
    """Table nodes (B, tau_c, dtau_c) with the raised-cosine profile error added."""
    n = nodes.shape[0]
    a = np.arange(n) * (TWO_PI / n)
    c, w = math.radians(center_deg), math.radians(width_deg)
    x = np.mod(a - c + w / 2, TWO_PI) - w / 2  # angle from the bump centre, in (-pi, pi]
    inside = np.abs(x) < w / 2
    k = TWO_PI / w
    out = nodes.copy()
    out[inside, 0] += height * (1 - np.cos(k * (x[inside] + w / 2))) / 2
    out[inside, 1] += height * k * np.sin(k * (x[inside] + w / 2)) / 2
    out[inside, 2] += height * k * k * np.cos(k * (x[inside] + w / 2)) / 2
    return out


def apply(m: Machine, rpm: float,
          effects: Effect | Effects | None) -> tuple[Machine, np.ndarray, np.ndarray]:
    """(machine, packed parameters, cam table nodes) of machine m at rpm with the effects.

    Drifted parameters change the machine, the others a hook or the cam table; each hook is
    one slot, so an effect named twice keeps the later one.
    """
    effs = as_effects(effects)
    for eff in effs:
        e, name = eff.parameters, eff.name
        if name == "cam_backlash":
            m = m.with_(g3=max(float(e["g3"]), 0.0))
        elif name == "flywheel_change":
            m = m.with_(J2=float(e["J2"]))
        elif name == "belt_stiffness_loss":
            m = m.with_(k4=float(e["k4"]))
        elif name == "friction_increase":
            m = m.with_(Mf2=max(float(e["Mf2"]), 0.0))
    p = d.pack(m, rpm)
    nodes = m.cam_law.table()
    for eff in effs:
        e, name = eff.parameters, eff.name
        if name == "input_speed_ripple":
            p[d.RIP_A], p[d.RIP_N], p[d.RIP_PH] = e["amplitude"], round(e["order"]), e["phase"]
        elif name == "rocker_unbalance":
            p[d.UNB_T], p[d.UNB_PH] = e["torque"], e["phase"]
        elif name == "process_load":
            p[d.PL_T] = max(float(e["torque"]), 0.0)
            if abs(e["to_deg"] - e["from_deg"]) >= 360.0:  # the whole revolution
                p[d.PL_FROM], p[d.PL_TO] = 0.0, TWO_PI
            else:
                p[d.PL_FROM] = math.radians(e["from_deg"] % 360.0)
                p[d.PL_TO] = math.radians(e["to_deg"] % 360.0)
        elif name == "cam_profile_error":
            nodes = cam_bump_nodes(nodes, e["height"], e["center_deg"], max(e["width_deg"], 0.5))
        elif name == "belt_meshing":
            p[d.TE_A], p[d.TE_N] = e["amplitude"], round(e["teeth"])
            p[d.TE_EL] = round(e["element"])
    return m, p, nodes


def measure(effects: Effect | Effects | None, gamma5: np.ndarray, ddgamma5: np.ndarray,
            R_a: float) -> np.ndarray:
    """Tangential acceleration a_t (m/s^2) the accelerometer reports."""
    a_t = R_a * np.asarray(ddgamma5)
    for e in as_effects(effects):
        if e.name == "sensor_gravity":
            a_t = a_t + GRAVITY * np.cos(np.asarray(gamma5) + e.parameters["phase"])
    return a_t
