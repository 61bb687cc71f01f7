"""Benchmark: close_loop on 10-cycle recordings, time per candidate and in all (one run).

    .venv/bin/python bench/bench_close_loop.py

Also says how much of it is the integrator: model runs times the time of one warm-started run.
"""

from __future__ import annotations

import time

from ked_twin.analysis.identify import Evaluator, identify, split_cycles
from ked_twin.close_loop import measured_cycles
from ked_twin.model.effects import Effect
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate

CASES = [
    (160.3, None),
    (251.3, Effect("rocker_unbalance", {"torque": 0.9, "phase": 2.1})),
    (124.7, Effect("process_load", {"torque": 1.5, "from_deg": 215.0, "to_deg": 262.0})),
]


def main() -> None:
    m = nominal()
    for rpm, eff in CASES:
        rec = simulate(PlantConfig(rpm=rpm, cycles=10, seed=7, noise_rel=0.005), eff)
        cycles, rpms, _ = measured_cycles(rec, m.R_a)
        data = split_cycles(cycles, rpms)
        t0 = time.perf_counter()
        ident = identify(m, data, progress=lambda _s: None)
        wall = time.perf_counter() - t0
        ev = Evaluator(m, data.rpm_fit)
        t1 = time.perf_counter()
        for k in range(10):
            ev.predict(Effect("belt_stiffness_loss", {"k4": 4000.0 + k}))
        per_run = (time.perf_counter() - t1) / 10
        runs = sum(f.evals for f in ident.fits)
        name = ident.chosen.name if ident.chosen else "none"
        print(f"{rpm:6.1f} rpm, recorded {eff.name if eff else 'nominal'}: found {name}; "
              f"{wall:.1f} s for all {len(ident.fits)} candidates, {runs} model runs x "
              f"{1e3 * per_run:.1f} ms = {runs * per_run:.1f} s in the twin "
              f"({100 * runs * per_run / wall:.0f} %)")
        print("    " + ", ".join(f"{f.name} {f.seconds:.2f} s" for f in
                                 sorted(ident.fits, key=lambda f: -f.seconds)))


if __name__ == "__main__":
    main()
