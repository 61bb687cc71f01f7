"""Table 1: the simplified linear model's natural frequencies against the paper's."""

import numpy as np
import pytest

from ked_twin.model.machine import nominal
from ked_twin.model.modal import natural_frequencies, reduced_chain

PAPER_LOW = [5.6, 13.8, 131.7, 367.5, 938.6]   # the lower end of each Table 1 range (Hz)
PAPER_HIGH = [6.0, 14.2, 163.7, 422.5, 939.4]


def test_table1_within_3_percent():
    m = nominal()
    lo, _ = natural_frequencies(m, "low")
    hi, _ = natural_frequencies(m, "high")
    for f, a, b in zip(np.minimum(lo, hi), PAPER_LOW, PAPER_HIGH, strict=False):
        assert a * 0.97 <= f <= b * 1.03
    assert lo[2] == pytest.approx(131.7, rel=0.03) and hi[2] == pytest.approx(163.7, rel=0.03)
    assert lo[3] == pytest.approx(367.5, rel=0.03) and hi[3] == pytest.approx(422.5, rel=0.03)


def test_low_modes_live_in_the_drive():
    """The first two modes are the transmission's (J1, J2): the paper's reason to tune k1, k2."""
    m = nominal()
    _, phi = natural_frequencies(m, "high")
    M, _ = reduced_chain(m, m.k3_high, m.cam_law.tau_c_average)
    ke = np.diag(M)[:, None] * phi**2
    share = ke[:2].sum(axis=0) / ke.sum(axis=0)
    assert share[0] > 0.5 and share[1] > 0.5
    assert share[2:].max() < 0.1


def test_k3_moves_only_the_upper_modes():
    m = nominal()
    lo, _ = natural_frequencies(m, "low")
    hi, _ = natural_frequencies(m, "high")
    assert np.allclose(lo[:2], hi[:2], rtol=0.01)
    assert hi[2] > 1.2 * lo[2]
