"""The simplified linear model of MODEL.md (Table 1): natural frequencies and mode shapes.

No damping, backlash, friction or Hertzian compliance; every inertia and stiffness reduced
to the rocker axis with a constant cam coupling ratio tau_c: camshaft-axis quantities are
divided by (tau_c*tau_b)^2, follower-axis ones by tau_b^2. The motor end of element 1 is fixed.
Frequencies in Hz.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

from .machine import Machine


def reduced_chain(m: Machine, k3: float, tau_c: float) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness matrices (rocker axis) of ground-k1-J1-k2-J2-k3-J3-k4-J4-k5-J5."""
    rc = (tau_c * m.tau_b) ** 2
    rf = m.tau_b**2
    Jr = np.array([m.J1 / rc, m.J2 / rc, m.J3 / rf, m.J4, m.J5])
    kr = np.array([m.k1 / rc, m.k2 / rc, k3 / rf, m.k4, m.k5])
    K = np.zeros((5, 5))
    K[0, 0] = kr[0]
    for i in range(1, 5):
        K[i - 1, i - 1] += kr[i]
        K[i, i] += kr[i]
        K[i - 1, i] -= kr[i]
        K[i, i - 1] -= kr[i]
    return np.diag(Jr), K


def natural_frequencies(m: Machine, k3: str | float = "high",
                        tau_c: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(f_n in Hz ascending, mode shapes as columns, max-normalized) of the simplified model.

    k3: "low", "high" or a value in N m/rad; tau_c defaults to CamLaw.tau_c_average.
    """
    k3v = {"low": m.k3_low, "high": m.k3_high}.get(k3, k3) if isinstance(k3, str) else float(k3)
    tc = m.cam_law.tau_c_average if tau_c is None else tau_c
    M, K = reduced_chain(m, float(k3v), tc)
    w2, phi = eigh(K, M)
    phi = phi / np.abs(phi).max(axis=0)
    return np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi), phi
