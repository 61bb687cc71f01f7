"""Benchmark: the finite-difference integrator against solve_ivp on the same equations.

Prints, measured side by side in this one run at 160 and 400 rpm: simulated seconds per wall
second (real-time factor) of our integrator and of solve_ivp, their ratio, and each one's RMS
error of rocker acceleration against a tight reference. Ratios, not absolute times, are the
result: the machine is shared and noisy. Run: .venv/bin/python bench/bench_model.py
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.integrate import solve_ivp

from ked_twin.model.dynamics import rhs_regularized
from ked_twin.model.integrate import C, _run_batch, make_sim, steady_state
from ked_twin.model.machine import nominal
from ked_twin.model.reference import run_reference


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_speed(rpm: float, sim_seconds: float, repeats: int) -> dict[str, float]:
    m = nominal()
    ss = steady_state(m, rpm)
    sim = make_sim(m, rpm)
    n = round(sim.period / sim.dt)
    n_cycles = max(1, round(sim_seconds / sim.period))

    def ours(stride):
        def go():
            sim.set_state(ss.x0, 0.0)
            for _ in range(n_cycles):
                sim.run(n, stride)
                sim.set_state(sim.state(), 0.0)
        return go

    w_ours = best_of(ours(0), repeats)
    w_ours_rec = best_of(ours(1), repeats)
    T = sim.period

    # tight reference for accuracy: the same equations, LSODA at MODEL.md's settings
    ref_sim = make_sim(m, rpm)
    ref_sim.set_state(ss.x0, 0.0)
    t_grid = ss.cycle[:, 0]
    t0 = time.perf_counter()
    ref = run_reference(ref_sim, T, t_eval=t_grid)
    w_ref = time.perf_counter() - t0
    r_ref = rms(ref[:, C["ddgamma5"]])
    err_ours = rms(ss.cycle[:, C["ddgamma5"]]) / r_ref - 1

    # solve_ivp loosened to about our accuracy: the fair peer
    p, tab = sim.p, sim.tab

    def f(t, y):
        return rhs_regularized(t, y, p, tab, 1e-3)

    res = {}
    for rtol in (1e-4, 1e-5, 1e-6):
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0.0, T), ss.x0, method="LSODA", rtol=rtol, atol=rtol * 1e-2,
                        t_eval=t_grid)
        w = time.perf_counter() - t0
        acc = np.array([f(t, y)[9] for t, y in zip(sol.t, sol.y.T, strict=True)])
        res[rtol] = (w, abs(rms(acc) / r_ref - 1))
    # the loosest tolerance that is at least as accurate as ours
    good = [r for r in sorted(res, reverse=True) if res[r][1] <= abs(err_ours)]
    peer_rtol = good[0] if good else min(res)
    return {
        "rpm": rpm,
        "ours_rt": n_cycles * T / w_ours,
        "ours_rec_rt": n_cycles * T / w_ours_rec,
        "ours_err": err_ours,
        "ns_step": w_ours / (n_cycles * n) * 1e9,
        "dt_us": sim.dt * 1e6,
        "ref_rt": T / w_ref,
        "peer_rtol": peer_rtol,
        "peer_rt": T / res[peer_rtol][0],
        "peer_err": res[peer_rtol][1],
    }


def bench_batch(rpm: float, m_sets: int, repeats: int) -> tuple[float, float]:
    """Throughput of _run_batch (parallel over parameter sets) against one-by-one runs."""
    m = nominal()
    sim = make_sim(m, rpm)
    n = round(sim.period / sim.dt)
    J2s = np.linspace(0.5, 3.0, m_sets) * m.J2
    P = np.tile(sim.p, (m_sets, 1))
    P[:, 1] = J2s
    X0 = np.tile(sim.state(), (m_sets, 1))
    _run_batch(P, sim.tab, X0.copy(), 0.0, sim.dt, 10)

    sims = [make_sim(m, rpm, p=P[j].copy()) for j in range(m_sets)]

    def one_by_one():
        for s in sims:
            s.set_state(X0[0], 0.0)
            s.run(n, 0)

    def batch():
        _run_batch(P, sim.tab, X0.copy(), 0.0, sim.dt, n)

    w1 = best_of(one_by_one, repeats)
    wb = best_of(batch, repeats)
    return m_sets * sim.period / w1, m_sets * sim.period / wb


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; every number below measured in this run")
    print(f"{'rpm':>5} {'dt us':>6} {'ns/step':>8} | {'ours xRT':>9} {'(+rec)':>8} {'err':>7} | "
          f"{'LSODA ref xRT':>13} | {'peer rtol':>9} {'xRT':>7} {'err':>7} | "
          f"{'ours/peer':>9} {'ours/ref':>9}")
    for rpm in (160.0, 400.0):
        r = bench_speed(rpm, a.sim_seconds, a.repeats)
        print(f"{rpm:5.0f} {r['dt_us']:6.1f} {r['ns_step']:8.1f} | {r['ours_rt']:9.0f} "
              f"{r['ours_rec_rt']:8.0f} {100 * r['ours_err']:+6.2f}% | {r['ref_rt']:13.2f} | "
              f"{r['peer_rtol']:9.0e} {r['peer_rt']:7.2f} {100 * r['peer_err']:6.2f}% | "
              f"{r['ours_rt'] / r['peer_rt']:8.0f}x {r['ours_rt'] / r['ref_rt']:8.0f}x")
    one, par = bench_batch(160.0, 8, a.repeats)
    print(f"batch of 8 parameter sets at 160 rpm: one by one {one:.0f} xRT, "
          f"_run_batch {par:.0f} xRT ({par / one:.2f}x on {os.cpu_count()} cores)")
    print("xRT: simulated seconds per wall second; err: RMS rocker acceleration vs LSODA "
          "(rtol 1e-8, max step 20 us); peer: the loosest LSODA as accurate as ours")


if __name__ == "__main__":
    main()
