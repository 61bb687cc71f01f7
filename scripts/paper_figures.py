"""The model's counterparts of the paper's Figs. 5-9, as PNGs in docs/.

    .venv/bin/python scripts/paper_figures.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ked_twin.analysis.compare import align_to_tacho
from ked_twin.model.integrate import C, steady_state
from ked_twin.model.machine import nominal

OUT = Path(__file__).resolve().parents[1] / "docs"


def theory(m, rpm, t):
    om = rpm * np.pi / 30
    _, _, dtc = m.cam_law.evaluate(om * t)
    return m.tau_b * dtc * om**2


def main() -> None:
    m = nominal()
    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    for ax, rpm, fig_no in ((axes[0, 0], 160.0, 5), (axes[0, 1], 400.0, 6)):
        ss = steady_state(m, rpm)
        tau, rows, _ = align_to_tacho(ss.cycle, rpm)
        acc = rows[:, C["ddgamma5"]]
        ax.plot(tau, theory(m, rpm, tau), color="0.6", lw=1, label="rigid mechanism (cam law)")
        ax.plot(tau, acc, color="C3", lw=1, label="5-DOF model")
        ax.set_title(f"rocker acceleration, one cycle at {rpm:.0f} rpm (cf. Fig. {fig_no})")
    ss = steady_state(m.with_(rigid_drive=True), 160.0)
    tau, rows, _ = align_to_tacho(ss.cycle, 160.0)
    acc = rows[:, C["ddgamma5"]]
    axes[1, 0].plot(tau, theory(m, 160.0, tau), color="0.6", lw=1, label="rigid mechanism")
    axes[1, 0].plot(tau, acc, color="C0", lw=1, label="3-DOF, rigid drive")
    axes[1, 0].set_title("3-DOF model with the camshaft at nominal speed (cf. Fig. 8)")
    ss = steady_state(m.with_(g3=0.002), 400.0)
    tau, rows, _ = align_to_tacho(ss.cycle, 400.0)
    acc = rows[:, C["ddgamma5"]]
    axes[1, 1].plot(tau, acc, color="C1", lw=1, label="g3 = 0.002 rad")
    axes[1, 1].set_title("cam-roller backlash at 400 rpm (cf. Fig. 9)")
    for ax in axes.ravel():
        ax.set_xlabel("time from the tachometer pulse [s]")
        ax.set_ylabel("rad/s$^2$")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(OUT / "rocker_acceleration.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    for J2f, label in ((1.0, "nominal J2"), (3.0, "J2 tripled (30 cycles: no repeating cycle)")):
        ss = steady_state(m.with_(J2=J2f * m.J2), 160.0, check_cycles=30 if J2f > 1 else 2)
        for k, c in enumerate(ss.cycles[-10:]):
            t = c[:, 0] - c[0, 0]
            ax.plot(t, c[:, C["dalpha2"]] * 30 / np.pi, lw=0.8,
                    color="C3" if J2f == 1 else "C0", label=label if k == 0 else None)
    ax.axhline(160.0, color="0.5", lw=0.8, ls="--", label="nominal speed")
    ax.set_xlabel("time in the cycle [s]")
    ax.set_ylabel("camshaft speed [rpm]")
    ax.set_title("camshaft speed over one cycle at 160 rpm (cf. Fig. 7)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(OUT / "camshaft_speed.png", dpi=90)
    plt.close(fig)
    print(f"wrote {OUT / 'rocker_acceleration.png'} and {OUT / 'camshaft_speed.png'}")


if __name__ == "__main__":
    main()
