"""Make the shipped recordings of bags/ from the plant, reproducibly (fixed seeds).

    .venv/bin/python bags/make_bags.py [--out bags]

Nominal machine at 160 and 400 rpm, and three recordings with effects at other speeds. What
each holds is written here and nowhere in the bags: close_loop must find out.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate

BAGS = {
    # name: (rpm, DAQ rate Hz, cycles, effect or None, seed)
    "nominal_160": (160.4, 2500.0, 8, None, 160),
    "nominal_400": (399.2, 5000.0, 10, None, 400),
    "machine_a_250": (251.3, 2500.0, 10, {"name": "rocker_unbalance",
                                          "parameters": {"torque": 0.9, "phase": 2.1}}, 1),
    "machine_b_300": (302.7, 2500.0, 10, {"name": "process_load",
                                          "parameters": {"torque": 1.8, "from_deg": 215.0,
                                                         "to_deg": 262.0}}, 2),
    "machine_c_258": (257.9, 2500.0, 8, {"name": "cam_backlash",
                                         "parameters": {"g3": 0.002}}, 3),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).parent))
    a = ap.parse_args()
    out = Path(a.out)
    for name, (rpm, fs, cycles, effect, seed) in BAGS.items():
        path = out / name
        if path.exists():
            shutil.rmtree(path)
        rec = simulate(PlantConfig(rpm=rpm, cycles=cycles, fs=fs, seed=seed, noise_rel=0.005),
                       effect)
        write_bag(rec, path, storage="sqlite3" if name.endswith("400") else "mcap")
        size = sum(f.stat().st_size for f in path.iterdir()) / 1e6
        print(f"{path}: {rec.t.size} samples, {rec.tacho.size} pulses, {size:.1f} MB")


if __name__ == "__main__":
    main()
