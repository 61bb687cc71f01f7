"""close_loop: from a recording to the effect the model lacks, fitted, error before and after.

    close_loop BAG --json REPORT.json [--machine YAML] [--no-figures]

Reads the recording (speed and cycles from the tachometer only), fits every effect of
EFFECTS.md on the first cycles, scores them on the others, and writes the JSON report of
INTERFACE.md. Beside REPORT.json it writes REPORT.machine.yaml (the nominal machine plus the
chosen effect: `sim_node --ros-args -p machine_config:=...` runs it) and REPORT_*.png figures.
Progress goes to stderr, a summary to stdout. Unusable input: one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .analysis import report as rep
from .analysis import screen
from .analysis.compare import complete_cycles
from .analysis.identify import N_GRID, Evaluator, Identification, identify, split_cycles
from .analysis.recording import Recording, RecordingError, read_recording
from .analysis.residual import describe, signature
from .model.machine import ConfigError, Machine, load_machine

NO_REPEAT_SPREAD = 0.03  # cycles differing by more than this, and a nominal twin that does not
# repeat either: the speed rattles (MODEL.md) and no effect is blamed for it


class InputError(ValueError):
    """Input close_loop cannot work on; one line."""


def measured_cycles(rec: Recording, R_a: float,
                    n: int = N_GRID) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(cycles (k, n) in rad/s^2, rpm per cycle, notes) of the whole cycles in rec."""
    notes = []
    pairs = complete_cycles(rec.t, rec.tacho)
    if pairs:
        med = float(np.median([b - a for a, b in pairs]))
        off = [p for p in pairs if screen.length_off(p[1] - p[0], med)]
        if off:
            notes.append(f"left out {len(off)} cycles whose length is more than "
                         f"{100 * screen.GLITCH_TOL:.0f} % off the median "
                         f"({screen.TACHO_GLITCH}: missing or extra pulse)")
            pairs = [p for p in pairs if p not in off]
    dt = float(np.median(np.diff(rec.t)))
    holes = [p for p in pairs if screen.has_gap(rec.t, *p, dt)]
    if holes:
        notes.append(f"left out {len(holes)} cycles with a {screen.GAP}")
        pairs = [p for p in pairs if p not in holes]
    frac = np.arange(n) / n
    rows, rpms = [], []
    for t0, t1 in pairs:
        rows.append(np.interp(t0 + frac * (t1 - t0), rec.t, rec.a_t) / R_a)
        rpms.append(60.0 / (t1 - t0))
    return np.array(rows).reshape(-1, n), np.array(rpms), notes


SELECTION = ("held-out margin: named only if it removes >= 50 % of the nominal mean-square error "
             "above the measured cycle-to-cycle noise floor, on evaluated cycles")


def analyse_recording(rec: Recording, m: Machine, source: str,
                      progress=None) -> tuple[Identification, dict, str]:
    """The whole analysis of a Recording: (identification, report dict, residual summary)."""
    cycles, rpms, notes = measured_cycles(rec, m.R_a)
    notes = rec.notes + notes
    if cycles.shape[0] < 2:
        raise InputError(f"{source}: {cycles.shape[0]} whole cycle(s) between tachometer "
                         f"pulses; need one to fit and one to evaluate")
    data = split_cycles(cycles, rpms)
    ev_fit = Evaluator(m, data.rpm_fit)
    why = screen.not_cam_motion(data.fit_mean, ev_fit.nominal, data.rpm_fit)
    if why:
        raise InputError(f"{source}: {why}; nothing to analyse")
    if abs(data.rpm_eval / data.rpm_fit - 1) > 0.02:
        notes.append(f"the speed changed during the recording ({data.rpm_fit:.1f} rpm on fitted "
                     f"cycles, {data.rpm_eval:.1f} on evaluated): each part is compared with the "
                     f"twin at its own speed")
    t0 = time.perf_counter()
    ident = identify(m, data, progress, ev_fit=ev_fit)
    if data.spread > NO_REPEAT_SPREAD and not ident.evaluator_fit.nominal_periodic:
        notes.append(f"the machine does not repeat its cycle at this speed: cycles differ by "
                     f"{100 * data.spread:.1f} % (rms); no effect is blamed for that")
        ident.chosen = None
        ident.reason = "no repeating cycle at this speed"
        ident.after_rms = ident.nominal_rms
    ev = ident.evaluator_fit
    residual = data.fit_mean - ev.nominal
    sig = signature(residual, data.fit_mean, data.rpm_fit, ev.alpha2, ev.gamma5)
    report = rep.report_dict(source, ident, sig, notes, SELECTION)
    report["seconds"] = round(time.perf_counter() - t0, 2)
    return ident, report, describe(sig)


def analyse(bag: str, m: Machine, out: Path, figures: bool = True) -> dict:
    """close_loop on a bag: report JSON, augmented machine and figures beside `out`."""
    ident, report, line = analyse_recording(read_recording(bag), m, bag)
    rep.write_json(out, report)
    rep.write_augmented(out.with_name(out.stem + ".machine.yaml"), m, ident)
    if figures:
        rep.write_figures(out.with_name(out.stem), ident)
    _summary(report, ident, line)
    return report


def _summary(r: dict, ident, residual_line: str) -> None:
    e = r["effect"]
    print(f"{r['bag']}: {r['speed_rpm']:.1f} rpm, {r['cycles']['fitted']} cycles fitted, "
          f"{r['cycles']['evaluated']} evaluated")
    print(f"  before (nominal twin): nrmse {r['error_before']['nrmse']:.4f}, "
          f"rms {r['error_before']['rms']:.1f} rad/s^2")
    print(f"  {residual_line}")
    if e:
        params = ", ".join(f"{k}={v:.4g}" for k, v in e["parameters"].items())
        print(f"  effect: {e['name']} ({params})")
    else:
        print(f"  effect: none ({ident.reason})")
    print(f"  after: nrmse {r['error_after']['nrmse']:.4f}, rms {r['error_after']['rms']:.1f} "
          f"rad/s^2")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="close_loop", description=__doc__.splitlines()[0])
    ap.add_argument("bag", help="rosbag2 directory (mcap or sqlite3)")
    ap.add_argument("--json", required=True, help="where to write the report")
    ap.add_argument("--machine", help="machine YAML (default: the nominal machine)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    a = ap.parse_args(argv)
    out = Path(a.json)
    try:
        if not out.parent.is_dir():
            raise InputError(f"{out.parent}: no such directory for the report")
        m = load_machine(a.machine)
        analyse(a.bag, m, out, figures=not a.no_figures)
    except (RecordingError, InputError, ConfigError) as e:
        print(f"close_loop: {e}", file=sys.stderr)
        return 2
    return 0


def _entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    _entry()
