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
    """At 226.8 rpm the shooting from the rigid state stalls (its cycle changes by 2 %) a hair
    off a speed where it converges (a nominal recording's measured 160.4009 rpm was such a
    speed under the earlier contact solver); a run-up from rest reaches the cycle and repeats
    it: the branch is that one, periodic, not the stall."""
    from ked_twin.analysis.evaluation import STEPS
    from ked_twin.model.integrate import steady_state

    rpm = 226.8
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


def test_each_belt_is_started_on_its_other_flanks():
    """flank_starts moves one coordinate (gamma4 with gamma5 along) by FLANK_SHIFT of a belt's
    backlash either way, nothing else; under the rigid drive only gamma4."""
    from ked_twin.model.branches import FLANK, FLANK_SHIFT, flank_starts

    m = nominal()
    x = np.linspace(0.1, 1.0, 10)
    starts = flank_starts(m, x)
    assert len(starts) == 6
    for (origin, y), (moved, gap) in zip(starts, [([0], m.g1)] * 2 + [([1], m.g2)] * 2
                                          + [([3, 4], m.g4)] * 2, strict=True):
        d = y - x
        assert np.allclose(np.abs(d[moved]), FLANK_SHIFT * gap)
        assert np.all(np.delete(d, moved) == 0.0)
        assert origin.startswith(FLANK)
    rigid = flank_starts(m.with_(rigid_drive=True), x)
    assert [o for o, _ in rigid] == [o for o, _ in starts[4:]]


def test_a_belt_on_its_other_flank_repeats_where_no_other_start_does():
    """At 150 rpm every start but the belts' flanks lands on a response that does not repeat
    (3-30 % from cycle to cycle), while the plant, an independent integration of MODEL.md,
    repeats its cycle: started with belt 2 or 4 on its other flanks, the twin repeats too and
    meets the plant within 1 %."""
    from ked_twin.analysis.evaluation import STEPS, align
    from ked_twin.model.branches import FLANK
    from ked_twin.plant.plant import steady_cycle

    rpm = 150.0
    bs = find_branches(nominal(), rpm, spp=STEPS, workers=2)
    periodic = [b for b in bs if b.periodic]
    assert periodic and all(b.origin.startswith(FLANK) for b in periodic)
    assert any(not b.periodic and not b.origin.startswith(FLANK) for b in bs)
    plant = steady_cycle(rpm, [], n=720)
    assert plant.converged
    for b in periodic:
        acc = align(b.steady.cycle, rpm, 0.0, 720)[0]
        err = np.sqrt(np.mean((acc - plant.ddgamma5) ** 2)) / np.sqrt(np.mean(plant.ddgamma5**2))
        assert err < 0.01
