"""Identification pass rate over seeds: every effect of EFFECTS.md drawn by the test cases'
rules, recorded by the independent plant, analysed by close_loop (one run).

    .venv/bin/python bench/identification_rates.py [--seeds 1,2,3,4] [--only NAME,...] [--pairs]
        [--pairs-of A+B,C+D,...]

A case passes when the effect named is exactly the drawn one, the error after is at most half
the error before, and every parameter is within 25 % (angles 15 deg, integers exactly): the
checks of test/analysis/test_close_loop.py. --pairs: the two-effect cases of effect_cases.PAIRS
instead, both named (in any order) and every parameter of each within those tolerances;
--pairs-of: these pairs instead of PAIRS, drawn by the same rules (pair k of the list from seed
k, as PAIRS's are: a combination the tests never draw). Prints one
line per case and the rate per effect; and, over the cases whose effects were named right, how
many standard uncertainties the parameter furthest from the truth is off (each case's "off Nu";
how well the reported uncertainties cover the truth).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ked_twin.analysis.recording import make_recording
from ked_twin.analysis.report import analyse_recordings
from ked_twin.analysis.scoring import worst_off_in_u
from ked_twin.model.effects import NAMES
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate
from test.analysis.effect_cases import PAIRS, draw_case, draw_pair, parameters_off


def _cases(seed: int, names: list[str], pairs: tuple[tuple[str, str], ...] | None):
    if pairs:
        for k, pair in enumerate(pairs):
            label = "+".join(pair)
            if names and not set(pair) & set(names):
                continue
            rng = np.random.default_rng(seed * 1000 + k)
            effects, rpm = draw_pair(k, rng, pairs)
            yield label, effects, rpm, rng
    else:
        for name in names or NAMES:
            rng = np.random.default_rng(seed * 100 + NAMES.index(name))
            effect, rpm = draw_case(name, rng)
            yield name, (effect,), rpm, rng


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--only", default="")
    ap.add_argument("--pairs", action="store_true", help="two effects at once")
    ap.add_argument("--pairs-of", default="", metavar="A+B,...",
                    help="two effects at once, these pairs instead of the tests' PAIRS")
    a = ap.parse_args()
    pairs = PAIRS if a.pairs else None
    if a.pairs_of:
        pairs = tuple(tuple(p.split("+")) for p in a.pairs_of.split(","))
        bad = [n for p in pairs for n in p if n not in NAMES] + [
            "+".join(p) for p in pairs if len(p) != 2]
        if bad:
            ap.error(f"--pairs-of: not a pair of effect names: {', '.join(bad)}")
    names = [n for n in NAMES if a.only and n in a.only.split(",")]
    seeds = [int(s) for s in a.seeds.split(",")]
    passed: dict[str, int] = {}
    offs: list[float] = []  # per case named right: the truth's furthest parameter, in u
    m = nominal()
    for seed in seeds:
        for label, effects, rpm, rng in _cases(seed, names, pairs):
            p = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                                     seed=int(rng.integers(1_000_000))), list(effects))
            t0 = time.perf_counter()
            _, r, _ = analyse_recordings([(make_recording(p.t, p.a_t, p.tacho, "plant"),
                                           "plant")], m, progress=lambda _s: None)
            found = {e["name"]: e for e in r["effects"]}
            why = []
            if sorted(found) != sorted(e.name for e in effects):
                why.append(f"found {list(found) or 'none'}")
            elif r["error_after"]["nrmse"] > 0.5 * r["error_before"]["nrmse"]:
                why.append("error not halved")
            else:
                for e in effects:
                    why += [f"{e.name}.{x}" for x in parameters_off(e, found[e.name])]
            passed[label] = passed.get(label, 0) + (not why)
            off = math.nan
            if sorted(found) == sorted(e.name for e in effects):
                off = worst_off_in_u({e.name: e.parameters for e in effects}, r["effects"])
                if not math.isnan(off):
                    offs.append(off)
            params = "; ".join(", ".join(f"{k} {v:.4g}" for k, v in e.parameters.items())
                               for e in effects)
            print(f"seed {seed} {label:20s} at {rpm:5.1f} rpm ({params}): "
                  f"{'pass' if not why else 'FAIL ' + '; '.join(why)} "
                  f"[{r['error_before']['nrmse']:.3f} -> {r['error_after']['nrmse']:.3f}, "
                  f"off {off:.1f}u, {time.perf_counter() - t0:.0f} s]", flush=True)
    total = sum(passed.values())
    print(f"passed {total} of {len(passed) * len(seeds)} cases over seeds {a.seeds}")
    for n, k in passed.items():
        print(f"  {n:20s} {k}/{len(seeds)}")
    if offs:
        z = np.array(offs)
        print(f"the truth within 1, 2, 3 standard uncertainties (furthest parameter) in "
              f"{int(np.sum(z <= 1))}, {int(np.sum(z <= 2))}, {int(np.sum(z <= 3))} of "
              f"{z.size} cases named right; median {np.median(z):.2f}u, largest {z.max():.1f}u")
    return 0


if __name__ == "__main__":
    sys.exit(main())
