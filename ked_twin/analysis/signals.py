"""Signal tools: spectra in dB and in orders, angular resampling, cycle cutting and averaging.

Time in s, frequency in Hz, camshaft angle in rad from the cycle start (tachometer instant).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

TWO_PI = 2.0 * np.pi


def amplitude_spectrum_db(x: np.ndarray, fs: float, ref: float = 1.0,
                          window: str = "hann") -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of x (sampled at fs Hz) in dB re `ref`: (f Hz, dB).

    Window-corrected so a sinusoid of amplitude A reads 20*log10(A/ref) at its bin.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    w = np.hanning(n) if window == "hann" else np.ones(n)
    X = np.fft.rfft((x - x.mean()) * w)
    amp = 2.0 * np.abs(X) / w.sum()
    return np.fft.rfftfreq(n, 1.0 / fs), 20.0 * np.log10(np.maximum(amp, 1e-300) / ref)


def order_spectrum(x_angle: np.ndarray, n_per_cycle: int) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude per order of the camshaft speed of an angle-sampled signal: (orders, amplitude).

    x_angle holds whole cycles, n_per_cycle samples each (no window: the signal is periodic
    in the cycle when it repeats).
    """
    x = np.asarray(x_angle, dtype=float)
    n_cyc = x.size // n_per_cycle
    x = x[: n_cyc * n_per_cycle]
    X = np.fft.rfft(x) / x.size
    amp = np.abs(X) * 2.0
    amp[0] /= 2.0
    return np.arange(X.size) / n_cyc, amp


def cam_angle(t: np.ndarray, tacho: np.ndarray) -> np.ndarray:
    """Camshaft angle (rad, unwrapped, 0 at the first pulse) at times t from once-per-rev pulses.

    A cubic spline through (pulse time, 2*pi*k): the speed is taken smooth between pulses.
    Outside the pulses the angle is NaN.
    """
    tacho = np.asarray(tacho, dtype=float)
    if tacho.size < 2:
        raise ValueError("need at least two tachometer pulses")
    spl = CubicSpline(tacho, TWO_PI * np.arange(tacho.size))
    t = np.asarray(t, dtype=float)
    out = spl(t)
    out[(t < tacho[0]) | (t > tacho[-1])] = np.nan
    return out


def cut_cycles(t: np.ndarray, x: np.ndarray, tacho: np.ndarray, n_per_cycle: int,
               by: str = "time") -> np.ndarray:
    """Whole cycles between consecutive pulses, as rows of n_per_cycle samples.

    by="time": each cycle on n uniform instants of its own duration (what a twin run at the
    cycle's measured speed and phase compares with); by="angle": computed order tracking on the
    spline cam angle of `cam_angle`.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    tacho = np.asarray(tacho, dtype=float)
    rows = []
    if by == "angle":
        ang = cam_angle(t, tacho)
        ok = np.isfinite(ang)
        grid = np.arange(n_per_cycle) / n_per_cycle
        for k in range(tacho.size - 1):
            rows.append(np.interp(TWO_PI * (k + grid), ang[ok], x[ok]))
    else:
        for k in range(tacho.size - 1):
            tk = tacho[k] + (tacho[k + 1] - tacho[k]) * np.arange(n_per_cycle) / n_per_cycle
            rows.append(np.interp(tk, t, x))
    return np.array(rows).reshape(-1, n_per_cycle)


def cycle_average(cycles: np.ndarray) -> tuple[np.ndarray, float]:
    """Mean cycle and the cycle-to-cycle spread (rms of deviations / rms of the mean)."""
    cycles = np.atleast_2d(cycles)
    mean = cycles.mean(axis=0)
    spread = float(np.sqrt(np.mean((cycles - mean) ** 2)) / max(np.sqrt(np.mean(mean**2)), 1e-300))
    return mean, spread
