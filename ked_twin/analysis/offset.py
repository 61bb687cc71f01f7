"""The tachometer's offset: the cam angle at which its pulse fires, estimated from a recording.

A once-per-revolution sensor is mounted to a tolerance; a pulse a degree late shifts the whole
measured cycle against the twin's and looks like an effect. The offset is a nuisance parameter
of every fit: found by matching the measured mean cycle to the twin's cycle seen from a pulse
at every whole degree, then refined, with its standard uncertainty. Angles in rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize_scalar

TWO_PI = 2.0 * math.pi


def estimate(model_at: Callable[[float], np.ndarray], target: np.ndarray,
             around: float | None = None, width: float = math.pi) -> tuple[float, float, float]:
    """(offset rad in (-pi, pi], standard uncertainty rad, sse at the optimum).

    model_at(offset) -> the model's cycle on the target's grid seen from a pulse at offset."""
    def cost(phi: float) -> float:
        return float(np.sum((model_at(phi) - target) ** 2))

    centre = 0.0 if around is None else around
    coarse = centre + np.radians(np.arange(-math.degrees(width), math.degrees(width), 1.0))
    costs = [cost(p) for p in coarse]
    i = int(np.argmin(costs))
    h = math.radians(1.0)
    r = minimize_scalar(cost, bounds=(coarse[i] - h, coarse[i] + h), method="bounded",
                        options={"xatol": 1e-5})
    phi = float(r.x) if r.fun <= costs[i] else float(coarse[i])
    best = cost(phi)
    d = math.radians(0.05)
    J = (model_at(phi + d) - model_at(phi - d)) / (2 * d)
    res = target - model_at(phi)
    s2 = float(np.mean(res**2)) * correlation_length(res)
    u = math.sqrt(s2 / max(float(np.sum(J**2)), 1e-300))
    return (phi + math.pi) % TWO_PI - math.pi, u, best


def correlation_length(r: np.ndarray) -> float:
    """Grid points over which the residual stays correlated (its autocorrelation's half width)."""
    r = r - r.mean()
    f = np.fft.rfft(r, 2 * r.size)
    ac = np.fft.irfft(np.abs(f) ** 2)[: r.size]
    if ac[0] <= 0:
        return 1.0
    below = np.nonzero(ac / ac[0] < 0.5)[0]
    return float(max(1, below[0] if below.size else r.size))
