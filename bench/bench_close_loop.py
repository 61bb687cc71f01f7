"""Benchmark: close_loop's analysis of 10-cycle plant recordings, seconds each (one run).

    .venv/bin/python bench/bench_close_loop.py [RPM ...]   # only the cases at these speeds

Single effects at 160, 250 and 124.7 rpm and two effects at 200 rpm; for each, the seconds of
the whole analysis on 1 and on 2 worker threads (candidates fitted side by side), the model
runs, what the analysis found and its error on the held-out cycles, before and after.
"""

from __future__ import annotations

import sys
import time

from ked_twin.analysis.pipeline import analyse, errors
from ked_twin.analysis.recording import make_recording
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate

UNB = {"name": "rocker_unbalance", "parameters": {"torque": 0.9, "phase": 2.1}}
LOAD = {"name": "process_load", "parameters": {"torque": 1.5, "from_deg": 215.0,
                                               "to_deg": 262.0}}
G3 = {"name": "cam_backlash", "parameters": {"g3": 0.0015}}
UNB2 = {"name": "rocker_unbalance", "parameters": {"torque": 0.5, "phase": 1.0}}
CASES = [(160.3, []), (251.3, [UNB]), (124.7, [LOAD]), (200.0, [G3, UNB2])]


def main() -> None:
    m = nominal()
    only = {float(a) for a in sys.argv[1:]}
    for rpm, effs in CASES:
        if only and rpm not in only:
            continue
        p = simulate(PlantConfig(rpm=rpm, cycles=10, seed=7, noise_rel=0.005), effs)
        rec = make_recording(p.t, p.a_t, p.tacho, "bench")
        walls = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            a = analyse([(rec, "bench")], m, progress=lambda _s: None, workers=workers)
            walls[workers] = time.perf_counter() - t0
        runs = sum(e.ev.evals for e in a.experiments)
        found = " + ".join(e.name for e in a.selection.effects) or "none"
        recorded = " + ".join(e["name"] for e in effs) or "nominal"
        err = errors(a)
        print(f"{rpm:6.1f} rpm, recorded {recorded}: found {found} (NRMSE "
              f"{err['before']['nrmse']:.3f} -> {err['after']['nrmse']:.3f}); {walls[1]:.1f} s "
              f"on 1 worker, {walls[2]:.1f} s on 2 ({walls[1] / walls[2]:.2f}x); {runs} model runs")


if __name__ == "__main__":
    main()
