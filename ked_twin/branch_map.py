"""branch_map: every steady response of the nominal machine over a range of speeds.

    python -m ked_twin.branch_map --from 20 --to 600 --step 5 --out DIR [--machine YAML]

For each speed, the branches model.branches finds (shooting from the rigid state, a run-up
from rest, perturbed and high-amplitude starts, continuation from neighbouring speeds), each
with the peak rocker acceleration of every recorded cycle: a bifurcation-style figure
(DIR/branch_map.png: one dot per cycle, filled where the branch repeats its cycle) and a CSV
(DIR/branch_map.csv). Progress on stderr, one line per speed.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .analysis.evaluation import STEPS
from .model.branches import Branch, find_branches
from .model.machine import ConfigError, Machine, load_machine


def sweep(m: Machine, speeds: np.ndarray, say: Callable[[str], None] | None = None
          ) -> list[tuple[float, list[Branch]]]:
    """(rpm, branches) for each speed."""
    out = []
    for rpm in speeds:
        t0 = time.perf_counter()
        bs = find_branches(m, float(rpm), check_cycles=8, spp=STEPS)
        out.append((float(rpm), bs))
        if say:
            say(f"{rpm:6.1f} rpm: {len(bs)} branch(es) " + ", ".join(
                f"[{b.origin}: {'repeats' if b.periodic else 'no repeat'} "
                f"{100 * b.change:.2g} %]" for b in bs) + f" ({time.perf_counter() - t0:.1f} s)")
    return out


def write_csv(path: Path, rows: list[tuple[float, list[Branch]]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rpm", "branch", "origin", "periodic", "cycle_change", "cycle",
                    "peak_rocker_accel_rad_s2"])
        for rpm, bs in rows:
            for i, b in enumerate(bs):
                for k, pk in enumerate(b.peaks):
                    w.writerow([f"{rpm:g}", i, b.origin, int(b.periodic), f"{b.change:.5f}", k,
                                f"{pk:.1f}"])


def write_figure(path: Path, rows: list[tuple[float, list[Branch]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    for rpm, bs in rows:
        for b in bs:
            pk = np.array(b.peaks)
            if b.periodic:
                ax.plot([rpm] * pk.size, pk, "o", ms=3, color="C0")
            else:
                ax.plot([rpm] * pk.size, pk, "o", ms=3, mfc="none", color="C3")
    ax.plot([], [], "o", color="C0", label="repeats its cycle (< 1 %)")
    ax.plot([], [], "o", mfc="none", color="C3", label="no repeating cycle: every cycle shown")
    ax.set_yscale("log")
    ax.set_xlabel("camshaft speed [rpm]")
    ax.set_ylabel("peak rocker acceleration per cycle [rad/s$^2$]")
    ax.set_title("steady responses of the nominal machine (model.branches)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="branch_map", description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="lo", type=float, default=20.0)
    ap.add_argument("--to", dest="hi", type=float, default=600.0)
    ap.add_argument("--step", type=float, default=5.0)
    ap.add_argument("--out", default=".", help="folder for branch_map.png and .csv")
    ap.add_argument("--machine", help="machine YAML (default: the nominal machine)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if not (0 < a.lo <= a.hi <= 600 and a.step > 0):
        print("branch_map: need 0 < --from <= --to <= 600 rpm and --step > 0", file=sys.stderr)
        return 2
    if not out.is_dir():
        print(f"branch_map: {out}: no such directory", file=sys.stderr)
        return 2
    try:
        m = load_machine(a.machine)
    except ConfigError as e:
        print(f"branch_map: {e}", file=sys.stderr)
        return 2
    speeds = np.arange(a.lo, a.hi + 1e-9, a.step)
    rows = sweep(m, speeds, lambda s: print(s, file=sys.stderr, flush=True))
    write_csv(out / "branch_map.csv", rows)
    write_figure(out / "branch_map.png", rows)
    print(f"{out / 'branch_map.png'}, {out / 'branch_map.csv'}: {len(speeds)} speeds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
