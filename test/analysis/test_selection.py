"""Selection's pair search, on a plant recording: what it scans and what it keeps underneath."""

import numpy as np

from ked_twin.analysis.pipeline import attach_twins, experiments_of
from ked_twin.analysis.recording import make_recording
from ked_twin.analysis.selection import _profile_scan, pooled
from ked_twin.model.effects import Effect
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate


def test_profile_scan_moves_the_first_size_with_an_offset_underneath():
    """A process load and an unbalance, the load given 1.5x its torque: the scan of the first
    effect's size brings it back towards the truth with the unbalance refitted on each,
    and the tachometer offset refitted with the first stays underneath, as it was (before, a
    model with an offset was returned unscanned)."""
    load = {"torque": 1.2, "from_deg": 230.0, "to_deg": 270.0}
    rec = simulate(PlantConfig(rpm=280.0, cycles=6, seed=71, noise_rel=0.003),
                   [{"name": "process_load", "parameters": load},
                    {"name": "rocker_unbalance", "parameters": {"torque": 0.6, "phase": 1.0}}])
    exps, _ = experiments_of(make_recording(rec.t, rec.a_t, rec.tacho, "plant"),
                             nominal().R_a, "plant")
    attach_twins(exps, nominal(), lambda _s: None)
    off = Effect("tacho_offset", {"deg": 0.0})
    wrong = 1.5 * load["torque"]
    model = (off, Effect("process_load", {**load, "torque": wrong}),
             Effect("rocker_unbalance", {"torque": 0.3, "phase": 0.5}))
    out = _profile_scan(exps, model, cheap=True)
    assert [e.name for e in out] == ["tacho_offset", "process_load", "rocker_unbalance"]
    assert out[0] == off
    assert abs(out[1].parameters["torque"] - load["torque"]) < 0.1 * load["torque"], out
    assert pooled(exps, "fit", out, weighted=True)[0] < pooled(exps, "fit", model,
                                                               weighted=True)[0]
    assert np.isfinite(out[2].parameters["torque"])


def test_a_play_raises_the_floor_and_an_unbalance_does_not():
    """What a taken effect adds to the twin's own step sensitivity (its answer at twice the
    steps) is the floor for the next: a play's impacts move the twin's cycle by a few percent,
    more than the nominal twin's own (here 0.8 %), and an unbalance not at all (a friction took
    77 % of what a lone play left, which was the impacts' mismatch, not a second fault)."""
    import math

    from ked_twin.analysis.selection import MODEL_FLOOR, step_floor2

    g3 = 0.00226
    rec = simulate(PlantConfig(rpm=259.0, cycles=6, seed=9, noise_rel=0.003),
                   [{"name": "cam_backlash", "parameters": {"g3": g3}}])
    exps, _ = experiments_of(make_recording(rec.t, rec.a_t, rec.tacho, "plant"),
                             nominal().R_a, "plant")
    attach_twins(exps, nominal(), lambda _s: None)
    play = step_floor2(exps, (Effect("cam_backlash", {"g3": g3}),))
    unbalance = step_floor2(exps, (Effect("rocker_unbalance", {"torque": 0.9, "phase": 2.1}),))
    assert math.sqrt(play) > 0.3 * MODEL_FLOOR, play
    assert math.sqrt(unbalance) < 0.3 * math.sqrt(play), (play, unbalance)
