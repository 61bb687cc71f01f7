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
