"""Identification pass rate over seeds: every effect of EFFECTS.md drawn by the test cases'
rules, recorded by the independent plant, analysed by close_loop (one run).

    .venv/bin/python bench/identification_rates.py [--seeds 1,2,3,4] [--only NAME,...]

A case passes when the effect named is exactly the drawn one, the error after is at most half
the error before, and every parameter is within 25 % (angles 15 deg, integers exactly): the
checks of test/analysis/test_close_loop.py. Prints one line per case and the rate per effect.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ked_twin.analysis.recording import make_recording
from ked_twin.analysis.report import analyse_recordings
from ked_twin.model.effects import NAMES
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate
from test.analysis.effect_cases import draw_case, parameters_off


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--only", default="")
    a = ap.parse_args()
    names = [n for n in NAMES if not a.only or n in a.only.split(",")]
    seeds = [int(s) for s in a.seeds.split(",")]
    passed: dict[str, int] = {n: 0 for n in names}
    m = nominal()
    for seed in seeds:
        for name in names:
            rng = np.random.default_rng(seed * 100 + NAMES.index(name))
            effect, rpm = draw_case(name, rng)
            p = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                                     seed=int(rng.integers(1_000_000))), effect)
            t0 = time.perf_counter()
            _, r, _ = analyse_recordings([(make_recording(p.t, p.a_t, p.tacho, "plant"),
                                           "plant")], m, progress=lambda _s: None)
            found = [e["name"] for e in r["effects"]]
            why = []
            if found != [name]:
                why.append(f"found {found or 'none'}")
            elif r["error_after"]["nrmse"] > 0.5 * r["error_before"]["nrmse"]:
                why.append("error not halved")
            else:
                why += parameters_off(effect, r["effect"])
            passed[name] += not why
            params = ", ".join(f"{k} {v:.4g}" for k, v in effect.parameters.items())
            print(f"seed {seed} {name:20s} at {rpm:5.1f} rpm ({params}): "
                  f"{'pass' if not why else 'FAIL ' + '; '.join(why)} "
                  f"[{r['error_before']['nrmse']:.3f} -> {r['error_after']['nrmse']:.3f}, "
                  f"{time.perf_counter() - t0:.0f} s]", flush=True)
    total = sum(passed.values())
    print(f"passed {total} of {len(names) * len(seeds)} cases over seeds {a.seeds}")
    for n in names:
        print(f"  {n:20s} {passed[n]}/{len(seeds)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
