"""The tachometer's offset: the cam angle at which its pulse fires, estimated from a recording.

A once-per-revolution sensor is mounted to a tolerance; a pulse a degree late shifts the whole
measured cycle against the twin's and looks like an effect. The offset is a nuisance parameter
of every fit: found by matching the measured mean cycle to the twin's cycle seen from a pulse
at every instant of its grid (one correlation), the best few exactly, then refined, with its
standard uncertainty. Angles in rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize_scalar

TWO_PI = 2.0 * math.pi
COARSE_KEEP = 4  # distinct coarse minima (5 deg apart) costed exactly


def estimate(model_at: Callable[[float], np.ndarray], target: np.ndarray,
             around: float | None = None, width: float = math.pi) -> tuple[float, float, float]:
    """(offset rad in (-pi, pi], standard uncertainty rad, sse at the optimum).

    model_at(offset) -> the model's cycle on the target's grid seen from a pulse at offset."""
    def cost(phi: float) -> float:
        return float(np.sum((model_at(phi) - target) ** 2))

    centre = 0.0 if around is None else around
    # coarse: a pulse d rad later sees the cycle d / 2 pi of a cycle later, nearly a circular
    # shift of the cycle seen from the centre (the camshaft's speed hardly varies), so every
    # shift on the grid is costed at once; the best few are costed exactly, and the search is
    # redone from the best within a few degrees, where the shift is closer still
    best_phi, best_cost = centre, cost(centre)
    for w in (width, math.radians(5.0)):
        for p in (centre + c for c in _shifts(model_at(centre), target, w)):
            c = cost(p)
            if c < best_cost:
                best_phi, best_cost = p, c
        centre = best_phi
    h = math.radians(1.0)
    r = minimize_scalar(cost, bounds=(centre - h, centre + h), method="bounded",
                        options={"xatol": 1e-5})
    phi = float(r.x) if r.fun <= best_cost else centre
    best = cost(phi)
    d = math.radians(0.05)
    J = (model_at(phi + d) - model_at(phi - d)) / (2 * d)
    res = target - model_at(phi)
    s2 = float(np.mean(res**2)) * correlation_length(res)
    u = math.sqrt(s2 / max(float(np.sum(J**2)), 1e-300))
    return (phi + math.pi) % TWO_PI - math.pi, u, best


def _shifts(base: np.ndarray, target: np.ndarray, width: float) -> list[float]:
    """The best few circular shifts (rad, within width, 5 deg apart) of base onto target."""
    n = base.size
    k = np.arange(n)
    k[k > n // 2] -= n
    d_phi = TWO_PI * k / n
    xc = np.fft.irfft(np.fft.rfft(base) * np.conj(np.fft.rfft(target)), n)
    approx = np.where(np.abs(d_phi) <= width, -xc, np.inf)
    out: list[float] = []
    for j in np.argsort(approx):
        if not np.isfinite(approx[j]) or len(out) == COARSE_KEEP:
            break
        if all(abs(math.remainder(d_phi[j] - c, TWO_PI)) > math.radians(5.0) for c in out):
            out.append(float(d_phi[j]))
    return out


def correlation_length(r: np.ndarray) -> float:
    """Grid points over which the residual stays correlated (its autocorrelation's half width)."""
    r = r - r.mean()
    f = np.fft.rfft(r, 2 * r.size)
    ac = np.fft.irfft(np.abs(f) ** 2)[: r.size]
    if ac[0] <= 0:
        return 1.0
    below = np.nonzero(ac / ac[0] < 0.5)[0]
    return float(max(1, below[0] if below.size else r.size))
