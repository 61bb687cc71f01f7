"""Cam laws: segments of standard motion laws -> B(alpha2), tau_c, dtau_c.

A cam law is a list of segments tiling one camshaft revolution. Each rise or return uses a
normalized law s(u), u in [0, 1], s(0) = 0, s(1) = 1, with zero velocity and acceleration
at both ends (dwell-rise-dwell laws). Units: alpha2 in rad (camshaft), B in rad (follower),
tau_c = dB/dalpha2 (rad/rad), dtau_c = d2B/dalpha2^2 (1/rad).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


class NormalizedLaw:
    """s(u) and its first three derivatives for u in [0, 1]; vectorized over u."""

    name: str = ""

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


class SinePiecesLaw(NormalizedLaw):
    """A law whose acceleration is piecewise A*sin(omega*(u - u0) + phi) (omega = 0: constant).

    Modified trapezoid, modified sine and cycloidal are all of this form; velocity and
    displacement are integrated analytically piece by piece and A is fixed by s(1) = 1.
    """

    def __init__(self, name: str, pieces: list[tuple[float, float, float, float]]):
        self.name = name
        self.pieces = pieces  # (u_start, u_end, omega, phi)
        v0 = s0 = 0.0
        starts = []
        for u0, u1, om, ph in pieces:
            starts.append((v0, s0))
            dv, ds = self._integrals(u1 - u0, om, ph, v0)
            v0, s0 = v0 + dv, s0 + ds
        self.A = 1.0 / s0
        self._starts = [(self.A * v, self.A * s) for v, s in starts]

    @staticmethod
    def _integrals(tau, om, ph, v0):
        """Velocity and displacement gained over tau of a unit-amplitude piece."""
        if om == 0.0:
            c = math.sin(ph)
            return c * tau, v0 * tau + 0.5 * c * tau * tau
        dv = (math.cos(ph) - np.cos(om * tau + ph)) / om
        ds = v0 * tau + math.cos(ph) * tau / om - (np.sin(om * tau + ph) - math.sin(ph)) / om**2
        return dv, ds

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=float)
        s = np.zeros_like(u)
        v = np.zeros_like(u)
        a = np.zeros_like(u)
        j = np.zeros_like(u)
        A = self.A
        for (u0, u1, om, ph), (vs, ss) in zip(self.pieces, self._starts, strict=False):
            m = (u >= u0) & (u <= u1)
            tau = u[m] - u0
            if om == 0.0:
                c = math.sin(ph)
                a[m] = A * c
                v[m] = vs + A * c * tau
                s[m] = ss + vs * tau + 0.5 * A * c * tau**2
                j[m] = 0.0
            else:
                a[m] = A * np.sin(om * tau + ph)
                j[m] = A * om * np.cos(om * tau + ph)
                v[m] = vs + A * (math.cos(ph) - np.cos(om * tau + ph)) / om
                s[m] = (ss + vs * tau + A * math.cos(ph) * tau / om
                        - A * (np.sin(om * tau + ph) - math.sin(ph)) / om**2)
        return s, v, a, j


class PolynomialLaw(NormalizedLaw):
    """s(u) = sum c_n u^n: the 3-4-5 and 4-5-6-7 polynomials."""

    def __init__(self, name: str, coeffs: dict[int, float]):
        self.name = name
        self.p = np.polynomial.Polynomial([coeffs.get(n, 0.0) for n in range(max(coeffs) + 1)])

    def eval(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=float)
        d1, d2 = self.p.deriv(1), self.p.deriv(2)
        return self.p(u), d1(u), d2(u), self.p.deriv(3)(u)


_PI = math.pi
LAWS: dict[str, NormalizedLaw] = {
    "modified_trapezoid": SinePiecesLaw("modified_trapezoid", [
        (0.0, 0.125, 4 * _PI, 0.0),
        (0.125, 0.375, 0.0, _PI / 2),
        (0.375, 0.625, 4 * _PI, _PI / 2),
        (0.625, 0.875, 0.0, -_PI / 2),
        (0.875, 1.0, 4 * _PI, -_PI / 2),
    ]),
    "modified_sine": SinePiecesLaw("modified_sine", [
        (0.0, 0.125, 4 * _PI, 0.0),
        (0.125, 0.875, 4 * _PI / 3, _PI / 2),
        (0.875, 1.0, 4 * _PI, -_PI / 2),
    ]),
    "cycloidal": SinePiecesLaw("cycloidal", [(0.0, 1.0, 2 * _PI, 0.0)]),
    "poly345": PolynomialLaw("poly345", {3: 10.0, 4: -15.0, 5: 6.0}),
    "poly4567": PolynomialLaw("poly4567", {4: 35.0, 5: -84.0, 6: 70.0, 7: -20.0}),
}
SEGMENT_TYPES = (*LAWS, "dwell")


@dataclass(frozen=True)
class Segment:
    """One piece of the cam law: from_deg..to_deg of camshaft angle, lift_from -> lift_to (rad)."""

    type: str
    from_deg: float
    to_deg: float
    lift_from: float
    lift_to: float


@dataclass(frozen=True)
class CamLaw:
    """B(alpha2) over one revolution, made of segments that tile 0..360 deg."""

    segments: tuple[Segment, ...]

    def evaluate(self, alpha2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """B (rad), tau_c (-), dtau_c (1/rad) at camshaft angles alpha2 (rad, any range)."""
        a = np.mod(np.asarray(alpha2, dtype=float), TWO_PI)
        B = np.zeros_like(a)
        tc = np.zeros_like(a)
        dtc = np.zeros_like(a)
        deg = np.degrees(a)
        for seg in self.segments:
            m = (deg >= seg.from_deg) & (deg < seg.to_deg)
            if seg.type == "dwell":
                B[m] = seg.lift_from
                continue
            beta = math.radians(seg.to_deg - seg.from_deg)
            h = seg.lift_to - seg.lift_from
            u = (deg[m] - seg.from_deg) / (seg.to_deg - seg.from_deg)
            s, v, acc, _ = LAWS[seg.type].eval(u)
            B[m] = seg.lift_from + h * s
            tc[m] = h * v / beta
            dtc[m] = h * acc / beta**2
        return B, tc, dtc

    @functools.lru_cache(maxsize=32)  # noqa: B019  (laws are few, frozen and shared)
    def _table(self, n: int) -> np.ndarray:
        a = np.arange(n) * (TWO_PI / n)
        t = np.column_stack(self.evaluate(a))
        t.flags.writeable = False
        return t

    def table(self, n: int = 3600) -> np.ndarray:
        """Nodes (n, 3) of B, tau_c, dtau_c on a uniform grid of one revolution.

        The integration kernel interpolates these with quintic Hermite polynomials, so an
        effect (a profile bump) can be added to the table without touching the kernel.
        A fresh copy each call: callers may change it.
        """
        return self._table(n).copy()

    @functools.cached_property
    def tau_c_range(self) -> tuple[float, float]:
        _, tc, _ = self.evaluate(np.linspace(0.0, TWO_PI, 36001))
        return float(tc.min()), float(tc.max())

    @functools.cached_property
    def tau_c_average(self) -> float:
        """RMS of tau_c over the rises and returns: the constant ratio of the simplified model.

        The plain mean of tau_c over a cycle is zero (B is periodic); the RMS over the moving
        segments keeps the mean kinetic energy the follower side adds to the camshaft.
        """
        _, tc, _ = self.evaluate(np.linspace(0.0, TWO_PI, 36000, endpoint=False))
        moving = np.abs(tc) > 1e-12
        return float(np.sqrt(np.mean(tc[moving] ** 2)))
