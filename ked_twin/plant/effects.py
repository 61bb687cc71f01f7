"""The ten effects of EFFECTS.md, read by the plant: names, parameters, what each changes.

An effect is given as an object with `.name` and `.parameters` (a dict) or as a dict
{"name": ..., "parameters": {...}}; several at once as a list. Parameters are in
EFFECTS.md's units (rad, N m, deg, kg m^2, N m/rad). The last three change numbers of the
machine; sensor_gravity changes only the measurement; the others add rows to the kernel's
effect table (kernel.FX_*).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernel as K  # noqa: N812
from .spec import PlantMachine

PARAMETERS: dict[str, tuple[str, ...]] = {
    "cam_backlash": ("g3",),
    "input_speed_ripple": ("amplitude", "order", "phase"),
    "rocker_unbalance": ("torque", "phase"),
    "sensor_gravity": ("phase",),
    "process_load": ("torque", "from_deg", "to_deg"),
    "cam_profile_error": ("height", "center_deg", "width_deg"),
    "belt_meshing": ("amplitude", "teeth", "element"),
    "flywheel_change": ("J2",),
    "belt_stiffness_loss": ("k4",),
    "friction_increase": ("Mf2",),
}
NAMES = tuple(PARAMETERS)
GRAVITY = 9.81  # m/s^2
_MACHINE_PARAMETER = {"cam_backlash": "g3", "flywheel_change": "J2",
                      "belt_stiffness_loss": "k4", "friction_increase": "Mf2"}


@dataclass(frozen=True)
class PlantEffect:
    """One effect as the plant holds it: name and parameters (sorted (key, value) pairs)."""

    name: str
    items: tuple[tuple[str, float], ...]

    @property
    def parameters(self) -> dict[str, float]:
        return dict(self.items)


def _one(e: Any) -> PlantEffect:
    if isinstance(e, dict):
        name, params = e.get("name"), e.get("parameters", {})
    else:
        name, params = getattr(e, "name", None), getattr(e, "parameters", None)
    if name not in PARAMETERS:
        raise ValueError(f"effect: unknown name {name!r} (known: {', '.join(NAMES)})")
    if not isinstance(params, dict):
        raise ValueError(f"effect {name}: parameters must be a mapping")
    want = set(PARAMETERS[name])
    if set(params) != want:
        raise ValueError(f"effect {name}: parameters must be {sorted(want)}, "
                         f"got {sorted(params)}")
    out = {}
    for k, v in params.items():
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"effect {name}.{k}: not a number: {v!r}") from None
        if not math.isfinite(x):
            raise ValueError(f"effect {name}.{k}: must be finite, got {v!r}")
        out[k] = x
    for k in ("order", "teeth", "element"):
        if k in out and out[k] != round(out[k]):
            raise ValueError(f"effect {name}.{k}: must be an integer, got {out[k]}")
    if name == "belt_meshing" and out["element"] not in (1.0, 2.0, 4.0):
        raise ValueError("effect belt_meshing.element: must be 1, 2 or 4")
    if name == "cam_profile_error" and not out["width_deg"] > 0:
        raise ValueError("effect cam_profile_error.width_deg: must be > 0")
    return PlantEffect(name, tuple(sorted(out.items())))


def normalize(effects: Any) -> tuple[PlantEffect, ...]:
    """Effects given as None, one effect, or an iterable of effects -> PlantEffects."""
    if effects is None:
        return ()
    if isinstance(effects, dict) or hasattr(effects, "name"):
        effects = [effects]
    if not isinstance(effects, Iterable):
        raise ValueError(f"effects: expected a list of effects, got {effects!r}")
    out = tuple(_one(e) for e in effects)
    machine_names = [e.name for e in out if e.name in _MACHINE_PARAMETER]
    if len(set(machine_names)) != len(machine_names):
        raise ValueError(f"effects: a machine parameter set twice: {machine_names}")
    return out


@dataclass(frozen=True)
class Applied:
    """A machine with effects: the changed machine, kernel rows, sensor gravity phases."""

    machine: PlantMachine
    fx: np.ndarray                 # (n, 4) rows of kernel.FX_*
    gravity_phases: tuple[float, ...]


def apply(m: PlantMachine, effects: Any) -> Applied:
    """What the effects make of machine m."""
    effs = normalize(effects)
    changes: dict[str, float] = {}
    rows: list[list[float]] = []
    grav: list[float] = []
    for e in effs:
        p = e.parameters
        if e.name in _MACHINE_PARAMETER:
            changes[_MACHINE_PARAMETER[e.name]] = p[_MACHINE_PARAMETER[e.name]]
        elif e.name == "input_speed_ripple":
            rows.append([K.FX_RIPPLE, p["amplitude"], p["order"], p["phase"]])
        elif e.name == "rocker_unbalance":
            rows.append([K.FX_UNBALANCE, p["torque"], p["phase"], 0.0])
        elif e.name == "process_load":
            span = p["to_deg"] - p["from_deg"]
            span = span if 0.0 < span <= 360.0 else span % 360.0
            rows.append([K.FX_LOAD, p["torque"], math.radians(p["from_deg"] % 360.0),
                         math.radians(span)])
        elif e.name == "cam_profile_error":
            rows.append([K.FX_BUMP, p["height"], math.radians(p["center_deg"]),
                         math.radians(p["width_deg"])])
        elif e.name == "belt_meshing":
            rows.append([K.FX_MESH, p["element"], p["amplitude"], p["teeth"]])
        elif e.name == "sensor_gravity":
            grav.append(p["phase"])
    m2 = m.with_(**changes) if changes else m
    fx = np.array(rows, dtype=float).reshape(-1, 4)
    return Applied(m2, fx, tuple(grav))


def sensor(applied: Applied, gamma5: np.ndarray, ddgamma5: np.ndarray) -> np.ndarray:
    """Tangential acceleration at the accelerometer (m/s^2), gravity included if sensed."""
    a = applied.machine.R_a * np.asarray(ddgamma5, dtype=float)
    for ph in applied.gravity_phases:
        a = a + GRAVITY * np.cos(np.asarray(gamma5) + ph)
    return a
