"""The residual (measured minus twin) and its signature: where, which orders, what it follows.

Inputs are cycles on N uniform instants from the tachometer instant (rad/s^2), the nominal
twin's cycle on the same grid, and the twin's camshaft angle and rocker state there.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, hilbert, sosfiltfilt

BANDS_HZ = ((0, 20), (20, 100), (100, 200), (200, 500), (500, 5000))


def signature(residual: np.ndarray, measured: np.ndarray, rpm: float, alpha2: np.ndarray,
              gamma5: np.ndarray, dgamma5: np.ndarray | None = None) -> dict:
    """A JSON-ready description of a mean-cycle residual."""
    n = residual.size
    T = 60.0 / rpm
    fs = n / T
    rms_r = float(np.sqrt(np.mean(residual**2)))
    rms_m = float(np.sqrt(np.mean(measured**2)))
    # where: residual energy per 30 deg sector of camshaft angle
    sector = (np.degrees(alpha2) // 30).astype(int) % 12
    energy = np.bincount(sector, weights=residual**2, minlength=12)
    share = energy / max(energy.sum(), 1e-300)
    # which orders of the camshaft speed, and which frequency bands
    X = np.fft.rfft(residual) / n * 2
    amp = np.abs(X)
    amp[0] /= 2
    top = np.argsort(amp[1:])[::-1][:5] + 1
    power = np.abs(X) ** 2
    freqs = np.arange(X.size) / T
    bands = {f"{lo}-{hi} Hz": float(power[(freqs >= lo) & (freqs < hi)].sum() /
                                   max(power.sum(), 1e-300)) for lo, hi in BANDS_HZ}
    # what it follows: correlation with functions of the rocker state
    follow = {"sin(gamma5)": np.sin(gamma5), "cos(gamma5)": np.cos(gamma5),
              "gamma5": gamma5}
    if dgamma5 is not None:
        follow["sign(dgamma5)"] = np.sign(dgamma5)
    corr = {k: float(np.corrcoef(residual, v)[0, 1]) if np.std(v) > 0 else 0.0
            for k, v in follow.items()}
    # impacts: the envelope of the residual above 300 Hz, peak over rms
    hi = min(0.45 * fs, 1500.0)
    crest = 0.0
    if hi > 300.0:
        sos = butter(4, [300.0, hi], btype="band", fs=fs, output="sos")
        env = np.abs(hilbert(sosfiltfilt(sos, np.tile(residual, 3))[n:2 * n]))
        crest = float(env.max() / max(np.sqrt(np.mean(env**2)), 1e-300))
    return {
        "rms_rad_s2": rms_r,
        "relative_rms": rms_r / max(rms_m, 1e-300),
        "where_cam_angle_deg": {f"{30 * i}-{30 * i + 30}": round(float(s), 4)
                                for i, s in enumerate(share)},
        "peak_at_cam_angle_deg": float(np.degrees(alpha2[int(np.argmax(np.abs(residual)))])),
        "top_orders": [{"order": int(k), "amplitude_rad_s2": float(amp[k])} for k in top],
        "bands": bands,
        "correlation": corr,
        "impact_crest_factor": crest,
        # a Gaussian residual's envelope has a crest near 3-4; shocks stand well above it and
        # carry a real share of the energy above 200 Hz
        "impulsive": crest > 6.0 and bands["200-500 Hz"] + bands["500-5000 Hz"] > 0.1,
    }


def describe(sig: dict) -> str:
    """One line for a human: the signature's gist."""
    where = max(sig["where_cam_angle_deg"], key=sig["where_cam_angle_deg"].get)
    orders = ", ".join(str(o["order"]) for o in sig["top_orders"][:3])
    band = max(sig["bands"], key=sig["bands"].get)
    follow = max(sig["correlation"], key=lambda k: abs(sig["correlation"][k]))
    r = sig["correlation"][follow]
    follows = (f"follows {follow} (r = {r:+.2f})" if abs(r) > 0.3
               else "follows no function of the rocker's state")
    return (f"residual {100 * sig['relative_rms']:.1f} % of the signal, most of it at cam "
            f"angle {where} deg, orders {orders}, band {band}; {follows}"
            + ("; impulsive" if sig["impulsive"] else ""))
