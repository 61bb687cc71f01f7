"""The plant: recordings of "the real machine" from the nominal model plus an optional effect.

Deliberately not the twin: it integrates with scipy's LSODA and a regularized (tanh) friction
law instead of the twin's finite differences with set-valued friction, it adds a sensor
(white noise, a DAQ clock, tachometer jitter), starts anywhere in a cycle, and runs at a speed
that is not a round number. Only its starting state comes from the twin's shooting, as a real
machine would have been running for a while before anyone recorded it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..analysis.recording import Recording
from ..model import effects
from ..model.dynamics import cam_coefficients, rhs_regularized
from ..model.integrate import highest_frequency, steady_state
from ..model.machine import Machine

EPOCH = 1_765_000_000.0  # s: stamps look like wall-clock times


@dataclass(frozen=True)
class PlantConfig:
    """How a recording is made: speed (rpm), length (cycles), DAQ rate (Hz), sensor."""

    rpm: float
    cycles: int = 10
    fs: float = 5000.0
    noise_rel: float = 0.01      # sensor noise rms, relative to the signal's rms
    tacho_jitter_s: float = 5e-6
    v_s: float = 1e-3            # rad/s, the plant's friction regularization
    seed: int = 0


def simulate(m: Machine, cfg: PlantConfig, effect: effects.Effect | None = None) -> Recording:
    """One recording of machine m (with effect) at cfg.rpm, as a Recording in stamp time."""
    rng = np.random.default_rng(cfg.seed)
    m2, p, nodes = effects.apply(m, cfg.rpm, effect)
    ss = steady_state(m2, cfg.rpm, p=p, tab=nodes)
    tab = cam_coefficients(nodes)
    T = 60.0 / cfg.rpm
    t_begin = T * (1.0 + rng.uniform(0.0, 1.0))  # one cycle to settle, then anywhere in a cycle
    t_end = t_begin + cfg.cycles * T + T * rng.uniform(0.05, 0.5)
    t_eval = np.arange(0.0, t_end, 1.0 / cfg.fs)
    max_step = 1.0 / (8.0 * highest_frequency(m2))

    def f(t, y):
        return rhs_regularized(t, y, p, tab, cfg.v_s)

    sol = solve_ivp(f, (0.0, t_eval[-1]), ss.x0, method="LSODA", rtol=1e-7, atol=1e-9,
                    max_step=max_step, t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"plant integration failed: {sol.message}")
    y = sol.y
    dd5 = np.array([f(t, y[:, k])[9] for k, t in enumerate(sol.t)])
    a_t = effects.measure(effect, y[4], dd5, m2.R_a)
    a_t = a_t + rng.normal(0.0, cfg.noise_rel * np.sqrt(np.mean(a_t**2)), a_t.size)
    # tachometer: alpha2 crossing 2*pi*k, located on the samples, plus trigger jitter
    a2 = y[1]
    ks = np.arange(np.ceil(a2[0] / (2 * np.pi)), np.floor(a2[-1] / (2 * np.pi)) + 1)
    tacho = np.interp(ks * 2 * np.pi, a2, sol.t) + rng.normal(0.0, cfg.tacho_jitter_s, ks.size)
    keep = sol.t >= t_begin
    tacho = tacho[(tacho >= t_begin) & (tacho <= t_eval[-1])]
    offset = EPOCH + rng.uniform(0, 1e5)
    return Recording(t=sol.t[keep] + offset, a_t=a_t[keep], tacho=tacho + offset,
                     source=f"plant rpm={cfg.rpm:.3f} seed={cfg.seed}")
