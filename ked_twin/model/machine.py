"""Machine: the typed, validated configuration of the 5-DOF model (MODEL.md symbols).

SI units, angles in rad. The YAML layout is that of config/machine.yaml; `load_machine`
parses it once and every error names the field it is about.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from .cam_law import SEGMENT_TYPES, CamLaw, Segment


def _default_config() -> Path:
    """config/machine.yaml of the source tree, else share/ked_twin/config of an install."""
    here = Path(__file__).resolve()
    found = [here.parents[2] / "config" / "machine.yaml"]
    if len(here.parents) > 5:  # <prefix>/lib/pythonX.Y/site-packages/ked_twin/model/
        found.append(here.parents[5] / "share" / "ked_twin" / "config" / "machine.yaml")
    found.append(Path(sys.prefix) / "share" / "ked_twin" / "config" / "machine.yaml")
    return next((f for f in found if f.is_file()), found[0])


DEFAULT_CONFIG = _default_config()


class ConfigError(ValueError):
    """A machine configuration that cannot be used; the message names the field."""


STATE_SIZE = 10  # alpha1, alpha2, gamma3, gamma4, gamma5 and their rates (integrate's state)


@dataclass(frozen=True)
class Response:
    """A steady response the machine was found running on: its cycle-start state at a speed.

    At speeds with more than one steady response, which one a twin lands on depends on where
    it starts; close_loop writes the one the recording showed, and the twin (comparator, sim,
    the next close_loop) starts there. rpm; x0 in integrate's state order (rad, rad/s)."""

    rpm: float
    x0: tuple[float, ...]
    origin: str = ""

    def __post_init__(self) -> None:  # plain floats: what the YAML writes and reads back
        object.__setattr__(self, "rpm", float(self.rpm))
        object.__setattr__(self, "x0", tuple(float(v) for v in self.x0))

    def to_dict(self) -> dict[str, Any]:
        return {"rpm": self.rpm, "origin": self.origin, "x0": list(self.x0)}


@dataclass(frozen=True)
class Machine:
    """The nominal machine (and its variants): inertias kg m^2, stiffnesses N m/rad, torques N m."""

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
    motor_reduction: float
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
    cam_law: CamLaw
    operating_speeds_rpm: tuple[float, ...] = (160.0, 400.0)
    rigid_drive: bool = False  # the paper's 3-DOF variant: camshaft at exactly nominal speed
    extra: dict[str, Any] = field(default_factory=dict, compare=False)
    responses: tuple[Response, ...] = field(default=(), compare=False)

    def with_(self, **changes: Any) -> Machine:
        """A copy with some fields changed, validated again."""
        m = replace(self, **changes)
        _check_positive(m)
        return m

    def to_dict(self) -> dict[str, Any]:
        """The YAML layout of this machine (inverse of `machine_from_dict`)."""
        d = asdict(self)
        return {
            "inertia": {f"J{i}": d[f"J{i}"] for i in range(1, 6)},
            "stiffness": {k: d[k] for k in ("k1", "k2", "k3_low", "k3_high", "k4", "k5")},
            "damping_q": self.q,
            "tau_b": self.tau_b,
            "motor_reduction": self.motor_reduction,
            "accelerometer_radius": self.R_a,
            "backlash": {k: d[k] for k in ("g1", "g2", "g3", "g4")},
            "traverse_friction": {k: d[k] for k in ("Mfb1", "Mfb2", "Mfb4")},
            "coulomb_friction": {k: d[k] for k in ("Mf1", "Mf2", "Mf3", "Mf4")},
            "cam_law": [_segment_dict(s) for s in self.cam_law.segments],
            "operating_speeds_rpm": list(self.operating_speeds_rpm),
            **({"rigid_drive": True} if self.rigid_drive else {}),
            **({"effect": self.extra["effect"]} if "effect" in self.extra else {}),
            **({"effects": self.extra["effects"]} if self.extra.get("effects") else {}),
            **({"responses": [r.to_dict() for r in self.responses]} if self.responses else {}),
        }


def _segment_dict(s: Segment) -> dict[str, Any]:
    if s.type == "dwell":
        return {"type": "dwell", "from_deg": s.from_deg, "to_deg": s.to_deg, "lift": s.lift_from}
    return {"type": s.type, "from_deg": s.from_deg, "to_deg": s.to_deg,
            "lift_from": s.lift_from, "lift_to": s.lift_to}


def _num(d: dict, key: str, where: str) -> float:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(d).__name__}")
    if key not in d:
        raise ConfigError(f"{where}.{key}: missing")
    return _number(d[key], f"{where}.{key}")


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{where}: must be finite, got {v}")
    return v


_POSITIVE = ("J1", "J2", "J3", "J4", "J5", "k1", "k2", "k3_low", "k3_high", "k4", "k5",
             "tau_b", "motor_reduction", "R_a")
_NON_NEGATIVE = ("q", "g1", "g2", "g3", "g4", "Mfb1", "Mfb2", "Mfb4", "Mf1", "Mf2", "Mf3", "Mf4")


def _check_positive(m: Machine) -> None:
    for k in _POSITIVE:
        v = getattr(m, k)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{k}: must be > 0, got {v}")
    for k in _NON_NEGATIVE:
        v = getattr(m, k)
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"{k}: must be >= 0, got {v}")


def parse_cam_law(raw: Any) -> CamLaw:
    """Segments -> CamLaw; they must tile 0..360 deg and the lift must not jump."""
    if not isinstance(raw, list) or not raw:
        raise ConfigError("cam_law: expected a non-empty list of segments")
    segs = []
    for i, s in enumerate(raw):
        where = f"cam_law[{i}]"
        if not isinstance(s, dict):
            raise ConfigError(f"{where}: expected a mapping")
        typ = s.get("type")
        if typ not in SEGMENT_TYPES:
            raise ConfigError(f"{where}.type: unknown segment type {typ!r} "
                              f"(known: {', '.join(SEGMENT_TYPES)})")
        a, b = _num(s, "from_deg", where), _num(s, "to_deg", where)
        if not b > a:
            raise ConfigError(f"{where}: to_deg ({b}) must exceed from_deg ({a})")
        if typ == "dwell":
            lift0 = lift1 = _num(s, "lift", where)
        else:
            lift0, lift1 = _num(s, "lift_from", where), _num(s, "lift_to", where)
        segs.append(Segment(typ, a, b, lift0, lift1))
    if abs(segs[0].from_deg) > 1e-9:
        raise ConfigError(f"cam_law[0].from_deg: the segments must start at 0 deg, "
                          f"got {segs[0].from_deg}")
    if abs(segs[-1].to_deg - 360.0) > 1e-9:
        raise ConfigError(f"cam_law[{len(segs) - 1}].to_deg: the segments must end at 360 deg, "
                          f"got {segs[-1].to_deg}")
    for i in range(1, len(segs)):
        p, s = segs[i - 1], segs[i]
        if abs(s.from_deg - p.to_deg) > 1e-9:
            raise ConfigError(f"cam_law[{i}].from_deg: {s.from_deg} does not follow the previous "
                              f"segment's to_deg {p.to_deg} (segments must tile 0..360 deg)")
        if abs(s.lift_from - p.lift_to) > 1e-9:
            raise ConfigError(f"cam_law[{i}]: lift jumps from {p.lift_to} to {s.lift_from}")
    if abs(segs[0].lift_from - segs[-1].lift_to) > 1e-9:
        raise ConfigError(f"cam_law: lift jumps across 360 deg, from {segs[-1].lift_to} "
                          f"to {segs[0].lift_from}")
    return CamLaw(tuple(segs))


def parse_responses(raw: Any) -> tuple[Response, ...]:
    """`responses:` of a machine file -> Responses (absent or null: none)."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError("responses: expected a list")
    out = []
    for i, r in enumerate(raw):
        where = f"responses[{i}]"
        rpm = _num(r, "rpm", where)
        if rpm <= 0:
            raise ConfigError(f"{where}.rpm: must be > 0, got {rpm}")
        x0 = r.get("x0")
        if not isinstance(x0, list) or len(x0) != STATE_SIZE:
            raise ConfigError(f"{where}.x0: expected a list of {STATE_SIZE} numbers")
        xs = tuple(_number(v, f"{where}.x0[{k}]") for k, v in enumerate(x0))
        origin = r.get("origin", "")
        if not isinstance(origin, str):
            raise ConfigError(f"{where}.origin: expected text, got {origin!r}")
        out.append(Response(rpm, xs, origin))
    return tuple(out)


def machine_from_dict(d: Any) -> Machine:
    """Parse the YAML layout of config/machine.yaml into a validated Machine."""
    if not isinstance(d, dict):
        raise ConfigError("machine: expected a mapping at the top level")
    for sec in ("inertia", "stiffness", "backlash", "traverse_friction", "coulomb_friction"):
        if sec not in d:
            raise ConfigError(f"{sec}: missing")
    I, K = d["inertia"], d["stiffness"]
    bl, tf, cf = d["backlash"], d["traverse_friction"], d["coulomb_friction"]
    speeds = d.get("operating_speeds_rpm", [160.0, 400.0])
    if not isinstance(speeds, list) or not all(isinstance(s, (int, float)) for s in speeds):
        raise ConfigError("operating_speeds_rpm: expected a list of numbers")
    m = Machine(
        **{f"J{i}": _num(I, f"J{i}", "inertia") for i in range(1, 6)},
        **{k: _num(K, k, "stiffness") for k in ("k1", "k2", "k3_low", "k3_high", "k4", "k5")},
        q=_num(d, "damping_q", "machine"),
        tau_b=_num(d, "tau_b", "machine"),
        motor_reduction=_num(d, "motor_reduction", "machine"),
        R_a=_num(d, "accelerometer_radius", "machine"),
        g1=_num(bl, "g1", "backlash"), g2=_num(bl, "g2", "backlash"),
        g3=float(_num(bl, "g3", "backlash")) if "g3" in bl else 0.0,
        g4=_num(bl, "g4", "backlash"),
        **{k: _num(tf, k, "traverse_friction") for k in ("Mfb1", "Mfb2", "Mfb4")},
        **{k: _num(cf, k, "coulomb_friction") for k in ("Mf1", "Mf2", "Mf3", "Mf4")},
        cam_law=parse_cam_law(d.get("cam_law")),
        operating_speeds_rpm=tuple(float(s) for s in speeds),
        rigid_drive=bool(d.get("rigid_drive", False)),
        extra={k: d[k] for k in ("effect", "effects") if d.get(k) is not None},
        responses=parse_responses(d.get("responses")),
    )
    _check_positive(m)
    from .effects import from_machine  # the effects a file carries are validated with it

    from_machine(m)
    return m


def load_machine(path: str | Path | None = None) -> Machine:
    """Read and validate a machine YAML (default: the nominal machine in config/)."""
    p = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"{p}: cannot read ({e.strerror or e})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML ({e})") from None
    return machine_from_dict(raw)


def nominal() -> Machine:
    """The nominal machine of config/machine.yaml."""
    return load_machine(DEFAULT_CONFIG)
