"""The close_loop report: INTERFACE.md's JSON, the augmented machine, and the figures (PNG)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from ..model.effects import machine_with_effect
from ..model.machine import Machine
from .identify import Identification
from .signals import amplitude_spectrum_db

SCHEMA = "ked_twin.close_loop/1"


def report_dict(bag: str, ident: Identification, signature: dict, notes: list[str],
                selection: str) -> dict:
    d = ident.data
    chosen = ident.chosen
    return {
        "schema": SCHEMA,
        "bag": bag,
        "speed_rpm": round(float(np.mean([d.rpm_fit, d.rpm_eval])), 3),
        "cycles": {"fitted": int(d.fit.shape[0]), "evaluated": int(d.eval.shape[0])},
        "error_before": {"nrmse": ident.nominal_eval, "rms": ident.nominal_rms},
        "error_after": {"nrmse": chosen.eval_nrmse if chosen else ident.nominal_eval,
                        "rms": ident.after_rms},
        "effect": chosen.effect.to_dict() if chosen else None,
        "candidates": [{"name": f.name, "nrmse": f.eval_nrmse, "parameters": f.parameters,
                        "fit_nrmse": f.fit_nrmse, "seconds": round(f.seconds, 3)}
                       for f in ident.fits],
        "selection": selection,
        "reason": ident.reason,
        "cycle_to_cycle_spread": d.spread,
        "nominal_twin_repeats": bool(ident.evaluator_fit.nominal_periodic),
        "residual": signature,
        "notes": notes,
    }


def write_json(path: Path, report: dict) -> None:
    path.write_text(json.dumps(report, indent=2, allow_nan=True) + "\n")


def augmented_yaml(m: Machine, ident: Identification) -> str:
    """The nominal machine plus the chosen effect, as a YAML the twin loads (machine_config)."""
    d = machine_with_effect(m, ident.chosen.effect if ident.chosen else None).to_dict()
    return yaml.safe_dump(d, sort_keys=False)


def write_augmented(path: Path, m: Machine, ident: Identification) -> None:
    path.write_text("# the nominal machine with the effect close_loop found\n"
                    + augmented_yaml(m, ident))


def write_figures(prefix: Path, ident: Identification) -> list[Path]:
    """Measured vs twin over one cycle (before/after), residual spectrum in dB, candidates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = ident.data
    ev = ident.evaluator_eval
    meas = d.eval.mean(axis=0)
    T = 60.0 / d.rpm_eval
    t = np.arange(meas.size) * T / meas.size
    after = ev.predict(ident.chosen.effect) if ident.chosen else ev.nominal
    out = []

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for a, pred, title in ((ax[0], ev.nominal, "nominal twin (before)"),
                           (ax[1], after, "twin + " + (ident.chosen.name if ident.chosen
                                                        else "no effect") + " (after)")):
        a.plot(t, meas, lw=0.8, color="0.4", label="measured (mean of evaluated cycles)")
        a.plot(t, pred, lw=1.4, color="C3", label=title)
        a.set_ylabel("rocker acceleration [rad/s$^2$]")
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    ax[1].set_xlabel("time from the tachometer pulse [s]")
    fig.suptitle(f"one machine cycle at {d.rpm_eval:.1f} rpm (cf. the paper's Figs. 5-6)")
    fig.tight_layout()
    out.append(prefix.with_name(prefix.name + "_cycle.png"))
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4))
    fs = meas.size / T
    for pred, label in ((ev.nominal, "before"), (after, "after")):
        res = (d.eval - pred).ravel()
        f, db = amplitude_spectrum_db(res, fs)
        ax.plot(f, db, lw=0.8, label=f"residual {label}")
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
    names = ["nominal"] + [f.name for f in ident.fits]
    vals = [ident.nominal_eval] + [f.eval_nrmse for f in ident.fits]
    colors = ["0.5"] + ["C2" if ident.chosen and f.name == ident.chosen.name else "C0"
                        for f in ident.fits]
    ax.barh(names[::-1], vals[::-1], color=colors[::-1])
    ax.set_xlabel("NRMSE on evaluated cycles")
    ax.set_title("candidate effects")
    fig.tight_layout()
    out.append(prefix.with_name(prefix.name + "_candidates.png"))
    fig.savefig(out[-1], dpi=110)
    plt.close(fig)
    return out
