"""The tachometer offset: found at any mounting angle, and never taken for an effect."""

import math

import numpy as np
import pytest

from ked_twin.analysis import offset
from ked_twin.analysis.evaluation import Evaluator
from ked_twin.model.machine import nominal


@pytest.mark.parametrize("deg", [1.0, 3.0, 10.0, -90.0])
def test_offset_of_a_cycle_is_found(deg):
    ev = Evaluator(nominal(), 250.0, 1200)
    rng = np.random.default_rng(int(abs(deg) * 10))
    target = ev.nominal_at(math.radians(deg))
    target = target + rng.normal(0.0, 0.003 * np.sqrt(np.mean(target**2)), target.size)
    phi, u, _ = offset.estimate(ev.nominal_at, target)
    assert math.degrees(phi) == pytest.approx(deg, abs=0.05)
    assert 0 < math.degrees(u) < 0.05
