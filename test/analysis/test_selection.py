"""Selection's pair search, on a plant recording: what it scans and what it keeps underneath."""

import math

import numpy as np
import pytest

from ked_twin.analysis.pipeline import attach_twins, experiments_of
from ked_twin.analysis.recording import make_recording
from ked_twin.analysis.selection import _profile_scan, pooled
from ked_twin.model.effects import Effect, Effects
from ked_twin.model.machine import nominal
from ked_twin.plant.plant import PlantConfig, simulate


def _experiments(rec):
    """A plant recording's experiments, each with its twin on the closest branch."""
    exps, _ = experiments_of(make_recording(rec.t, rec.a_t, rec.tacho, "plant"),
                             nominal().R_a, "plant")
    attach_twins(exps, nominal(), lambda _s: None)
    return exps


def test_profile_scan_moves_the_first_size_with_an_offset_underneath():
    """A process load and an unbalance, the load given 1.5x its torque: the scan of the first
    effect's size brings it back towards the truth with the unbalance refitted on each,
    and the tachometer offset refitted with the first stays underneath, as it was (before, a
    model with an offset was returned unscanned). The sizes fitted side by side on two
    threads give the one-thread scan's answer bit for bit (each on fresh twins, no solve
    shared)."""
    load = {"torque": 1.2, "from_deg": 230.0, "to_deg": 270.0}
    rec = simulate(PlantConfig(rpm=280.0, cycles=6, seed=71, noise_rel=0.003),
                   [{"name": "process_load", "parameters": load},
                    {"name": "rocker_unbalance", "parameters": {"torque": 0.6, "phase": 1.0}}])
    exps = _experiments(rec)
    off = Effect("tacho_offset", {"deg": 0.0})
    wrong = 1.5 * load["torque"]
    model = (off, Effect("process_load", {**load, "torque": wrong}),
             Effect("rocker_unbalance", {"torque": 0.3, "phase": 0.5}))
    out = _profile_scan(exps, model, cheap=True, workers=2)
    assert _profile_scan(_experiments(rec), model, cheap=True, workers=1) == out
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
    exps = _experiments(rec)
    play = step_floor2(exps, (Effect("cam_backlash", {"g3": g3}),))
    unbalance = step_floor2(exps, (Effect("rocker_unbalance", {"torque": 0.9, "phase": 2.1}),))
    assert math.sqrt(play) > 0.3 * MODEL_FLOOR, play
    assert math.sqrt(unbalance) < 0.3 * math.sqrt(play), (play, unbalance)


def test_an_unbalance_uncertainty_covers_the_twins_own_step():
    """Against the plant (another implementation of the spec) an unbalance fits 0.4 % small;
    the noise's covariance alone (0.0008 N m) put that at 4.6 standard uncertainties. The
    uncertainty also holds how far the parameters move where the truth is the twin at twice
    its steps, both on the orbit (Evaluator.step_change): for both parameters that move is
    most of it (0.0083 N m and 0.0047 rad, of 0.0087 and 0.0057 with the solves' jitter), and
    the truth is within 1.5 of them (0.41 and 0.37 measured; with the finer twin's solve
    against the cached answer, where each shooting stopped, 1.3 and 2.8)."""
    import math

    from ked_twin.analysis.pipeline import analyse
    from ked_twin.analysis.selection import sensitivity

    truth = {"torque": 0.9, "phase": 2.1}
    p = simulate(PlantConfig(rpm=251.3, cycles=10, seed=7, noise_rel=0.005),
                 [{"name": "rocker_unbalance", "parameters": truth}])
    a = analyse([(make_recording(p.t, p.a_t, p.tacho, "plant"), "plant")], nominal(),
                progress=lambda _s: None)
    (e,), (u,) = a.selection.effects, a.selection.uncertainty
    assert e.name == "rocker_unbalance"
    for k in truth:
        assert abs(e.parameters[k] - truth[k]) < 1.5 * u[k], (k, e.parameters, u)
    exps = a.experiments
    step = np.concatenate([x.ev.step_change((e,)) / x.scale for x in exps])
    moved = np.linalg.pinv(sensitivity(exps, (e,))) @ step
    for k, m in zip(("torque", "phase"), moved, strict=True):
        assert u[k] >= abs(m) * (1 - 1e-9), (k, u, moved)
    noise = math.sqrt(u["torque"] ** 2 - moved[0] ** 2)  # what the residual's covariance gives
    assert u["torque"] > 2 * noise, (u, moved)


def test_a_friction_that_shows_little_is_fitted_in_its_valley_with_the_solves_jitter():
    """A friction increase at 334.5 rpm shows at 0.031 NRMSE, twice the model's floor: its
    cost is rough with the solves' own jitter (the sse jumps by half between Mf2 steps of
    0.05 N m), and a bounded search took a dip at 2.77 for the truth's 2.18 (35 % of the
    drift), 86 uncertainties away on the noise alone. The drift is fitted on smoothed fine
    grids, and its uncertainty holds the jitter (selection.jitter)."""
    from ked_twin.analysis.pipeline import analyse
    from ked_twin.analysis.selection import jitter
    from ked_twin.model.effects import NAMES

    from .effect_cases import draw_case

    rng = np.random.default_rng(3 * 100 + NAMES.index("friction_increase"))  # the rates' seed 3
    effect, rpm = draw_case("friction_increase", rng)
    p = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                             seed=int(rng.integers(1_000_000))), [effect])
    a = analyse([(make_recording(p.t, p.a_t, p.tacho, "plant"), "plant")], nominal(),
                progress=lambda _s: None)
    (e,), (u,) = a.selection.effects, a.selection.uncertainty
    truth = effect.parameters["Mf2"]
    assert e.name == "friction_increase", a.selection.effects
    assert abs(e.parameters["Mf2"] - truth) < 0.1 * (truth - nominal().Mf2), (e, truth)
    assert abs(e.parameters["Mf2"] - truth) < 2.0 * u["Mf2"], (e, truth, u)
    (jit,) = jitter(a.experiments, (e,))
    assert jit > 0.5 * u["Mf2"], (jit, u)  # most of it: the noise alone gave 0.007


def test_shake_reaches_the_hole_beside_a_stopped_pair():
    """A play and the unbalance that rattles it: the cost has narrow holes, and a pair 1 % off
    in g3, 4 % in torque and 0.03 rad in phase sits on the hole's rim (the shared recordings'
    S06 stopped at 0.034 on one machine, the truth beside it at 0.006). The shake's cloud and
    refit reach the floor from there and move every parameter towards the truth; a model at
    the floor is returned as it is."""
    from ked_twin.analysis.selection import MODEL_FLOOR, shake

    truth = {"g3": 0.0015, "torque": 0.5, "phase": 1.0}
    rec = simulate(PlantConfig(rpm=200.0, cycles=6, seed=3, noise_rel=0.003),
                   [{"name": "cam_backlash", "parameters": {"g3": truth["g3"]}},
                    {"name": "rocker_unbalance", "parameters": {"torque": 0.5, "phase": 1.0}}])
    exps = _experiments(rec)
    for e in exps:
        e.ev.set_offset(0.0)

    def pair(g3, torque, phase):
        return (Effect("cam_backlash", {"g3": g3}),
                Effect("rocker_unbalance", {"torque": torque, "phase": phase}))

    def err(model):
        return pooled(exps, "fit", model, weighted=True)[0]

    start = pair(0.00152, 0.52, 1.03)
    floor2 = MODEL_FLOOR**2
    assert err(start) ** 2 > 1.5 * floor2, err(start)
    out = shake(exps, start, floor2)
    assert err(out) ** 2 < 1.5 * floor2, (err(start), err(out), out)
    found = {**out[0].parameters, **out[1].parameters}
    start_p = {**start[0].parameters, **start[1].parameters}
    for k, v in truth.items():
        assert abs(found[k] - v) < abs(start_p[k] - v), (k, found, start_p)
    assert shake(exps, out, floor2) == out


class _Twin:
    """A twin that predicts a fixed cycle, on a branch that repeats to `change`."""

    def __init__(self, cycle, change):
        self.cycle, self.nominal_change, self.nominal_periodic = cycle, change, True

    def predict(self, _effects):
        return self.cycle


def test_the_floor_holds_the_twins_own_repeat():
    """The floor is the recording's spread, the twin's own cycle-to-cycle change (its branch's,
    up to 1 %) and the twin's floor against another machine, in quadrature: at 124.7 rpm the
    branch repeats to 0.8 % and the true load left 0.030 against a floor without it of 0.027."""
    import math

    from ked_twin.analysis.selection import MODEL_FLOOR, OWN_REPEAT_MAX, Experiment, select

    rng = np.random.default_rng(3)
    cycle = np.sin(np.linspace(0, 2 * np.pi, 360, endpoint=False))
    cycles = cycle + 0.01 * rng.standard_normal((10, 360))
    floors = {}
    for change in (0.0, 0.008, 0.05):
        e = Experiment("fake", 200.0, cycles[:5], cycles[5:7], cycles[7:], spread=0.01,
                       twin=_Twin(cycle, change))
        floors[change] = select([e], candidates=(), progress=lambda _s: None).floor
    assert math.isclose(floors[0.0], math.hypot(0.01, MODEL_FLOOR))
    assert math.isclose(floors[0.008], math.sqrt(0.01**2 + 0.008**2 + MODEL_FLOOR**2))
    assert math.isclose(floors[0.05], math.sqrt(0.01**2 + OWN_REPEAT_MAX**2 + MODEL_FLOOR**2))


@pytest.mark.release  # 1.5-2 min (124.7 rpm); CI has an effect under an offset in test_close_loop
def test_a_load_is_fitted_with_the_tachometer_it_shifts():
    """A 1.5 N m load at 124.7 rpm shifts the cycle by about a degree, so the tachometer's
    offset estimated before any fit is that far off (1.9 deg for 3); fitted there, the load
    was lost (the bench's recording: 54-77 deg, 0.41 NRMSE) or held back (this one: 0.85 N m,
    select 0.22, no correction). The load's fitter screens the windows under nearby
    corrections and returns the load with the correction it fitted underneath."""
    import math

    from ked_twin.analysis.selection import fit_candidate

    rec = simulate(PlantConfig(rpm=124.7, cycles=6, seed=5, noise_rel=0.003,
                               tacho_offset_deg=3.0),
                   [{"name": "process_load",
                     "parameters": {"torque": 1.5, "from_deg": 215.0, "to_deg": 262.0}}])
    exps = _experiments(rec)
    before = math.degrees(exps[0].ev.offset)
    assert abs(before - 3.0) > 0.5, before  # the case: an estimate the load pulls away
    c = fit_candidate(exps, "process_load", ())
    off = [e for e in c.base if e.name == "tacho_offset"]
    assert off, c
    assert abs(before + off[0].parameters["deg"] - 3.0) < 0.3, (before, off)
    p = c.parameters
    assert abs(p["from_deg"] - 215.0) < 1.0 and abs(p["to_deg"] - 262.0) < 1.0, p
    assert abs(p["torque"] - 1.5) < 0.4, p
    assert c.select_nrmse < 0.5 * pooled(exps, "select", (), weighted=True)[0], c


def test_prune_drops_an_effect_the_others_took_over_and_keeps_a_real_pair():
    """The backward step: a vestigial load beside the ripple that explains the recording goes
    (as the selection once ended: a 0.0095 N m load beside an order-2 ripple at 330 rpm); a
    play and an unbalance recorded together both stay."""
    from ked_twin.analysis.selection import floor2_of, prune

    ripple = Effect("input_speed_ripple", {"amplitude": 4e-3, "order": 2, "phase": 4.0})
    load = Effect("process_load", {"torque": 0.0095, "from_deg": 106.0, "to_deg": 140.0})
    exps = _experiments(simulate(PlantConfig(rpm=330.0, cycles=8, seed=5, noise_rel=0.005),
                                 [ripple]))
    for e in exps:  # as analyse leaves a tachometer estimated this near 0 (the ripple's bias)
        e.ev.set_offset(0.0)
    kept = prune(exps, (load, ripple), floor2_of(exps))
    assert [e.name for e in kept] == ["input_speed_ripple"]

    pair = (Effect("cam_backlash", {"g3": 0.0015}),
            Effect("rocker_unbalance", {"torque": 0.5, "phase": 1.0}))
    exps = _experiments(simulate(PlantConfig(rpm=200.0, cycles=8, seed=5, noise_rel=0.005),
                                 list(pair)))
    for e in exps:
        e.ev.set_offset(0.0)
    assert prune(exps, pair, floor2_of(exps)) == pair


def test_the_race_skips_the_dear_stages_of_a_candidate_far_behind_one_at_the_floor():
    """A round's race (selection._fit_all with the floor): a clear load reaches the floor on
    its first pass, so the ripple far behind it is left with its first pass (fewer model runs
    than its full fit, the stages it skipped named); where no candidate is at the floor, the
    ripple gets its full fit, the same as fitted alone."""
    from ked_twin.analysis.selection import _fit_all, fit_candidate, floor2_of

    load = {"torque": 1.2, "from_deg": 230.0, "to_deg": 270.0}
    rec = simulate(PlantConfig(rpm=250.0, cycles=6, seed=3, noise_rel=0.003),
                   [{"name": "process_load", "parameters": load}])
    exps = _experiments(rec)
    floor2 = floor2_of(exps)
    full = fit_candidate(_experiments(rec), "input_speed_ripple", ())  # its own solves
    raced = {c.name: c for c in _fit_all(exps, ["process_load", "input_speed_ripple"], (),
                                         lambda _s: None, 2, floor2)}
    assert raced["process_load"].select_nrmse**2 < 1.5 * floor2, raced["process_load"]
    assert not raced["process_load"].skipped
    rip = raced["input_speed_ripple"]
    assert "every order's phase scan" in rip.skipped, rip
    assert rip.evals < full.evals, (rip.evals, full.evals)
    assert rip.select_nrmse >= full.select_nrmse - 1e-9

    alone = {c.name: c for c in _fit_all(exps, ["input_speed_ripple", "belt_stiffness_loss"],
                                         (), lambda _s: None, 2, floor2)}
    assert alone["input_speed_ripple"].parameters == full.parameters
    assert not alone["input_speed_ripple"].skipped


def test_a_hopeless_window_is_not_refined_beside_an_unbalance_at_the_floor():
    """A load whose best start removes less than a fifth of the residual (an unbalance
    recording) leaves its window's refinement to a full pass, which the race skips: the
    unbalance is at the floor. Fitted alone, the same load is refined (more model runs, a
    smaller error)."""
    from ked_twin.analysis.selection import _fit_all, fit_candidate, floor2_of

    rec = simulate(PlantConfig(rpm=251.3, cycles=6, seed=4, noise_rel=0.003),
                   [{"name": "rocker_unbalance", "parameters": {"torque": 0.9, "phase": 2.1}}])
    exps = _experiments(rec)
    raced = {c.name: c for c in _fit_all(exps, ["process_load", "rocker_unbalance"], (),
                                         lambda _s: None, 2, floor2_of(exps))}
    load = raced["process_load"]
    assert load.skipped == ["the window's refinement"], load
    full = fit_candidate(_experiments(rec), "process_load", ())
    assert not full.skipped
    assert load.evals < full.evals and full.fit_nrmse < load.fit_nrmse, (load, full)


def _friction_too_large_with_an_unbalance():
    """A friction with an unbalance at 250 rpm: (experiments, floor2, the friction fitted
    alone, too large), the round of a pair search on top of it."""
    from ked_twin.analysis.selection import floor2_of

    rec = simulate(PlantConfig(rpm=250.0, cycles=6, seed=5, noise_rel=0.003),
                   [{"name": "friction_increase", "parameters": {"Mf2": 2.0}},
                    {"name": "rocker_unbalance", "parameters": {"torque": 0.7, "phase": 1.5}}])
    exps = _experiments(rec)
    return exps, floor2_of(exps), (Effect("friction_increase", {"Mf2": 2.6}),)


def test_a_pair_at_the_floor_leaves_the_rounds_dear_fits_at_their_first_pass():
    """A first effect fitted too large, and the round on top of it: the pair scan of the cheap
    second (an unbalance, in full) reaches the floor before any dear full fit runs, so the
    ripple's full fit is never asked for (its first pass kept, the stages it skipped named)."""
    from ked_twin.analysis.selection import STOP, _pairable, _Round, _scan_pairs

    exps, floor2, first = _friction_too_large_with_an_unbalance()
    rnd = _Round(exps, ["input_speed_ripple", "rocker_unbalance"], first, 2, floor2)
    asked: list[int] = []

    def full():
        asked.append(1)
        return rnd.pairable()

    pair = _scan_pairs(exps, _pairable(rnd.cheap_in_full()), lambda _s: None, 2, floor2,
                       full=full)
    assert pair is not None and [e.name for e in pair.model] == ["friction_increase",
                                                                 "rocker_unbalance"], pair
    assert pair.select_nrmse**2 < STOP * floor2, (pair.select_nrmse, floor2)
    assert not asked
    fits = {c.name: c for c in rnd.complete(pair.select_nrmse)}
    assert not fits["rocker_unbalance"].skipped
    assert "every order's phase scan" in fits["input_speed_ripple"].skipped, fits


def test_a_pair_at_the_floor_leaves_the_positional_seconds_unfitted():
    """The same pair with the round's positional seconds deferred (the ripple): the cheap
    second's scan reaches the floor, more() is never asked and the ripple never fitted, as
    the fewer parameters explain the recording to its floor; asked, more() fits it, once."""
    from ked_twin.analysis.selection import STOP, UNFITTED, _pairable, _Round, _scan_pairs
    from ked_twin.model.effects import POSITIONAL

    exps, floor2, first = _friction_too_large_with_an_unbalance()
    rnd = _Round(exps, ["input_speed_ripple", "rocker_unbalance"], first, 2, floor2,
                 defer=POSITIONAL)
    assert [c.name for c in rnd.fits] == ["rocker_unbalance"]
    asked: list[int] = []

    def more():
        asked.append(1)
        return rnd.more_pairable()

    pair = _scan_pairs(exps, _pairable(rnd.cheap_in_full()), lambda _s: None, 2, floor2,
                       full=rnd.pairable, more=more)
    assert pair is not None and [e.name for e in pair.model] == ["friction_increase",
                                                                 "rocker_unbalance"], pair
    assert pair.select_nrmse**2 < STOP * floor2, (pair.select_nrmse, floor2)
    assert not asked and rnd.deferred == ["input_speed_ripple"]
    # the report lists it, unfitted, with the reason
    unfitted = rnd.unfitted()
    assert [(c.name, c.error, c.parameters, c.base) for c in unfitted] == [
        ("input_speed_ripple", UNFITTED, {}, first)]
    assert [c.name for c in rnd.more()] == ["input_speed_ripple"]
    assert rnd.unfitted() == []
    assert rnd.more() == [] and not rnd.deferred
    fits = {c.name: c for c in rnd.complete(pair.select_nrmse)}
    assert set(fits) == {"rocker_unbalance", "input_speed_ripple"}
    assert "every order's phase scan" in fits["input_speed_ripple"].skipped, fits


def test_a_pair_above_the_floor_asks_for_the_deferred_seconds_once_and_scans_them(monkeypatch):
    """Where the first cheap pairs settled leave more than the floor (here a floor of zero),
    more() is asked once and its cheap pair is scanned with the rest; its dear one is left to
    full(). The scan and settle are stubbed: what is checked is which pairs reach them."""
    import ked_twin.analysis.selection as sel

    rec = simulate(PlantConfig(rpm=250.0, cycles=6, seed=5, noise_rel=0.003),
                   [{"name": "friction_increase", "parameters": {"Mf2": 2.0}}])
    exps = _experiments(rec)
    first = (Effect("friction_increase", {"Mf2": 2.6}),)

    def cand(name, params, nrmse, evals):
        return sel.Candidate(name, params, first, select_nrmse=nrmse, fit_nrmse=nrmse,
                             evals=evals)

    unb = cand("rocker_unbalance", {"torque": 0.1, "phase": 1.0}, 0.1, 30)
    stiff = cand("belt_stiffness_loss", {"k4": 4000.0}, 0.2, 20)
    fly = cand("flywheel_change", {"J2": 0.1}, 0.3, 20)
    load = cand("process_load", {"torque": 0.2, "from_deg": 200.0, "to_deg": 240.0}, 0.15, 25)
    ripple = cand("input_speed_ripple", {"amplitude": 1e-3, "order": 2, "phase": 0.0}, 0.05,
                  300)
    scanned: list[str] = []
    monkeypatch.setattr(sel, "_profile_scan",
                        lambda _e, model, cheap=False, _w=1: scanned.append(model[-1].name)
                        or model)
    monkeypatch.setattr(sel, "_settle", lambda _e, models, _f, _w: models[0])
    asked: list[int] = []

    def more():
        asked.append(1)
        return [load, ripple]

    said: list[str] = []
    pair = sel._scan_pairs(exps, [fly, unb, stiff], said.append, 2, 0.0,
                           full=lambda: [ripple], more=more)
    assert asked == [1]
    assert scanned[:2] == ["rocker_unbalance", "belt_stiffness_loss"]
    assert scanned[2:4] == ["process_load", "flywheel_change"], scanned  # by select nrmse
    assert scanned[4:] == ["input_speed_ripple"], scanned  # dear: through full()
    assert pair is not None
    # each scan said as it ends (a scan can take minutes), before the settled pair's line
    scans = [s for s in said if s.startswith("  pair ")]
    assert sorted(s.split(" scanned:")[0] for s in scans) == sorted(
        f"  pair friction_increase + {n}" for n in scanned)
    assert all(" scanned: fit nrmse " in s and s.endswith(" s)") for s in scans)
    assert said.index(scans[-1]) < len(said) - 1 and "refined, backfitted" in said[-1]


def test_effects_at_the_floor_are_not_backfitted_again(monkeypatch):
    """The end of the selection (refined): effects whose fit error is below the stop are
    returned as they are, no backfit run; a wrong pair above it is backfitted and improved."""
    import ked_twin.analysis.selection as sel

    rec = simulate(PlantConfig(rpm=250.0, cycles=6, seed=5, noise_rel=0.003),
                   [{"name": "friction_increase", "parameters": {"Mf2": 2.0}},
                    {"name": "rocker_unbalance", "parameters": {"torque": 0.7, "phase": 1.5}}])
    exps = _experiments(rec)
    floor2 = sel.floor2_of(exps)
    calls: list[int] = []
    real_backfit = sel.backfit
    monkeypatch.setattr(sel, "backfit", lambda *a, **k: calls.append(1) or real_backfit(*a, **k))
    truth = (Effect("friction_increase", {"Mf2": 2.0}),
             Effect("rocker_unbalance", {"torque": 0.7, "phase": 1.5}))
    assert sel.refined(exps, truth, floor2) == truth
    assert not calls
    wrong = (Effect("friction_increase", {"Mf2": 2.6}),
             Effect("rocker_unbalance", {"torque": 0.4, "phase": 1.2}))
    out = sel.refined(exps, wrong, floor2)
    assert calls
    assert sel._fit_err(exps, out) < sel._fit_err(exps, wrong)


def test_a_lone_play_fitted_beside_its_hole_is_rescanned_before_a_second_is_fitted():
    """The play identification_rates draws for seed 1 (g3 0.00211 at 247 rpm): fitted alone
    it stopped 14 % large, leaving 0.166 against a floor of 0.042, and an order-6 ripple was
    taken for what was left (0.044 after, 212 s). Its size rescanned at its take, the play
    alone reaches the floor: one effect, within 2 %."""
    from ked_twin.analysis.pipeline import analyse, errors
    from ked_twin.model.effects import NAMES

    from .effect_cases import draw_case

    rng = np.random.default_rng(1 * 100 + NAMES.index("cam_backlash"))
    effect, rpm = draw_case("cam_backlash", rng)
    rec = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                               seed=int(rng.integers(1_000_000))), [effect])
    said: list[str] = []
    a = analyse([(make_recording(rec.t, rec.a_t, rec.tacho, "plant"), "plant")], nominal(),
                said.append)
    assert [e.name for e in a.selection.effects] == ["cam_backlash"], a.selection.effects
    g3 = a.selection.effects[0].parameters["g3"]
    assert abs(g3 - effect.parameters["g3"]) < 0.02 * effect.parameters["g3"], (g3, effect)
    assert errors(a)["after"]["nrmse"] < 0.02
    assert any("rescanned alone" in s for s in said), said


def test_a_rescan_alone_leaves_a_model_without_one_real_effect_as_it_is():
    """The first effect's rescan at its take: a tachometer offset taken alone (a nuisance, no
    size) or two effects come back as they are; one effect fitted 40 % large is rescanned
    toward the truth."""
    from ked_twin.analysis.selection import _rescan_alone

    rec = simulate(PlantConfig(rpm=250.0, cycles=6, seed=5, noise_rel=0.003),
                   [{"name": "rocker_unbalance", "parameters": {"torque": 0.7, "phase": 1.5}}])
    exps = _experiments(rec)
    off = (Effect("tacho_offset", {"deg": 0.3}),)
    assert _rescan_alone(exps, off) == off
    two = (Effect("rocker_unbalance", {"torque": 0.7, "phase": 1.5}),
           Effect("friction_increase", {"Mf2": 0.6}))
    assert _rescan_alone(exps, two) == two
    (out,) = _rescan_alone(exps, (Effect("rocker_unbalance", {"torque": 0.98, "phase": 1.5}),))
    assert abs(out.parameters["torque"] - 0.7) < 0.05, out


def test_a_later_rounds_candidate_is_refined_jointly_with_the_effect_taken():
    """An unbalance with a meshing error: fitted alone, the unbalance takes part of the
    meshing's share, and the meshing fitted on top of it is judged on what that leaves (at
    396.4 rpm the torque 19 % low, and the meshing removed 62 % of the rest where it needed 75:
    only the unbalance was named). Here both sizes start 20 % low: refined jointly, both move to
    the truth's and the select cycles agree; a candidate it cannot improve is kept as it was."""
    from ked_twin.analysis.selection import Candidate, _fit_err, _joint_refits

    unb = {"torque": 1.2, "phase": 6.17}
    mesh = {"amplitude": 0.00093, "teeth": 24, "element": 4}
    rec = simulate(PlantConfig(rpm=300.0, cycles=6, seed=23, noise_rel=0.003),
                   [{"name": "belt_meshing", "parameters": mesh},
                    {"name": "rocker_unbalance", "parameters": unb}])
    exps = _experiments(rec)
    under = (Effect("rocker_unbalance", {"torque": 0.8 * unb["torque"], "phase": unb["phase"]}),)
    lone = Candidate("belt_meshing", {**mesh, "amplitude": 0.8 * mesh["amplitude"]}, under)
    lone.fit_nrmse = _fit_err(exps, lone.model)
    lone.select_nrmse = pooled(exps, "select", lone.model, weighted=True)[0]
    said: list[str] = []
    (joint,) = _joint_refits(exps, [lone], said.append, workers=2)
    assert joint.base[0].name == "rocker_unbalance" and joint.name == "belt_meshing"
    t = joint.base[0].parameters["torque"]
    assert abs(t - unb["torque"]) < 0.5 * abs(0.8 * unb["torque"] - unb["torque"]), joint
    assert abs(joint.parameters["amplitude"] - mesh["amplitude"]) < 0.1 * mesh["amplitude"]
    assert joint.select_nrmse < lone.select_nrmse and joint.fit_nrmse < lone.fit_nrmse
    assert joint.evals > 0 and said and "refined jointly" in said[0]
    (again,) = _joint_refits(exps, [joint], said.append, workers=2)
    assert again.fit_nrmse <= joint.fit_nrmse


def test_a_later_candidate_is_fitted_again_without_the_first_effects_correction():
    """A friction increase shifts the whole cycle as a late tachometer does, so the correction
    refitted with a cam bump alone in the first round takes part of it (0.077 deg on the
    rates' seed-2 draw of a bump with a friction, 369.3 rpm), and the friction fitted under it
    stopped at under half its drift and lost to a process load. With the correction freed, the
    friction is fitted again on the bump alone and refined with the correction: its drift
    comes within a tenth of the truth's, and it fits the select cycles better. A correction
    under OFFSET_MOVE_DEG is left as taken."""
    from ked_twin.analysis.pipeline import START_OFFSET_DEG
    from ked_twin.analysis.selection import (
        OFFSET_MOVE_DEG,
        _offset_freed,
        _offset_refits,
        fit_candidate,
        floor2_of,
    )

    bump = {"height": 0.0018640809514396135, "center_deg": 297.03067936064576,
            "width_deg": 11.487485462442766}
    mf2 = 3.532761230470441
    rec = simulate(PlantConfig(rpm=369.3034903278358, cycles=10, seed=293582, noise_rel=0.003),
                   [{"name": "cam_profile_error", "parameters": bump},
                    {"name": "friction_increase", "parameters": {"Mf2": mf2}}])
    exps = _experiments(rec)
    for e in exps:  # as the pipeline leaves an estimate under START_OFFSET_DEG (0.08 here)
        assert abs(math.degrees(e.ev.offset)) < START_OFFSET_DEG
        e.ev.set_offset(0.0)
    floor2 = floor2_of(exps)
    said: list[str] = []
    (first,) = _offset_refits(exps, [fit_candidate(exps, "cam_profile_error", ())],
                              said.append, 2, floor2)
    chosen = first.model
    assert chosen[0].name == "tacho_offset", chosen
    assert abs(chosen[0].parameters["deg"]) >= OFFSET_MOVE_DEG, chosen
    under = fit_candidate(exps, "friction_increase", chosen)
    drift = mf2 - nominal().Mf2
    assert abs(under.parameters["Mf2"] - mf2) > 0.5 * drift, under  # what the old rule kept
    (freed,) = _offset_freed(exps, [under], ["friction_increase"], chosen, said.append, 2,
                             floor2)
    assert freed.name == "friction_increase"
    assert abs(freed.parameters["Mf2"] - mf2) < 0.1 * drift, freed
    assert freed.select_nrmse < 0.6 * under.select_nrmse
    assert [e.name for e in freed.base] == ["tacho_offset", "cam_profile_error"]
    assert any("correction freed" in s for s in said)
    small = (Effect("tacho_offset", {"deg": 0.5 * OFFSET_MOVE_DEG}), chosen[1])
    assert _offset_freed(exps, [under], ["friction_increase"], small, said.append, 2,
                         floor2) == [under]


def test_the_effects_taken_are_moved_onto_the_response_the_machine_is_on():
    """At 396.33 rpm the machine with an unbalance and a meshing error has two steady
    responses, and the plant runs on the one the solves from the nominal branch do not reach:
    other_branch finds it (a belt started on its other flank), every later solve of the model
    starts there, and the note says so; once there, nothing closer is left."""
    from ked_twin.analysis.selection import other_branch

    two = (Effect("belt_meshing", {"amplitude": 9.287e-4, "teeth": 24, "element": 4}),
           Effect("rocker_unbalance", {"torque": 1.9978, "phase": 6.1709}))
    rec = simulate(PlantConfig(rpm=396.33, cycles=6, seed=5, noise_rel=0.003),
                   [e.to_dict() for e in two])
    exps = _experiments(rec)
    before = pooled(exps, "fit", two, weighted=True)[0]
    said: list[str] = []
    moved = other_branch(exps, two, said.append)
    assert moved is not None and moved[1:] == two and moved[0].name == "tacho_offset"
    after = pooled(exps, "fit", moved, weighted=True)[0]
    assert before > 0.03 and after < 0.015, (before, after)
    assert pooled(exps, "fit", two, weighted=True)[0] < before  # the solves start there now
    assert "closer to the recording" in said[0]
    assert any("than the one continued from the nominal branch" in n for n in exps[0].notes)
    assert other_branch(exps, moved, said.append) is None
    from ked_twin.analysis.report import with_effects

    used = with_effects(exps[0].ev)
    assert [u["effects"] for u in used] == [["belt_meshing", "rocker_unbalance"]]
    assert used[0]["used"].startswith("flank: ")


def test_stretched_scales_each_effects_size_and_a_drifts_change():
    """An effect's size (its first magnitude) times s; a drift's change from the machine's own
    value; integers, angles and the nuisance as they are; never past the bounds."""
    from ked_twin.analysis.selection import stretched

    m = nominal()
    model = (Effect("tacho_offset", {"deg": 0.4}),
             Effect("rocker_unbalance", {"torque": 2.0, "phase": 1.0}),
             Effect("process_load", {"torque": 1.0, "from_deg": 200.0, "to_deg": 250.0}),
             Effect("belt_meshing", {"amplitude": 1e-3, "teeth": 24, "element": 4}),
             Effect("friction_increase", {"Mf2": m.Mf2 + 2.0}),
             Effect("input_speed_ripple", {"amplitude": 0.019, "order": 3, "phase": 0.5}))
    out = stretched(m, model, 1.1)
    assert out[0] == model[0]
    assert out[1].parameters == pytest.approx({"torque": 2.2, "phase": 1.0})
    assert out[2].parameters == pytest.approx({"torque": 1.1, "from_deg": 200.0, "to_deg": 250.0})
    assert out[3].parameters == pytest.approx({"amplitude": 1.1e-3, "teeth": 24, "element": 4})
    assert out[4].parameters["Mf2"] == pytest.approx(m.Mf2 + 2.2)
    assert out[5].parameters["amplitude"] == 0.02  # the ripple's bound
    assert stretched(m, model, 1.0) == model


@pytest.mark.parametrize("times_floor, partial", [(53.0, True), (18.0, False)])
def test_a_first_effect_that_leaves_much_above_its_floor_is_tried_with_every_second(
        monkeypatch, times_floor, partial):
    """A first effect that removes 95 % of the error above the floor (more than WELL_SHARE) is
    still partial where it leaves LEFT_OVER x the floor with its own step sensitivity: a play
    fitted 7 % large without the unbalance that rattles it (255.1 rpm, the pairs' seed-4 draw)
    left 53x, and was named alone. Partial, its size is scanned under every second (the
    partial round, _Round with the positional seconds deferred); else the plain round
    (_fit_all). The fits, errors and floors are stubbed: what is checked is the decision."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel

    class ReachedError(Exception):
        pass

    ev = SimpleNamespace(nominal_change=0.002, nominal_periodic=True)
    exps = [SimpleNamespace(spread=0.005, ev=ev)]
    floor2 = sel.floor2_of(exps)
    cur0 = 0.6
    left = cur0 * np.sqrt(0.05 + 0.95 * floor2 / cur0**2)  # 95 % of the excess removed
    step2 = left**2 / times_floor - floor2  # the floor with the play: left**2 / times_floor
    play = sel.Candidate("cam_backlash", {"g3": 0.003}, (), select_nrmse=left, fit_nrmse=left)
    rounds: list[str] = []

    def fit_all(_exps, names, base, *_a):
        rounds.append("plain")
        if base:
            raise ReachedError("plain")
        return [play]

    def partial_round(_exps, names, base, *_a, **k):
        assert k.get("defer") == sel.fx.POSITIONAL
        raise ReachedError("partial")

    monkeypatch.setattr(sel, "pooled", lambda _e, _p, model, weighted=False: (
        (left if model else cur0), 0.0))
    monkeypatch.setattr(sel, "_fit_all", fit_all)
    monkeypatch.setattr(sel, "_Round", partial_round)
    monkeypatch.setattr(sel, "_rescan_alone", lambda _e, model: model)
    monkeypatch.setattr(sel, "other_branch", lambda *_a, **_k: None)
    monkeypatch.setattr(sel, "step_floor2", lambda _e, _m: step2)
    with pytest.raises(ReachedError) as got:
        sel.select(exps, ("cam_backlash", "rocker_unbalance"), lambda _s: None, workers=1)
    assert str(got.value) == ("partial" if partial else "plain"), rounds
    assert rounds == (["plain"] if partial else ["plain", "plain"])


@pytest.mark.parametrize("cur0, said", [(0.495, True), (0.05, False)])
def test_a_large_residual_that_nothing_explains_is_said_unexplained(monkeypatch, cur0, said):
    """Where no candidate removes a fifth of what the nominal twin leaves, nothing is named;
    where that is LEFT_OVER x the floor's mean square or more (0.495 NRMSE, about 30x the floor:
    what a play rattled by a large unbalance left at 252.7 rpm before the pair was fitted in
    widening bands), the selection says so, and the summary prints it: not a silent none. Near
    the floor (0.05, 3x) it says nothing. The fits and errors are stubbed: what is checked is
    the statement."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel
    from ked_twin.analysis.report import summary

    ev = SimpleNamespace(nominal_change=0.002, nominal_periodic=True)
    exps = [SimpleNamespace(spread=0.005, ev=ev)]
    floor = math.sqrt(sel.floor2_of(exps))
    dent = sel.Candidate("cam_profile_error", {"height": -1e-3, "center_deg": 31.0,
                                               "width_deg": 9.0}, (),
                         select_nrmse=0.95 * cur0, fit_nrmse=0.95 * cur0)  # a tenth removed
    monkeypatch.setattr(sel, "pooled", lambda _e, _p, model, weighted=False: (
        dent.select_nrmse if model else cur0, 0.0))
    monkeypatch.setattr(sel, "_fit_all", lambda *_a: [dent])
    monkeypatch.setattr(sel, "other_branch", lambda *_a, **_k: None)
    got = sel.select(exps, ("cam_profile_error", "rocker_unbalance"), lambda _s: None,
                     workers=1)
    assert got.effects == () and "removes only" in got.reason
    if not said:
        assert got.unexplained == ""
        return
    assert got.unexplained.startswith("unexplained: ")
    assert f"({cur0:.4f} NRMSE) is {cur0 / floor:.0f}x the floor's NRMSE" in got.unexplained
    assert "nothing tried explains it" in got.unexplained
    r = {"bag": "b", "speeds_rpm": [252.7], "cycles": {"fitted": 5, "selected_on": 2,
                                                      "evaluated": 3},
         "tacho_offset_deg": {"value": 0.0, "uncertainty": 0.1}, "effects": [],
         "error_before": {"nrmse": cur0, "rms": 1.0}, "error_after": {"nrmse": cur0, "rms": 1.0},
         "reason": got.reason, "unexplained": got.unexplained}
    assert f"\n  {got.unexplained}\n" in summary(r, "residual")


@pytest.mark.parametrize("left, taken", [(0.3, True), (0.63, False)])
def test_a_first_effect_within_the_floor_with_a_correction_is_looked_at_with_it_freed(
        monkeypatch, left, taken):
    """A cam bump taken with a correction of 0.09 deg leaves what is within the floor (the
    rates' seed-3 bump with a friction, 368.6 rpm: 0.0185 against 0.0158), and the selection
    used to stop there with the friction unnamed. Now the candidates are fitted once more with
    the correction freed, once (stubbed here: the fits are not what is checked): a friction
    that removes its share of what is left is taken (left 0.3 of the NRMSE, 91 % of the mean
    square), one that does not leaves the floor's reason as it was (0.63: 60 %, enough for a
    candidate of the first round's best four, not for one that did nothing alone)."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel

    ev = SimpleNamespace(nominal_change=0.002, nominal_periodic=True)
    exps = [SimpleNamespace(spread=0.005, ev=ev)]
    floor = math.sqrt(sel.floor2_of(exps))
    cur0, cur1 = 0.13, 1.1 * floor
    bump = sel.Candidate("cam_profile_error", {"height": 1.3e-3, "center_deg": 215.6,
                                               "width_deg": 22.1},
                         (Effect("tacho_offset", {"deg": 0.09}),),
                         select_nrmse=cur1, fit_nrmse=cur1)
    friction = sel.Candidate("friction_increase", {"Mf2": 2.8}, bump.model,
                             select_nrmse=left * cur1, fit_nrmse=left * cur1)
    errs = {(): cur0, ("cam_profile_error",): cur1,
            ("cam_profile_error", "friction_increase"): friction.select_nrmse}
    monkeypatch.setattr(sel, "pooled", lambda _e, _p, model, weighted=False: (
        errs[tuple(e.name for e in sel.real_of(model))], 0.0))
    monkeypatch.setattr(sel, "_fit_all", lambda *_a, **_k: [bump])
    freed: list[Effects] = []

    def offset_freed(_exps, fits, _names, chosen, *_a):
        freed.append(chosen)
        return [friction]

    monkeypatch.setattr(sel, "_offset_freed", offset_freed)
    monkeypatch.setattr(sel, "other_branch", lambda *_a, **_k: None)
    for name in ("joint_refine", "refined"):
        monkeypatch.setattr(sel, name, lambda _e, effects, *_a, **_k: effects)
    monkeypatch.setattr(sel, "shake", lambda _e, effects, *_a, **_k: effects)
    monkeypatch.setattr(sel, "prune", lambda _e, effects, *_a, **_k: effects)
    monkeypatch.setattr(sel, "_floor_with", lambda _e, _f, floor2_0, _s: floor2_0)
    monkeypatch.setattr(sel, "uncertainties", lambda _e, effects: [{} for _ in effects])
    got = sel.select(exps, ("cam_profile_error", "friction_increase", "rocker_unbalance"),
                     lambda _s: None, workers=1)
    assert [[e.name for e in c] for c in freed] == [["tacho_offset", "cam_profile_error"]]
    names = [e.name for e in sel.real_of(got.effects)]
    if taken:
        assert names == ["cam_profile_error", "friction_increase"], got.reason
    else:
        assert names == ["cam_profile_error"] and "within the floor" in got.reason, got.reason


def test_a_play_rattled_by_a_large_unbalance_is_fitted_in_widening_bands():
    """The rates' seed-5 draw of a play with an unbalance (252.7 rpm, 1.58 mrad, 1.73 N m): its
    cost in full has a hole a few percent wide at the truth, so neither effect fitted alone
    removes a fifth of the error (the selection used to name nothing), and a search from their
    lone sizes does not reach it. Fitted in widening bands from a grid of starts, the pair
    lands in it: both sizes within 3 %, the phase within 0.05 rad, the select cycles at the
    floor, with the tachometer's correction fitted too. A pair asked for another effect is not
    fitted."""
    from ked_twin.analysis.selection import _impact_pair, fit_candidate, floor2_of

    play = Effect("cam_backlash", {"g3": 0.0015820414676466037})
    unb = Effect("rocker_unbalance", {"torque": 1.7253650344071088,
                                      "phase": 0.12685742860714297})
    rec = simulate(PlantConfig(rpm=252.7413866737858, cycles=10, seed=144091, noise_rel=0.003),
                   [play.to_dict(), unb.to_dict()])
    exps = _experiments(rec)
    cur = pooled(exps, "select", (), weighted=True)[0]
    lone = [fit_candidate(exps, n, ()) for n in ("cam_backlash", "rocker_unbalance")]
    for c in lone:
        assert cur**2 - c.select_nrmse**2 < 0.2 * cur**2, c  # alone: not a fifth removed
    said: list[str] = []
    got = _impact_pair(exps, lone, said.append, 2)
    assert got is not None and [e.name for e in got.model] == ["tacho_offset", "cam_backlash",
                                                               "rocker_unbalance"]
    off, g, u = got.model
    # the pulse is at alpha2 = 0 in the plant: the correction undoes the estimate left in the
    # twin (-0.8 deg, which the pipeline would have dropped as under START_OFFSET_DEG)
    assert abs(off.parameters["deg"] + math.degrees(exps[0].ev.offset)) < 0.1, got.model
    assert abs(g.parameters["g3"] / play.parameters["g3"] - 1.0) < 0.03, got.model
    assert abs(u.parameters["torque"] / unb.parameters["torque"] - 1.0) < 0.03, got.model
    assert 0.0 <= u.parameters["phase"] < 2.0 * math.pi
    assert abs((u.parameters["phase"] - unb.parameters["phase"] + math.pi) % (2.0 * math.pi)
               - math.pi) < 0.05, got.model
    assert got.select_nrmse**2 < 1.5 * floor2_of(exps), got
    assert any("widening bands" in s for s in said)
    assert _impact_pair(exps, lone, said.append, 2, only="belt_meshing") is None


@pytest.mark.parametrize("cur0, pair_left, unb_fitted, outcome", [
    (0.495, 0.008, True, "taken"), (0.495, 0.45, True, "refused"),
    (0.495, 0.008, False, "not tried"), (0.05, 0.008, True, "not tried")])
def test_an_impact_pair_is_fitted_in_bands_only_where_much_is_left(monkeypatch, cur0,
                                                                    pair_left, unb_fitted,
                                                                    outcome):
    """Where no single effect removes a fifth of what the nominal twin leaves and that is
    LEFT_OVER x the floor's mean square or more, the play and the unbalance fitted alone are
    fitted together in widening bands, and the pair is taken where it removes half of the
    error above the floor (0.008 left of 0.495), refused where it does not (0.45); nothing is
    tried near the floor (0.05) or where the unbalance's lone fit failed. Fits and errors are
    stubbed."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel

    ev = SimpleNamespace(nominal_change=0.002, nominal_periodic=True)
    exps = [SimpleNamespace(spread=0.005, ev=ev)]
    lone = [sel.Candidate("cam_backlash", {"g3": 1e-3}, (), select_nrmse=0.98 * cur0,
                          fit_nrmse=0.98 * cur0),
            sel.Candidate("rocker_unbalance", {"torque": 0.5, "phase": 0.5}, (),
                          select_nrmse=0.99 * cur0, fit_nrmse=0.99 * cur0,
                          error=None if unb_fitted else "the fitter raised")]
    pair = sel.Candidate("rocker_unbalance", {"torque": 1.7, "phase": 0.1},
                         (Effect("cam_backlash", {"g3": 1.6e-3}),), select_nrmse=pair_left,
                         fit_nrmse=pair_left)
    calls = []

    def banded(_e, fits, _say, _w, only=None, free_offset=True):
        calls.append(([c.name for c in fits], free_offset))
        return pair if sel._impact_ready(fits) else None

    class TakenError(Exception):
        pass

    def stop(_e, chosen, *_a, **_k):  # what follows a pair taken (its floor) is not checked
        raise TakenError(chosen)

    monkeypatch.setattr(sel, "pooled", lambda _e, _p, model, weighted=False: (
        pair.select_nrmse if model == pair.model else cur0, 0.0))
    monkeypatch.setattr(sel, "_fit_all", lambda *_a: list(lone))
    monkeypatch.setattr(sel, "_impact_pair", banded)
    monkeypatch.setattr(sel, "other_branch", lambda *_a, **_k: None)
    monkeypatch.setattr(sel, "_floor_with", stop)
    names = ("cam_backlash", "rocker_unbalance")
    if outcome != "taken":
        got = sel.select(exps, names, lambda _s: None, workers=1)
        assert got.effects == ()
        if outcome == "refused":
            assert "no effect or pair removes half" in got.reason
            assert calls == [(list(names), False)]  # no tacho_offset candidate: none freed
        else:
            assert "removes only" in got.reason and calls == []
        return
    with pytest.raises(TakenError) as taken:
        sel.select(exps, names, lambda _s: None, workers=1)
    assert tuple(taken.value.args[0]) == pair.model
    assert calls == [(list(names), False)]


def test_an_impact_pairs_starts_carry_the_lone_plays_correction_and_a_small_one_is_dropped(
        monkeypatch):
    """The banded fit starts the tachometer's correction from the one the lone play was
    fitted with (an offset undone can be several degrees), frees none where the correction is
    no candidate, and drops a fitted correction under OFFSET_MOVE_DEG from the pair. The band
    fits are stubbed: each start comes back as it went in, its correction set to `fitted`."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel

    exps = [SimpleNamespace(ev=SimpleNamespace(evals=0))]
    off = Effect("tacho_offset", {"deg": -3.2})
    play = sel.Candidate("cam_backlash", {"g3": 1e-3}, (off,), select_nrmse=0.4)
    unb = sel.Candidate("rocker_unbalance", {"torque": 0.3, "phase": 0.5}, (),
                        select_nrmse=0.45)
    fitted = {"deg": 0.0}
    seen: list[tuple] = []

    def banded(_e, model, hz, wide=False):
        seen.append((hz, model))
        return tuple(Effect(e.name, {"deg": fitted["deg"]}) if e.name == "tacho_offset" else e
                     for e in model), 0.0

    monkeypatch.setattr(sel, "_banded", banded)
    monkeypatch.setattr(sel, "_fit_err", lambda _e, model: 0.01)
    monkeypatch.setattr(sel, "pooled", lambda *_a, **_k: (0.01, 0.0))

    def names(model):
        return [e.name for e in model]

    fitted["deg"] = 0.8
    got = sel._impact_pair(exps, [play, unb], lambda _s: None, 1)
    low = [m for hz, m in seen if hz == sel.BANDS_HZ[0]]
    assert len(low) == len(sel.IMPACT_SHARES) * sel.IMPACT_PHASES
    assert {m[0].parameters["deg"] for m in low} == {-3.2}
    assert {round(m[1].parameters["g3"] / 6e-3, 2) for m in low} == set(sel.IMPACT_SHARES)
    assert all(m[2].parameters["torque"] == 0.5 for m in low)  # 0.3 N m alone: clipped up
    assert names(got.model) == ["tacho_offset", "cam_backlash", "rocker_unbalance"]
    assert got.model[0].parameters["deg"] == 0.8

    fitted["deg"] = 0.5 * sel.OFFSET_MOVE_DEG
    got = sel._impact_pair(exps, [play, unb], lambda _s: None, 1)
    assert names(got.model) == ["cam_backlash", "rocker_unbalance"]

    seen.clear()
    got = sel._impact_pair(exps, [play, unb], lambda _s: None, 1, free_offset=False)
    assert all("tacho_offset" not in names(m) for _, m in seen)
    assert names(got.model) == ["cam_backlash", "rocker_unbalance"]


def test_wrapped_brings_phases_back_into_their_turn_and_leaves_a_window_its_span():
    from ked_twin.analysis.selection import _wrapped

    load = Effect("process_load", {"torque": 1.0, "from_deg": -10.0, "to_deg": 370.0})
    got = _wrapped((Effect("rocker_unbalance", {"torque": 1.0, "phase": 6.411}),
                    Effect("rocker_unbalance", {"torque": 1.0, "phase": -0.5}), load))
    assert got[0].parameters["phase"] == pytest.approx(6.411 - 2.0 * math.pi)
    assert got[0].parameters["torque"] == 1.0
    assert got[1].parameters["phase"] == pytest.approx(2.0 * math.pi - 0.5)
    assert got[2] == load  # the whole turn stays the whole turn


@pytest.mark.parametrize("scanned_left, banded_left, banded_called", [
    (0.3, 0.008, True), (0.05, 0.2, True), (0.01, 0.008, False)])
def test_a_lone_plays_pair_scan_short_of_the_floor_is_tried_in_bands(monkeypatch, scanned_left,
                                                                     banded_left, banded_called):
    """After a lone play that leaves much (the partial path), its pair scan stopping above the
    stop (0.3 or 0.05 NRMSE left) has the play and the first round's unbalance fitted in
    widening bands as well, and the better pair is the one taken (the banded one at 0.008, the
    scanned one where the bands leave 0.2); a scan that reaches the floor (0.01) is taken as it
    is, with no banded fit. Fits, errors and floors are stubbed."""
    from types import SimpleNamespace

    import ked_twin.analysis.selection as sel

    class TakenError(Exception):
        pass

    ev = SimpleNamespace(nominal_change=0.002, nominal_periodic=True)
    exps = [SimpleNamespace(spread=0.005, ev=ev)]
    floor2 = sel.floor2_of(exps)
    cur0, left = 0.6, 0.4  # the play alone removes 56 % of the error: partial
    play = sel.Candidate("cam_backlash", {"g3": 1e-3}, (), select_nrmse=left, fit_nrmse=left)
    unb = sel.Candidate("rocker_unbalance", {"torque": 0.5, "phase": 0.5}, (),
                        select_nrmse=0.59, fit_nrmse=0.59)
    g3 = Effect("cam_backlash", {"g3": 1.6e-3})
    scanned = sel.Candidate("rocker_unbalance", {"torque": 1.2, "phase": 0.3}, (g3,),
                            select_nrmse=scanned_left, fit_nrmse=scanned_left)
    banded = sel.Candidate("rocker_unbalance", {"torque": 1.7, "phase": 0.1}, (g3,),
                           select_nrmse=banded_left, fit_nrmse=banded_left)
    errs = [((), cur0), (play.model, left), (scanned.model, scanned_left),
            (banded.model, banded_left)]
    calls: list[tuple] = []

    class Round:
        def __init__(self, *_a, **_k):
            pass

        def cheap_in_full(self):
            return [unb]

        pairable = more_pairable = unfitted = cheap_in_full

        def complete(self, _best):
            return [unb]

        def said(self, _say):
            return [sel.Candidate("rocker_unbalance", unb.parameters, play.model,
                                  select_nrmse=0.39, fit_nrmse=0.39)]

    def impact(_e, fits, _say, _w, only=None, free_offset=True):
        calls.append(([c.name for c in fits], only, free_offset))
        return banded

    floors = iter([floor2])

    def floor_with(_e, chosen, *_a):
        try:
            return next(floors)
        except StopIteration:
            raise TakenError(chosen) from None

    monkeypatch.setattr(sel, "pooled", lambda _e, _p, model, weighted=False: (
        next((v for m, v in errs if m == tuple(model)), 0.5), 0.0))
    monkeypatch.setattr(sel, "_fit_all", lambda *_a: [play, unb])
    monkeypatch.setattr(sel, "_Round", Round)
    monkeypatch.setattr(sel, "_scan_pairs", lambda *_a, **_k: scanned)
    monkeypatch.setattr(sel, "_impact_pair", impact)
    monkeypatch.setattr(sel, "_rescan_alone", lambda _e, model: model)
    monkeypatch.setattr(sel, "other_branch", lambda *_a, **_k: None)
    monkeypatch.setattr(sel, "joint_refine", lambda _e, model, *_a, **_k: model)
    monkeypatch.setattr(sel, "shake", lambda _e, model, *_a, **_k: model)
    monkeypatch.setattr(sel, "_floor_with", floor_with)
    with pytest.raises(TakenError) as got:
        sel.select(exps, ("cam_backlash", "rocker_unbalance"), lambda _s: None, workers=1)
    (chosen,) = got.value.args
    if banded_called:
        assert calls == [(["cam_backlash", "rocker_unbalance"], "cam_backlash", False)]
        better = banded if banded_left < scanned_left else scanned
        assert tuple(chosen) == better.model
    else:
        assert calls == []
        assert tuple(chosen) == scanned.model
