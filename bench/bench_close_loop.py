"""Benchmark: close_loop's analysis of 10-cycle plant recordings, seconds each (one run).

    .venv/bin/python bench/bench_close_loop.py [--before REV] [RPM ...]

Single effects at 160, 250 and 124.7 rpm and two effects at 200 rpm (RPM: only the cases at
these speeds); for each, the seconds of the whole analysis on 1 and on 2 worker threads
(candidates fitted side by side), the model runs, what the analysis found and its error on the
held-out cycles, before and after. --before REV: each case also on the code of git revision
REV (exported to a temporary folder), one after the other with this code's in this same run,
and the ratio of their seconds: the machine is shared and noisy, so only a ratio measured side
by side says what a change did. Each analysis runs in its own process, its numba kernels
compiled (or loaded) before the clock starts; one analysis on each code comes first, untimed,
so that every kernel is compiled and cached.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
UNB = {"name": "rocker_unbalance", "parameters": {"torque": 0.9, "phase": 2.1}}
LOAD = {"name": "process_load", "parameters": {"torque": 1.5, "from_deg": 215.0,
                                               "to_deg": 262.0}}
G3 = {"name": "cam_backlash", "parameters": {"g3": 0.0015}}
UNB2 = {"name": "rocker_unbalance", "parameters": {"torque": 0.5, "phase": 1.0}}
CASES = [(160.3, []), (251.3, [UNB]), (124.7, [LOAD]), (200.0, [G3, UNB2])]

# one analysis, in a process of its own on the code at argv[1] (the API of every revision since
# the bench began: analyse, errors, make_recording, simulate)
CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from ked_twin.analysis.pipeline import analyse, errors
from ked_twin.analysis.recording import make_recording
from ked_twin.model.integrate import steady_state
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate
rpm, effs, workers = float(sys.argv[2]), json.loads(sys.argv[3]), int(sys.argv[4])
p = simulate(PlantConfig(rpm=rpm, cycles=10, seed=7, noise_rel=0.005), effs)
rec = make_recording(p.t, p.a_t, p.tacho, "bench")
steady_state(nominal(), rpm)  # the kernels compiled or loaded before the clock starts
t0 = time.perf_counter()
a = analyse([(rec, "bench")], nominal(), progress=lambda _s: None, workers=workers)
wall = time.perf_counter() - t0
err = errors(a)
print(json.dumps({"wall": wall, "runs": sum(e.ev.evals for e in a.experiments),
                  "found": [e.name for e in a.selection.effects],
                  "before": err["before"]["nrmse"], "after": err["after"]["nrmse"]}))
"""


def _run(tree: Path, rpm: float, effs: list[dict], workers: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(rpm), json.dumps(effs),
                          str(workers)], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"the analysis at {rpm} rpm in {tree} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _export(rev: str, into: Path) -> Path:
    """The tracked files of git revision rev, written under into."""
    try:
        blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True,
                              check=True).stdout
    except subprocess.CalledProcessError as err:
        raise SystemExit(f"--before {rev}: {err.stderr.decode().strip()}") from None
    with tarfile.open(fileobj=BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    return into


def _line(r: dict[int, dict]) -> str:
    found = " + ".join(r[1]["found"]) or "none"
    return (f"found {found} (NRMSE {r[1]['before']:.3f} -> {r[1]['after']:.3f}); "
            f"{r[1]['wall']:.1f} s on 1 worker, {r[2]['wall']:.1f} s on 2 "
            f"({r[1]['wall'] / r[2]['wall']:.2f}x); {r[1]['runs']} model runs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rpm", nargs="*", type=float, help="only the cases at these speeds")
    ap.add_argument("--before", metavar="REV", help="also time the code of this git revision")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"now": ROOT}
        if args.before:
            trees["before"] = _export(args.before, Path(tmp))
        for tree in trees.values():  # every kernel compiled and cached before any clock
            _run(tree, *CASES[1], workers=2)
        for rpm, effs in CASES:
            if args.rpm and rpm not in args.rpm:
                continue
            res: dict[str, dict[int, dict]] = {k: {} for k in trees}
            for workers in (1, 2):
                for k, tree in trees.items():  # side by side: the same load on both
                    res[k][workers] = _run(tree, rpm, effs, workers)
            recorded = " + ".join(e["name"] for e in effs) or "nominal"
            print(f"{rpm:6.1f} rpm, recorded {recorded}: {_line(res['now'])}", flush=True)
            if args.before:
                ratio = res["now"][2]["wall"] / res["before"][2]["wall"]
                print(f"{'':6s}     before ({args.before}): {_line(res['before'])}; now "
                      f"{ratio:.2f}x the seconds on 2 workers", flush=True)


if __name__ == "__main__":
    main()
