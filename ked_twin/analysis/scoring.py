"""Scoring a close_loop report against a labelled key: what was recorded, what was found.

The rules of the closed loop's acceptance: the set of effects named equals the key's; each
parameter within 10 % (angles within 10 degrees; the drifts J2, k4, Mf2 as their change from
the nominal machine; integers exactly); error_after at most 0.02 NRMSE, or 1.5x the recording's
cycle-to-cycle spread where that is larger.
"""

from __future__ import annotations

import math
from typing import Any

from ..model.effects import DRIFTS, SPECS
from ..model.machine import Machine

REL_TOL = 0.10
ANGLE_TOL_DEG = 10.0
ERROR_TOL = 0.02


def param_error(name: str, pname: str, true: float, found: float, m: Machine) -> tuple[bool, str]:
    """(within tolerance, how far off as text) for one parameter of one effect."""
    spec = SPECS[name].param(pname)
    if spec.integer:
        return abs(found - true) < 1e-9, f"{found:g} vs {true:g}"
    if spec.angle:
        scale = 1.0 if pname.endswith("_deg") else 180.0 / math.pi
        d = abs((found - true) * scale + 180.0) % 360.0 - 180.0
        return abs(d) <= ANGLE_TOL_DEG, f"{abs(d):.1f} deg off"
    ref = true - getattr(m, pname) if DRIFTS.get(name) == pname and pname != "g3" else true
    rel = abs(found - true) / max(abs(ref), 1e-300)
    return rel <= REL_TOL, f"{100 * rel:.1f} %"


def off_by_uncertainty(name: str, pname: str, true: float, found: float, u: float) -> float:
    """How many of the reported standard uncertainties u the found value is off the truth
    (angles the short way round; nan where nothing was reported, an integer's 0)."""
    spec = SPECS[name].param(pname)
    if spec.integer or not u > 0.0:
        return math.nan
    d = found - true
    if spec.angle:
        turn = 360.0 if pname.endswith("_deg") else 2.0 * math.pi
        d = (d + 0.5 * turn) % turn - 0.5 * turn
    return abs(d) / u


def worst_off_in_u(truths: dict[str, dict[str, float]], effects: list[dict[str, Any]]) -> float:
    """The parameter furthest off the truth in its own reported uncertainty, over the true
    effects that the report's `effects` (each with its "uncertainty") hold; nan if none has one."""
    found = {e["name"]: e for e in effects}
    offs = [off_by_uncertainty(name, k, float(v), float(found[name]["parameters"].get(k, math.nan)),
                               float((found[name].get("uncertainty") or {}).get(k, math.nan)))
            for name, truth in truths.items() if name in found for k, v in truth.items()]
    return max((z for z in offs if not math.isnan(z)), default=math.nan)


def score(report: dict[str, Any], key: dict[str, Any], m: Machine) -> dict[str, Any]:
    """The verdict on one report: named, parameters, error, and an overall pass."""
    want = {e["name"]: e["parameters"] for e in key.get("effects", [])}
    got = {e["name"]: e["parameters"] for e in report.get("effects", [])}
    named = set(want) == set(got)
    params_ok, details = True, []
    for name, truth in want.items():
        if name not in got:
            continue
        for k, v in truth.items():
            ok, how = param_error(name, k, float(v), float(got[name].get(k, math.nan)), m)
            params_ok &= ok
            details.append(f"{name}.{k} {how}")
    spread = max(report.get("cycle_to_cycle_spread") or [0.0])
    err = report["error_after"]["nrmse"]
    err_ok = err <= max(ERROR_TOL, 1.5 * spread)
    return {"named": named, "parameters": params_ok, "error": err_ok,
            "pass": named and params_ok and err_ok, "details": details,
            "worst_off_in_u": worst_off_in_u(want, report.get("effects", [])),
            "found": sorted(got), "expected": sorted(want), "error_after": err,
            "error_before": report["error_before"]["nrmse"]}
