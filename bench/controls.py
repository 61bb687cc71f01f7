"""Controls: the nominal machine, recorded by the independent plant at every speed where the
branch map (docs/branch_map.csv) finds more than one steady response, analysed by close_loop.

    .venv/bin/python bench/controls.py [--map docs/branch_map.csv] [--speeds 70,175] [--seed 1]

A control passes when no effect is named: at a multistable speed the plant settles on one
response and the twin must find that one instead of explaining the other branch by an effect.
Prints one line per speed (what the plant's cycle does, what was found, the error, seconds) and
the pass rate (one run); exits 1 when a control fails.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ked_twin.analysis.recording import make_recording  # noqa: E402
from ked_twin.analysis.report import analyse_recordings  # noqa: E402
from ked_twin.model.machine import nominal  # noqa: E402
from ked_twin.plant.plant import PlantConfig, simulate  # noqa: E402


def multistable_speeds(path: Path) -> list[float]:
    """Speeds (rpm) of the branch map's CSV with more than one branch."""
    branches: dict[float, set[str]] = defaultdict(set)
    with path.open() as f:
        for row in csv.DictReader(f):
            branches[float(row["rpm"])].add(row["branch"])
    return sorted(r for r, b in branches.items() if len(b) > 1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(ROOT / "docs/branch_map.csv"))
    ap.add_argument("--speeds", default="", help="comma-separated rpm instead of the map's")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=8)
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    speeds = ([float(s) for s in a.speeds.split(",")] if a.speeds
              else multistable_speeds(Path(a.map)))
    m = nominal()
    passed = 0
    for k, rpm in enumerate(speeds):
        t0 = time.perf_counter()
        p = simulate(PlantConfig(rpm=rpm, cycles=a.cycles, noise_rel=0.003,
                                 seed=a.seed * 1000 + k))
        _, r, _ = analyse_recordings([(make_recording(p.t, p.a_t, p.tacho, "plant"), "plant")],
                                     m, progress=lambda _s: None, workers=a.workers)
        found = [e["name"] for e in r["effects"]]
        passed += not found
        spread = r["cycle_to_cycle_spread"][0]
        print(f"{rpm:6.1f} rpm (plant's cycle-to-cycle spread {spread:.3f}, twin "
              f"{'repeats' if r['nominal_twin_repeats'] else 'does not repeat'}): "
              f"{'pass' if not found else 'FAIL found ' + ' + '.join(found)} "
              f"[{r['error_before']['nrmse']:.3f} -> {r['error_after']['nrmse']:.3f}, "
              f"{time.perf_counter() - t0:.0f} s]", flush=True)
    print(f"passed {passed} of {len(speeds)} controls (seed {a.seed})")
    return 0 if passed == len(speeds) else 1


if __name__ == "__main__":
    sys.exit(main())
