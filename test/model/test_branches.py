"""Branches: the steady responses of the nominal machine at one speed, from several starts."""

import numpy as np

from ked_twin.model.branches import find_branches
from ked_twin.model.machine import nominal


def test_multistable_speed_has_a_periodic_branch_the_rigid_shooting_misses():
    """At 175 rpm shooting from the rigid state lands on a rattling response; a machine run up
    from rest repeats its cycle (MODEL.md's reference settles there)."""
    bs = find_branches(nominal(), 175.0)
    assert len(bs) >= 2
    assert bs[0].periodic and bs[0].change < 0.01
    assert any(not b.periodic for b in bs)
    assert any(b.origin == "shooting from the rigid state" and not b.periodic for b in bs)


def test_single_branch_speed_gives_one_response():
    bs = find_branches(nominal(), 160.0)
    assert len(bs) == 1 and bs[0].periodic
    peak = max(bs[0].peaks)
    assert 1900 < peak < 2300  # MODEL.md: about 2100 rad/s^2 at 160 rpm
    assert np.isfinite(bs[0].x0).all()


def test_a_stalled_shooting_is_replaced_by_a_converged_solve_of_the_same_cycle():
    """At 160.4009 rpm (a nominal recording's measured speed) the shooting from the rigid state
    stalls (its cycle changes by 3 %) a hair off a speed where it converges; the other starts
    reach the same cycle and repeat it: the branch is that one, periodic, not the stall."""
    from ked_twin.analysis.evaluation import STEPS
    from ked_twin.model.integrate import steady_state

    rpm = 160.40088391282484
    stalled = steady_state(nominal(), rpm, steps_per_period=STEPS)
    assert not stalled.periodic and stalled.change > 0.01  # the case this test is about
    bs = find_branches(nominal(), rpm, spp=STEPS)
    assert len(bs) == 1 and bs[0].periodic and bs[0].change < 0.005
    assert bs[0].origin != "shooting from the rigid state"


def test_starts_solved_side_by_side_find_the_same_branches_in_the_same_order():
    """workers only spreads the starts over threads: at a multistable speed the branches, their
    origins and their states are those of the one-thread search, bit for bit."""
    one = find_branches(nominal(), 175.0)
    two = find_branches(nominal(), 175.0, workers=2)
    assert [b.origin for b in two] == [b.origin for b in one]
    assert all(np.array_equal(a.x0, b.x0) for a, b in zip(one, two, strict=True))
