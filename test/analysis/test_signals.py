"""Signal tools: dB spectra, order spectra, computed order tracking, cycle averaging."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.analysis.signals import (
    amplitude_spectrum_db,
    cam_angle,
    cut_cycles,
    cycle_average,
    order_spectrum,
)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.1, 1e4), st.integers(5, 200))
def test_db_spectrum_reads_the_amplitude(amp, bin_):
    fs, n = 2000.0, 4000
    f = bin_ * fs / n
    t = np.arange(n) / fs
    freqs, db = amplitude_spectrum_db(amp * np.sin(2 * np.pi * f * t), fs)
    k = int(np.argmin(np.abs(freqs - f)))
    assert db[k] == pytest.approx(20 * math.log10(amp), abs=0.1)


def test_order_spectrum_finds_the_order():
    n, cycles = 360, 4
    ang = np.arange(n * cycles) * 2 * np.pi / n
    amp = order_spectrum(3.0 * np.cos(7 * ang) + 1.0, n)
    orders, a = amp
    assert orders[np.argmax(a[1:]) + 1] == 7.0
    assert a[np.argmax(a[1:]) + 1] == pytest.approx(3.0)
    assert a[0] == pytest.approx(1.0)


def test_order_tracking_follows_a_varying_speed():
    """Pulses of a camshaft slowing down: angle-resampled cycles of a cam-angle signal agree."""
    # angle(t) = 2*pi*(2 t - 0.1 t^2): the speed drops 10 % over 1 s
    t = np.linspace(0.0, 2.0, 40001)
    angle = 2 * np.pi * (2 * t - 0.1 * t**2)
    x = np.sin(5 * angle)  # a 5th-order signal, locked to the cam angle
    k = np.arange(0, 4)
    pulses = np.interp(2 * np.pi * k, angle, t)
    ang = cam_angle(t, pulses)
    ok = np.isfinite(ang)
    assert np.abs(ang[ok] - angle[ok]).max() < 0.05
    by_angle = cut_cycles(t, x, pulses, 360, by="angle")
    by_time = cut_cycles(t, x, pulses, 360, by="time")
    ref = np.sin(5 * np.arange(360) * 2 * np.pi / 360)
    assert np.abs(by_angle - ref).max() < 0.1
    # cutting by time does not follow the speed change inside a cycle as closely
    assert np.abs(by_time - ref).max() > np.abs(by_angle - ref).max()


def test_cycle_average_and_spread():
    base = np.sin(np.linspace(0, 2 * np.pi, 100, endpoint=False))
    cycles = np.array([base, base * 1.1, base * 0.9])
    mean, spread = cycle_average(cycles)
    assert np.allclose(mean, base)
    assert spread == pytest.approx(math.sqrt((0.01 + 0.01) / 3), rel=1e-6)
