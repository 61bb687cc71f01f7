"""The close_loop report: INTERFACE.md's JSON (schema 2), the augmented machine, the figures."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

from ..model.branches import first_origin
from ..model.effects import NUISANCE, machine_with_effects
from ..model.machine import Machine, Response
from .evaluation import Evaluator
from .pipeline import Analysis, analyse, errors
from .recording import Recording
from .residual import describe, signature
from .selection import Candidate, pooled
from .signals import amplitude_spectrum_db

SCHEMA = "ked_twin.close_loop/2"
SELECTION = ("forward selection on held-out cycles: an effect is added only if, on select "
             "cycles, it removes >= 50 % of the current model's mean-square error above the "
             "floor (measured cycle-to-cycle spread and the twin's own floor); error_after is "
             "on evaluated cycles, used for neither fitting nor choosing")


def with_effects(ev: Evaluator) -> list[dict]:
    """The other steady responses the effects' models were solved on (selection.other_branch,
    every set moved during the selection): each set of effect kinds with the start it came
    from; [] where they continue the branch."""
    return [{"effects": sorted(k), "used": origin} for k, (_, _, origin) in ev.rebranched.items()]


def _residual(a: Analysis) -> dict:
    e = a.experiments[0]
    res = e.fit_mean - e.ev.nominal
    return signature(res, e.fit_mean, e.rpm, e.ev.alpha2, e.ev.gamma5,
                     e.ev.column((), "dgamma5"))


def report_dict(sources: list[str], a: Analysis) -> dict:
    """The JSON report of INTERFACE.md, schema 2, with the diagnostic extras."""
    sel = a.selection
    err = errors(a)
    effs = [{**e.to_dict(), "uncertainty": u, "ambiguous_with": t}
            for e, u, t in zip(sel.effects, sel.uncertainty, sel.ties, strict=True)]
    first = [c for c in (sel.rounds[0] if sel.rounds else []) if c.name not in NUISANCE]
    periodic = all(e.ev.nominal_periodic for e in a.experiments)
    n_br = max(len(e.ev.branches) for e in a.experiments)
    cyc = {"fitted": sum(e.fit.shape[0] for e in a.experiments),
           "selected_on": sum(e.select.shape[0] for e in a.experiments),
           "evaluated": sum(e.eval.shape[0] for e in a.experiments)}
    return {
        "schema": SCHEMA,
        "bag": sources[0] if len(sources) == 1 else sources,
        "speed_rpm": round(float(np.mean([e.rpm for e in a.experiments])), 3),
        "speeds_rpm": [round(e.rpm, 3) for e in a.experiments],
        "cycles": cyc,
        "error_before": err["before"],
        "error_after": err["after"],
        "effect": effs[0] if effs else None,
        "effects": effs,
        "branch": {"periodic": periodic, "branches_found": n_br,
                   "chosen_by": "closest to the recording",
                   "used": [e.ev.branch.origin for e in a.experiments],
                   "cycle_change": [round(e.ev.branch.change, 5) for e in a.experiments],
                   "with_effects": [with_effects(e.ev) for e in a.experiments]},
        "tacho_offset_deg": {"value": math.degrees(a.offset),
                             "uncertainty": math.degrees(a.offset_u)},
        "candidates": [{"name": c.name, "nrmse": c.select_nrmse, "fit_nrmse": c.fit_nrmse,
                        "parameters": c.parameters, "seconds": round(c.seconds, 3),
                        **({"error": c.error} if c.error else {})} for c in first],
        "rounds": round_rows(sel.rounds),
        "ambiguous_with": sel.ambiguous,
        "selection": SELECTION,
        "reason": sel.reason,
        "unexplained": sel.unexplained or None,
        "floor_nrmse": sel.floor,
        "cycle_to_cycle_spread": [e.spread for e in a.experiments],
        "nominal_twin_repeats": periodic,
        "residual": _residual(a),
        "transfer": a.transfer,
        "notes": a.notes,
        "seconds": round(a.seconds, 2),
    }


def round_rows(rounds: list[list[Candidate]]) -> list[list[dict]]:
    """The selection's rounds as the report lists them: each candidate, what it was fitted on
    top of, its select nrmse, and why it has none where it was not fitted or its fit failed."""
    return [[{"name": c.name, "on_top_of": [b.name for b in c.base], "nrmse": c.select_nrmse,
              **({"error": c.error} if c.error else {})} for c in r] for r in rounds]


def analyse_recordings(recordings: list[tuple[Recording, str]], m: Machine,
                       progress: Callable[[str], None] | None = None,
                       workers: int = 2) -> tuple[Analysis, dict, str]:
    """(analysis, report dict, residual summary line) of recordings of machine m: what
    close_loop and the comparator's ~/close_loop service both run."""
    a = analyse(recordings, m, progress, workers=workers)
    report = report_dict([s for _, s in recordings], a)
    return a, report, describe(report["residual"])


def finite(obj: object) -> object:
    """obj with every non-finite float (an unfitted candidate's error, an uncertainty that
    could not be computed) as None: JSON has no NaN or Infinity, and a strict reader (a
    browser's JSON.parse, jq, Go) refuses a report that holds one."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def to_json(report: object, indent: int | None = None,
            default: Callable[[object], object] | None = None) -> str:
    """The report as strict JSON (finite: NaN and infinities as null); default: as json.dumps'
    (what an object JSON has no type for becomes)."""
    return json.dumps(finite(report), indent=indent, allow_nan=False, default=default)


def write_json(path: Path, report: dict) -> None:
    path.write_text(to_json(report, indent=2) + "\n")


def responses(a: Analysis) -> tuple[Response, ...]:
    """The steady response the twin with the effects found ran on at each recording's speed:
    the one closest to the recording, where the twin's own start would not find it (a belt on
    its other flanks) too."""
    effs = a.selection.effects
    return tuple(Response(round(e.rpm, 4), tuple(e.ev.rows_state(effs)),
                          first_origin(e.ev.origin_of(effs))) for e in a.experiments)


def augmented_yaml(m: Machine, a: Analysis) -> str:
    """The machine plus the effects found and the response it runs on at each speed, as a
    YAML the twin loads (machine_config) and close_loop starts from (--machine): the loop can
    be iterated, and the comparator and sim start on the response the recording showed."""
    d = machine_with_effects(m, a.selection.effects).with_(responses=responses(a)).to_dict()
    return yaml.safe_dump(d, sort_keys=False)


def write_augmented(path: Path, m: Machine, a: Analysis) -> None:
    path.write_text("# the machine with the effects close_loop found\n" + augmented_yaml(m, a))


def write_figures(prefix: Path, a: Analysis) -> list[Path]:
    """Measured vs twin over one cycle (before/after), residual spectrum in dB, candidates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = a.experiments[0]
    ev = e.ev
    meas = e.eval.mean(axis=0)
    T = 60.0 / e.rpm
    t = np.arange(meas.size) * T / meas.size
    effs = a.selection.effects
    after = ev.predict(effs)
    label = " + ".join(x.name for x in effs) or "no effect"
    out = []

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for axis, pred, title in ((ax[0], ev.nominal, "nominal twin (before)"),
                              (ax[1], after, f"twin + {label} (after)")):
        axis.plot(t, meas, lw=0.8, color="0.4", label="measured (mean of evaluated cycles)")
        axis.plot(t, pred, lw=1.4, color="C3", label=title)
        axis.set_ylabel("rocker acceleration [rad/s$^2$]")
        axis.legend(loc="upper right", fontsize=8)
        axis.grid(alpha=0.3)
    ax[1].set_xlabel("time from the tachometer pulse [s]")
    fig.suptitle(f"one machine cycle at {e.rpm:.1f} rpm (cf. the paper's Figs. 5-6)")
    fig.tight_layout()
    out.append(prefix.with_name(prefix.name + "_cycle.png"))
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    fs = meas.size / T
    for pred, lab in ((ev.nominal, "before"), (after, "after")):
        f, db = amplitude_spectrum_db((e.eval - pred).ravel(), fs)
        ax.plot(f, db, lw=0.8, label=f"residual {lab}")
    ax.set_xlim(0, 300)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude [dB re 1 rad/s$^2$]")
    ax.set_title("residual spectrum on evaluated cycles (cf. Figs. 3-4)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.append(prefix.with_name(prefix.name + "_spectrum.png"))
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    first = [c for c in (a.selection.rounds[0] if a.selection.rounds else [])
             if c.name not in NUISANCE]
    chosen = {x.name for x in effs}
    names = ["nominal"] + [c.name for c in first]
    vals = [pooled(a.experiments, "select", (), weighted=True)[0]] + [c.select_nrmse
                                                                       for c in first]
    colors = ["0.5"] + ["C2" if c.name in chosen else "C0" for c in first]
    ax.barh(names[::-1], vals[::-1], color=colors[::-1])
    ax.axvline(a.selection.floor, color="k", ls="--", lw=0.8, label="floor")
    ax.set_xlabel("NRMSE on select cycles (each alone on the nominal twin)")
    ax.set_title("candidate effects")
    ax.legend()
    fig.tight_layout()
    out.append(prefix.with_name(prefix.name + "_candidates.png"))
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)
    return out


def summary(r: dict, residual_line: str) -> str:
    """The human summary close_loop prints."""
    lines = [f"{r['bag']}: {', '.join(f'{s:.1f}' for s in r['speeds_rpm'])} rpm, "
             f"{r['cycles']['fitted']} cycles fitted, {r['cycles']['selected_on']} to choose, "
             f"{r['cycles']['evaluated']} evaluated"]
    off = r["tacho_offset_deg"]
    if abs(off["value"]) > 2.0:
        lines.append(f"  tachometer offset {off['value']:.2f} +- {off['uncertainty']:.2f} deg "
                     "(the pulse is not at alpha2 = 0)")
    lines.append(f"  before (nominal twin): nrmse {r['error_before']['nrmse']:.4f}, "
                 f"rms {r['error_before']['rms']:.1f} rad/s^2")
    lines.append(f"  {residual_line}")
    if r["effects"]:
        for e in r["effects"]:
            ps = ", ".join(f"{k}={v:.4g} +- {e['uncertainty'][k]:.2g}"
                           for k, v in e["parameters"].items())
            lines.append(f"  effect: {e['name']} ({ps})")
            if e.get("ambiguous_with"):
                lines.append(f"    as good within the noise: {', '.join(e['ambiguous_with'])}")
    else:
        lines.append(f"  effect: none ({r['reason']})")
    if r.get("unexplained"):
        lines.append(f"  {r['unexplained']}")
    lines.append(f"  after: nrmse {r['error_after']['nrmse']:.4f}, rms "
                 f"{r['error_after']['rms']:.1f} rad/s^2 (evaluated cycles)")
    for x in r.get("transfer", []):
        lines.append(f"  at {x['speed_rpm']:.1f} rpm, fitted only at "
                     f"{', '.join(f'{v:.1f}' for v in x['fitted_at_rpm'])} rpm: nrmse "
                     f"{x['nrmse_before']:.4f} -> {x['nrmse_held_out']:.4f} (all speeds "
                     f"{x['nrmse_all_speeds']:.4f})")
    return "\n".join(lines)
