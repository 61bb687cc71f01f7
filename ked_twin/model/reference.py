"""The same equations through scipy's solve_ivp: the oracle of the tests and the benchmark's peer.

Friction is regularized, sign(v) -> tanh(v / v_s), as MODEL.md's independent reference does
(LSODA, rtol 1e-8, max step 20 us, v_s = 1e-3 rad/s). The right-hand side is the compiled
`dynamics.rhs_regularized`, so the comparison measures the integration scheme, not Python.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .dynamics import rhs_regularized
from .integrate import NCOL, C, Sim

V_S = 1e-3  # rad/s


def run_reference(sim: Sim, t_end: float, t_eval: np.ndarray | None = None, v_s: float = V_S,
                  method: str = "LSODA", rtol: float = 1e-8, atol: float = 1e-10,
                  max_step: float = 20e-6) -> np.ndarray:
    """Integrate from the sim's state and time to t_end; rows of integrate.COLS at t_eval.

    The sim's state is advanced to t_end. ddgamma5 is evaluated from the right-hand side;
    T3 and T4 are not recorded (NaN).
    """
    p, tab = sim.p, sim.tab

    def f(t, y):
        return rhs_regularized(t, y, p, tab, v_s)

    y0 = sim.state()
    sol = solve_ivp(f, (sim.t, t_end), y0, method=method, rtol=rtol, atol=atol,
                    max_step=max_step, t_eval=t_eval, dense_output=False)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    out = np.full((sol.t.size, NCOL), np.nan)
    out[:, 0] = sol.t
    out[:, 1:11] = sol.y.T
    for k in range(sol.t.size):
        out[k, C["ddgamma5"]] = f(sol.t[k], sol.y[:, k])[9]
    sim.set_state(sol.y[:, -1], float(sol.t[-1]))
    return out

