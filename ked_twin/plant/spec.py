"""The plant's own reading of machine.yaml (MODEL.md's numbers): a typed PlantMachine.

Nothing here comes from the twin: the file is parsed again, into the plant's own dataclass.
SI units, angles in rad (cam law segment limits in degrees, as in the file).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

SEGMENT_TYPES = ("modified_trapezoid", "dwell")


def default_path() -> Path:
    """config/machine.yaml of the repository, else the installed share/ked_twin copy."""
    repo = Path(__file__).resolve().parents[2] / "config" / "machine.yaml"
    if repo.is_file():
        return repo
    return Path(sys.prefix) / "share" / "ked_twin" / "config" / "machine.yaml"


@dataclass(frozen=True)
class CamSegment:
    """One piece of the cam law beta2(alpha2): camshaft angles in deg, lifts in rad."""

    type: str
    from_deg: float
    to_deg: float
    lift_from: float
    lift_to: float


@dataclass(frozen=True)
class PlantMachine:
    """Every number of MODEL.md for one machine (kg m^2, N m/rad, s, rad, N m, m)."""

    J1: float
    J2: float
    J3: float
    J4: float
    J5: float
    k1: float
    k2: float
    k3_low: float
    k3_high: float
    k4: float
    k5: float
    q: float
    tau_b: float
    R_a: float
    g1: float
    g2: float
    g3: float
    g4: float
    Mfb1: float
    Mfb2: float
    Mfb4: float
    Mf1: float
    Mf2: float
    Mf3: float
    Mf4: float
    cam_law: tuple[CamSegment, ...]
    motor_reduction: float = 6.0

    def with_(self, **overrides: Any) -> PlantMachine:
        """A copy with some numbers changed (same names as the fields), checked."""
        known = {f.name for f in fields(self)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"PlantMachine: unknown parameter(s) {bad}")
        m = replace(self, **{k: (v if k == "cam_law" else float(v))
                             for k, v in overrides.items()})
        _check(m)
        return m


_POSITIVE = ("J1", "J2", "J3", "J4", "J5", "k1", "k2", "k3_low", "k3_high", "k4", "k5",
             "tau_b", "R_a")
_NON_NEGATIVE = ("q", "g1", "g2", "g3", "g4", "Mfb1", "Mfb2", "Mfb4", "Mf1", "Mf2", "Mf3", "Mf4")


def _check(m: PlantMachine) -> None:
    for k in _POSITIVE:
        v = getattr(m, k)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"PlantMachine.{k}: must be a finite number > 0, got {v!r}")
    for k in _NON_NEGATIVE:
        v = getattr(m, k)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"PlantMachine.{k}: must be a finite number >= 0, got {v!r}")
    segs = m.cam_law
    if not segs:
        raise ValueError("cam_law: no segments")
    end = 0.0
    for i, s in enumerate(segs):
        if s.type not in SEGMENT_TYPES:
            raise ValueError(f"cam_law[{i}]: type {s.type!r}, expected one of {SEGMENT_TYPES}")
        if abs(s.from_deg - end) > 1e-9 or not s.to_deg > s.from_deg:
            raise ValueError(f"cam_law[{i}]: segments must tile 0..360 deg in order")
        end = s.to_deg
    if abs(end - 360.0) > 1e-9:
        raise ValueError("cam_law: segments must end at 360 deg")
    for i in range(len(segs)):
        a, b = segs[i], segs[(i + 1) % len(segs)]
        if abs(a.lift_to - b.lift_from) > 1e-9:
            raise ValueError(f"cam_law[{i}]: lift {a.lift_to} does not meet the next "
                             f"segment's {b.lift_from}")


def _segment(raw: dict, i: int) -> CamSegment:
    try:
        typ = str(raw["type"])
        if typ == "dwell":
            lift = float(raw["lift"])
            return CamSegment(typ, float(raw["from_deg"]), float(raw["to_deg"]), lift, lift)
        return CamSegment(typ, float(raw["from_deg"]), float(raw["to_deg"]),
                          float(raw["lift_from"]), float(raw["lift_to"]))
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"cam_law[{i}]: {e}") from None


def from_dict(d: dict) -> PlantMachine:
    """A PlantMachine from the parsed machine.yaml mapping."""
    try:
        inert, stiff = d["inertia"], d["stiffness"]
        back, tf, cf = d["backlash"], d["traverse_friction"], d["coulomb_friction"]
        m = PlantMachine(
            J1=float(inert["J1"]), J2=float(inert["J2"]), J3=float(inert["J3"]),
            J4=float(inert["J4"]), J5=float(inert["J5"]),
            k1=float(stiff["k1"]), k2=float(stiff["k2"]), k3_low=float(stiff["k3_low"]),
            k3_high=float(stiff["k3_high"]), k4=float(stiff["k4"]), k5=float(stiff["k5"]),
            q=float(d["damping_q"]), tau_b=float(d["tau_b"]),
            R_a=float(d["accelerometer_radius"]),
            g1=float(back.get("g1", 0.0)), g2=float(back.get("g2", 0.0)),
            g3=float(back.get("g3", 0.0)), g4=float(back.get("g4", 0.0)),
            Mfb1=float(tf.get("Mfb1", 0.0)), Mfb2=float(tf.get("Mfb2", 0.0)),
            Mfb4=float(tf.get("Mfb4", 0.0)),
            Mf1=float(cf.get("Mf1", 0.0)), Mf2=float(cf.get("Mf2", 0.0)),
            Mf3=float(cf.get("Mf3", 0.0)), Mf4=float(cf.get("Mf4", 0.0)),
            cam_law=tuple(_segment(s, i) for i, s in enumerate(d["cam_law"])),
            motor_reduction=float(d.get("motor_reduction", 6.0)),
        )
    except (KeyError, TypeError) as e:
        raise ValueError(f"machine file: missing or malformed {e}") from None
    _check(m)
    return m


def load(path: str | Path | None = None, **overrides: Any) -> PlantMachine:
    """The machine of a machine.yaml (default: the repository's), with overrides applied.

    load(k5=12000.0, J2=0.2) is the nominal machine with those two numbers changed.
    """
    p = Path(path) if path is not None else default_path()
    with open(p, encoding="utf-8") as f:
        m = from_dict(yaml.safe_load(f))
    return m.with_(**overrides) if overrides else m
