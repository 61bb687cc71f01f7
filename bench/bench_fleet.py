"""Fleet analysis at scale: recordings per minute on 1 and 2 local dask workers, in one run.

    python bench/bench_fleet.py [--machines 8] [--dates 1] [--workers 1,2] [--archive DIR]

Builds an archive of machines x dates recordings with the plant (6 cycles at 250 rpm, 0.3 %
noise; the machines cycle through nominal, a belt losing tension over the dates, a process load
and a rocker unbalance), then analyses all of it from scratch (no cache) on a LocalCluster of
each worker count. Reports recordings per minute, the scheduler's overhead (a trivial task's
round trip; wall x workers minus the summed task seconds, per recording) and what a plant of
200 machines recording every shift (3 a day) would need. --archive reuses (or keeps) the
archive between runs.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ked_twin import fleet
from ked_twin.fleet.synth import Planned, write_archive

PLANT_MACHINES, SHIFTS_PER_DAY = 200, 3


def plan(machines: int, dates: int) -> list[Planned]:
    """machines x dates recordings: nominal, a drifting belt, a process load, an unbalance."""
    out = []
    for m in range(machines):
        for d in range(dates):
            kind = m % 4
            effs: tuple[dict, ...] = ()
            if kind == 1:
                effs = ({"name": "belt_stiffness_loss",
                         "parameters": {"k4": 2600.0 - 150.0 * d - 20.0 * m}},)
            elif kind == 2:
                effs = ({"name": "process_load",
                         "parameters": {"torque": 1.2, "from_deg": 230.0, "to_deg": 270.0}},)
            elif kind == 3:
                effs = ({"name": "rocker_unbalance", "parameters": {"torque": 0.8, "phase": 1.0}},)
            out.append(Planned(f"m{m:03d}", f"2026-03-{d + 1:02d}", "shift1", 250.0, effs))
    return out


def _noop() -> int:
    return 0


def round_trip_ms(client, n: int = 40) -> float:
    """Median of n sequential submit -> result round trips of a task doing nothing (ms)."""
    ts = []
    for i in range(n):
        t = time.perf_counter()
        client.submit(_noop, key=f"noop-{i}-{time.time_ns()}").result()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def bench(archive: Path, workers: int, out: Path) -> dict:
    """One from-scratch fleet run on a fresh LocalCluster of `workers` processes."""
    from distributed import Client, LocalCluster

    load0 = os.getloadavg()[0]
    t = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    start_s = time.perf_counter() - t
    try:
        rtt = round_trip_ms(client)
        fr = fleet.run(archive, out, client=client, force=True, figures=False, write=False)
    finally:
        client.close()
        cluster.close()
    n = fr.analysed
    analyse_wall = fr.wall_s
    return {"workers": workers, "n": n, "failed": fr.failed, "start_s": start_s, "rtt_ms": rtt,
            "wall_s": analyse_wall, "task_s": fr.task_s,
            "per_min": 60.0 * n / analyse_wall if analyse_wall > 0 else float("nan"),
            "idle_per_rec_s": (analyse_wall * workers - fr.task_s) / max(n, 1),
            "load": (load0, os.getloadavg()[0])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--machines", type=int, default=8)
    ap.add_argument("--dates", type=int, default=1)
    ap.add_argument("--workers", default="1,2", help="worker counts to run, e.g. 1,2")
    ap.add_argument("--archive", type=Path, help="build here (reused when it exists)")
    ap.add_argument("--cycles", type=int, default=6, help="cycles per recording")
    ap.add_argument("--seed", type=int, default=12)
    a = ap.parse_args(argv)
    counts = [int(w) for w in a.workers.split(",")]
    tmp = tempfile.TemporaryDirectory(prefix="bench_fleet_")
    archive = a.archive or Path(tmp.name) / "archive"
    p = plan(a.machines, a.dates)
    t = time.perf_counter()
    if not (archive.is_dir() and len(fleet.discover(archive)) == len(p)):
        write_archive(archive, p, a.seed, cycles=a.cycles)
    build_s = time.perf_counter() - t
    print(f"archive: {len(p)} recordings ({a.machines} machines x {a.dates} dates, 250 rpm, "
          f"{a.cycles} cycles), built in {build_s:.0f} s; {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f} at start", flush=True)
    results = []
    for w in counts:
        r = bench(archive, w, Path(tmp.name) / f"out_{w}")
        results.append(r)
        print(f"workers {w}: {r['n']} recordings in {r['wall_s']:.1f} s = {r['per_min']:.2f} "
              f"recordings/min ({r['failed']} failed); task time sum {r['task_s']:.1f} s, "
              f"mean {r['task_s'] / max(r['n'], 1):.1f} s; cluster start {r['start_s']:.1f} s; "
              f"trivial task round trip {r['rtt_ms']:.1f} ms; wall x workers - task time = "
              f"{r['idle_per_rec_s']:.2f} s per recording; load average {r['load'][0]:.1f} -> "
              f"{r['load'][1]:.1f}", flush=True)
    base = results[0]
    for r in results[1:]:
        print(f"speed-up {r['workers']} vs {base['workers']} workers: "
              f"{r['per_min'] / base['per_min']:.2f}x")
    need = PLANT_MACHINES * SHIFTS_PER_DAY
    print(f"plant of {PLANT_MACHINES} machines x {SHIFTS_PER_DAY} shifts = {need} recordings a "
          f"day (recordings like these: {a.cycles} cycles at 250 rpm):")
    for r in results:
        per_worker = r["per_min"] / r["workers"]
        print(f"  at the {r['workers']}-worker run's {per_worker:.2f} recordings/min per worker: "
              f"{math.ceil(need / (per_worker * 60 * 24))} worker(s) busy all day "
              f"({need / per_worker / 60:.1f} worker-hours); each shift's {PLANT_MACHINES} "
              f"within 1 hour: {math.ceil(PLANT_MACHINES / (per_worker * 60))} workers")
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
