"""close_loop on plant recordings: every effect named and fitted, nominal left alone, bad input."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ked_twin.analysis.compare import twin_cycle
from ked_twin.analysis.selection import UNFITTED
from ked_twin.close_loop import main
from ked_twin.model.branches import CARRIED
from ked_twin.model.effects import NAMES, POSITIONAL, Effect
from ked_twin.model.machine import load_machine
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate, steady_cycle
from ked_twin.plant.spec import load as load_plant

from .effect_cases import draw_case, parameters_off

# parameters and speeds are drawn from it (the shipped bags use others); KED_TWIN_SEED picks
# another, bench/identification_rates.py gives the pass rate over several
SEED = int(os.environ.get("KED_TWIN_SEED", "2"))


def run(tmp_path, rec, name="rec"):
    bag = tmp_path / name
    write_bag(rec, bag)
    out = tmp_path / f"{name}.json"
    assert main([str(bag), "--json", str(out), "--no-figures"]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("name", NAMES)
def test_effect_is_found_and_fitted(tmp_path, name):
    rng = np.random.default_rng(SEED * 100 + NAMES.index(name))
    effect, rpm = draw_case(name, rng)
    rec = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                               seed=int(rng.integers(1_000_000))), effect)
    r = run(tmp_path, rec)
    assert r["effect"] is not None and r["effect"]["name"] == name, (effect, r["candidates"][:3])
    assert [e["name"] for e in r["effects"]] == [name], r["effects"]
    assert r["error_after"]["nrmse"] <= 0.5 * r["error_before"]["nrmse"]
    assert not parameters_off(effect, r["effect"]), (effect, r["effect"])
    assert next(c["name"] for c in r["candidates"]) == name
    assert {c["name"] for c in r["candidates"]} == set(NAMES)
    assert not [c for c in r["candidates"] if "error" in c], r["candidates"]  # no fitter raised


def _found_alone(tmp_path, rpm: float, seed: int, name: str, params: dict) -> dict:
    """close_loop on the plant with one effect (10 cycles, 0.3 % noise): it alone is named and
    the error after is under 0.02; its fitted parameters."""
    rec = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003, seed=seed),
                   [{"name": name, "parameters": params}])
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == [name], r["effects"]
    assert r["error_after"]["nrmse"] < 0.02, r["error_after"]
    return r["effect"]["parameters"]


def test_a_flywheel_is_found_in_its_resonance_hole(tmp_path):
    """J2 moves the lowest mode through the cycle's harmonics: at 395.1 rpm a flywheel of
    0.1628 kg m^2 leaves 0.005 at the truth and 0.6-0.8 from 5 % either side (the rates'
    seed-7 draw). The 8-point grid's best was 0.04 kg m^2, a speed ripple was named first and
    the flywheel second; now it alone, within 1 %."""
    got = _found_alone(tmp_path, 395.0588, 134630, "flywheel_change", {"J2": 0.16278})
    assert got["J2"] == pytest.approx(0.16278, rel=0.01)


def test_a_large_load_is_found_between_the_residuals_jumps(tmp_path):
    """2.73 N m over 287-13 deg at 363.8 rpm (the rates' seed-5 draw) does not superpose from
    its 5-degree sectors: the screen's best windows were 135 deg wide at 0.3 N m and the fit
    stopped at 0.64 N m over 275-25 deg, 0.055 NRMSE. The residual jumps at both true edges:
    that window, sized on its own response, is a start, and the fit reaches the truth."""
    load = {"torque": 2.7337, "from_deg": 287.077, "to_deg": 13.423}
    got = _found_alone(tmp_path, 363.8059, 734314, "process_load", load)
    assert got["torque"] == pytest.approx(load["torque"], rel=0.05), got
    for k in ("from_deg", "to_deg"):
        assert abs((got[k] - load[k] + 180.0) % 360.0 - 180.0) < 2.0, got


def test_a_large_dent_is_found_in_its_narrow_hole(tmp_path):
    """A 1.9 mrad dent at 103.4 deg, 22 deg wide, at 370.4 rpm (the rates' seed-10 draw):
    it leaves 0.005 at the truth and 0.13-0.2 from 3 deg either side, and the screen's nearest
    dent was 16 deg off; a bump at 94.9 deg was named (0.061). The centre scanned every degree
    around each sign's best start finds it, the sign right."""
    dent = {"height": -0.0019028, "center_deg": 103.422, "width_deg": 22.048}
    got = _found_alone(tmp_path, 370.4378, 82219, "cam_profile_error", dent)
    assert got["height"] == pytest.approx(dent["height"], rel=0.05), got
    assert abs(got["center_deg"] - dent["center_deg"]) < 1.0, got


def test_a_deep_dent_that_mimics_a_bump_a_few_degrees_on_is_a_dent(tmp_path):
    """A 1.6 mrad dent at 50.9 deg, 23.8 deg wide, at 283.3 rpm (a seed-7 draw of a dent with
    a meshing error): it leaves 0.004 at the truth and 0.12 one degree off; the screen's best
    dent was clipped to the height's bound 20 deg early, and a 1.4 mrad bump at 60.2 deg was
    named (0.075). The fitted bump's place and width, as a dent, scanned about it, is the
    start that reaches the truth."""
    dent = {"height": -0.0016088, "center_deg": 50.858, "width_deg": 23.771}
    got = _found_alone(tmp_path, 283.25715, 5, "cam_profile_error", dent)
    assert got["height"] == pytest.approx(dent["height"], rel=0.05), got
    assert abs(got["center_deg"] - dent["center_deg"]) < 1.0, got


@pytest.mark.slow
@pytest.mark.release  # 2-3 min; CI has this pair's shake (test_selection) and the bump with
def test_two_effects_at_once_are_both_found_and_fitted(tmp_path):  # friction (below)
    """A play and the unbalance that rattles it (a worn machine rarely has one fault), where
    the play alone removes more than half of the error (the shared recordings' S06 is the case
    where nothing alone does): the case bench/identification_rates.py --pairs drew for seed 1.
    Fitted alone the backlash took 0.00144 and left 0.36, and the unbalance, which does nothing
    alone, was never tried on top of it; now both are named, each parameter fitted, the error
    at the floor. That bench runs every pair of PAIRS over seeds."""
    effects = (Effect("cam_backlash", {"g3": 0.00213}),
               Effect("rocker_unbalance", {"torque": 1.26, "phase": 1.28}))
    rec = simulate(PlantConfig(rpm=257.8, cycles=10, noise_rel=0.003, seed=258), list(effects))
    r = run(tmp_path, rec)
    found = {e["name"]: e for e in r["effects"]}
    assert sorted(found) == sorted(e.name for e in effects), (effects, r["effects"])
    for e in effects:
        assert not parameters_off(e, found[e.name]), (e, found[e.name])
    assert r["error_after"]["nrmse"] < 0.1 * r["error_before"]["nrmse"], r["error_after"]
    # the round on top of the play lists the positional seconds its pair at the floor left
    # unfitted, with the reason and no error (null), beside the seconds fitted
    later = next(rd for rd in r["rounds"][1:] if len(rd) > 1)
    unfitted = {c["name"] for c in later if c.get("error") == UNFITTED}
    assert unfitted and unfitted <= set(POSITIONAL), later
    assert all(c["nrmse"] is None for c in later if c["name"] in unfitted)
    assert "rocker_unbalance" not in unfitted and all(
        c["nrmse"] is not None for c in later if c["name"] not in unfitted)


@pytest.mark.slow
@pytest.mark.release  # 2-4 min; CI has the partial rule (test_selection) and S06's pair
def test_a_play_that_explains_most_but_leaves_much_is_tried_with_a_second(tmp_path):
    """A play with the unbalance that rattles it at 255.1 rpm (the pairs' seed-4 draw): the
    play alone, fitted 7 % large, removes 93 % of the error above the floor but leaves 0.17,
    53x the floor's mean square with the play (0.024), and the unbalance refitted on that
    size takes nothing (0.04 N m): the play was named alone. What it leaves makes it partial,
    its size is scanned under each second, and both are named, right."""
    effects = (Effect("cam_backlash", {"g3": 0.0027974}),
               Effect("rocker_unbalance", {"torque": 0.91279, "phase": 4.7313}))
    rec = simulate(PlantConfig(rpm=255.05655, cycles=10, noise_rel=0.003, seed=797334),
                   list(effects))
    r = run(tmp_path, rec)
    found = {e["name"]: e for e in r["effects"]}
    assert sorted(found) == sorted(e.name for e in effects), (effects, r["effects"])
    for e in effects:
        assert not parameters_off(e, found[e.name], rel=0.05, deg=3.0), (e, found[e.name])
    assert r["error_after"]["nrmse"] < 0.02, r["error_after"]


@pytest.mark.slow
def test_two_effects_on_the_response_the_machine_is_on(tmp_path):
    """An unbalance with a meshing error at 396.4 rpm (the pairs' seed-2 draw): the plant runs
    on a response of that machine the solves from the nominal branch do not reach, and a speed
    ripple was named third for the 4 % between them. On the other response (a belt on its
    other flanks, found at the effects' sizes 10 % up) both are named, right, and nothing else;
    the report says which response was used."""
    effects = (Effect("belt_meshing", {"amplitude": 9.287e-4, "teeth": 24, "element": 4}),
               Effect("rocker_unbalance", {"torque": 1.9978, "phase": 6.1709}))
    rec = simulate(PlantConfig(rpm=396.3576, cycles=10, noise_rel=0.003, seed=2396),
                   [e.to_dict() for e in effects])
    r = run(tmp_path, rec)
    found = {e["name"]: e for e in r["effects"]}
    assert sorted(found) == sorted(e.name for e in effects), (effects, r["effects"])
    for e in effects:
        assert not parameters_off(e, found[e.name]), (e, found[e.name])
    assert r["error_after"]["nrmse"] < 0.01, r["error_after"]
    used = r["branch"]["with_effects"][0]
    assert used and used[0]["used"].startswith("flank: "), r["branch"]
    # the machine file carries that response: the comparator's twin runs on it
    m = load_machine(tmp_path / "rec.machine.yaml")
    assert [x.origin for x in m.responses] == [used[0]["used"]]
    twin = twin_cycle(m, r["speed_rpm"])
    plant = steady_cycle(396.3576, [e.to_dict() for e in effects], n=720).a_t / m.R_a
    err = twin.at(np.arange(720) / 720 * twin.period) - plant
    assert np.sqrt(np.mean(err**2) / np.mean(plant**2)) < 0.01


def test_nominal_recording_names_nothing(tmp_path):
    """At 187.3 rpm the nominal machine has no repeating cycle (the plant's warm-up never
    settles): 60 cycles of it give such a recording as well as its default 240 (35 s more)."""
    rec = simulate(PlantConfig(rpm=187.3, cycles=10, seed=5, max_warmup_cycles=60))
    assert not rec.converged
    r = run(tmp_path, rec)
    assert r["schema"] == "ked_twin.close_loop/2"
    assert r["effects"] == []
    assert r["effect"] is None
    assert r["error_after"] == r["error_before"]
    assert r["speed_rpm"] == pytest.approx(187.3, rel=2e-3)  # found from the tachometer alone
    assert r["cycles"]["fitted"] >= 1 and r["cycles"]["evaluated"] >= 1


@pytest.mark.parametrize("rpm", [550.0, 600.0])
def test_nominal_recording_at_the_top_speeds_names_nothing(tmp_path, rpm):
    """Outside the range MODEL.md's checks cover, a nominal machine is still nominal, and the
    report says the speed is outside the checked range."""
    r = run(tmp_path, simulate(PlantConfig(rpm=rpm, cycles=8, seed=int(rpm))))
    assert r["effects"] == [], (r["effects"], r["reason"])
    assert any("outside" in n for n in r["notes"]), r["notes"]


@pytest.mark.release  # 2 min (the plant's warm-up); CI has the 550 and 600 rpm nominal cases
def test_nominal_recording_at_20_rpm_names_nothing(tmp_path):
    """At 20 rpm the belts' traverse friction could carry the whole drive: under the bare
    set-valued law the twin kept them mid-gap, had no 6 Hz mode, was 0.11 from the plant and
    blamed an effect after a quarter of an hour. With creep below the line (creep_scale) the
    twin's steady state is the plant's; nothing is named, and the report says the speed is
    outside the checked range."""
    r = run(tmp_path, simulate(PlantConfig(rpm=20.0, cycles=4, seed=20)))
    assert r["effects"] == [], (r["effects"], r["reason"])
    assert r["error_before"]["nrmse"] < 0.03, r["error_before"]
    assert any("outside" in n for n in r["notes"]), r["notes"]


def test_effect_outside_the_list_is_described_not_forced(tmp_path):
    """A physical change EFFECTS.md lacks: a stiffer rocker shaft (k5 + 40 %, a reinforced
    rocker), which no candidate parametrises. The residual is described where the rocker's
    ringing is (the rises and the return, 100-500 Hz); an effect named must not be worse."""
    rec = simulate(PlantConfig(rpm=203.0, cycles=10, seed=8, noise_rel=0.003),
                   machine=load_plant(k5=9745.0 * 1.4))
    r = run(tmp_path, rec)
    assert r["error_after"]["nrmse"] <= r["error_before"]["nrmse"] + 1e-12
    where = r["residual"]["where_cam_angle_deg"]
    dwell = sum(v for k, v in where.items() if int(k.split("-")[0]) in (300, 330))
    assert dwell < 0.2, where  # the last dwell, far from the cam's motion, is quiet
    bands = r["residual"]["bands"]
    assert bands["100-200 Hz"] + bands["200-500 Hz"] > 0.5, bands


def test_process_load_residual_is_described_in_its_window(tmp_path):
    """The residual's description names the window where the load acts."""
    load = {"name": "process_load",
            "parameters": {"torque": 1.5, "from_deg": 215.0, "to_deg": 262.0}}
    rec = simulate(PlantConfig(rpm=251.0, cycles=10, seed=12, noise_rel=0.003), [load])
    r = run(tmp_path, rec)
    where = r["residual"]["where_cam_angle_deg"]
    inside = sum(v for k, v in where.items() if 180 <= int(k.split("-")[0]) < 300)
    assert inside > 1.2 * 4 / 12, where  # more than its share of the cycle
    assert r["effects"][0]["name"] == "process_load"
    p = r["effects"][0]["parameters"]
    assert abs(p["from_deg"] - 215.0) < 10 and abs(p["to_deg"] - 262.0) < 10


def test_a_load_fitted_short_of_its_opening_edge_is_scanned_wide(tmp_path):
    """The load identification_rates draws for seed 1 (1.43 N m over 207.6-245.2 deg at 340.6
    rpm): refined from its best start it opened 16 deg late at 0.024 NRMSE, 1.49x the floor,
    where another start was tried only above 1.5x; the truth reaches 0.006. Any refined fit
    above the floor now tries the wide edge scan, and the window is the truth's."""
    rng = np.random.default_rng(1 * 100 + NAMES.index("process_load"))
    effect, rpm = draw_case("process_load", rng)
    rec = simulate(PlantConfig(rpm=rpm, cycles=10, noise_rel=0.003,
                               seed=int(rng.integers(1_000_000))), effect)
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == ["process_load"], r["effects"]
    p, truth = r["effects"][0]["parameters"], effect.parameters
    for k in ("from_deg", "to_deg"):
        assert abs(p[k] - truth[k]) < 2.0, (p, truth)
    assert abs(p["torque"] / truth["torque"] - 1.0) < 0.05, (p, truth)
    assert r["error_after"]["nrmse"] < 0.012, r["error_after"]


def test_a_small_load_ending_in_the_dwell_is_fitted_out_of_the_first_starts_basin(tmp_path):
    """At 180 rpm a 0.5 N m load over 100-140 deg responds far from the sectors' superposition
    the screen ranks by: the best start (102-130) refines into a ripple of the cost at 0.03
    NRMSE, torque 26 % high. The next start out of the edge scan's reach is refined too."""
    load = {"name": "process_load",
            "parameters": {"torque": 0.5, "from_deg": 100.0, "to_deg": 140.0}}
    rec = simulate(PlantConfig(rpm=180.0, cycles=10, seed=7, noise_rel=0.005), [load])
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == ["process_load"], r["effects"]
    p, u = r["effects"][0]["parameters"], r["effects"][0]["uncertainty"]
    assert abs(p["torque"] / 0.5 - 1.0) < 0.1 and abs(p["to_deg"] - 140.0) < 3.0, p
    # the rocker hardly moves where the window starts: a Coulomb load there does little
    assert abs(p["from_deg"] - 100.0) < max(10.0, 3.0 * u["from_deg"]), (p, u)
    assert r["error_after"]["nrmse"] < 0.015, r["error_after"]


def test_a_small_dent_is_a_dent(tmp_path):
    """The follower answers a dent otherwise than minus a bump (65 % off at 250 rpm for a
    0.6 mrad dent): screened on a bump's response alone it was fitted as a bump."""
    dent = {"name": "cam_profile_error",
            "parameters": {"height": -6e-4, "center_deg": 100.0, "width_deg": 10.0}}
    rec = simulate(PlantConfig(rpm=250.0, cycles=10, seed=3, noise_rel=0.005), [dent])
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == ["cam_profile_error"], r["effects"]
    p = r["effects"][0]["parameters"]
    assert abs(p["height"] / -6e-4 - 1.0) < 0.1, p
    assert abs(p["center_deg"] - 100.0) < 2.0 and abs(p["width_deg"] / 10.0 - 1.0) < 0.1, p
    assert r["error_after"]["nrmse"] < 0.015, r["error_after"]


def test_a_ripple_whose_linear_phase_is_wrong_is_found_by_its_phase_scan(tmp_path):
    """At 330 rpm an order-2 ripple's linear pair puts its phase 210 deg off and ranks order 2
    last: order 10 was fitted, a process load took the first round and the ripple came second."""
    ripple = {"name": "input_speed_ripple",
              "parameters": {"amplitude": 4e-3, "order": 2, "phase": 4.0}}
    rec = simulate(PlantConfig(rpm=330.0, cycles=10, seed=5, noise_rel=0.005), [ripple])
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == ["input_speed_ripple"], r["effects"]
    p = r["effects"][0]["parameters"]
    assert p["order"] == 2 and abs(p["amplitude"] / 4e-3 - 1.0) < 0.1, p
    assert abs(math.remainder(p["phase"] - 4.0, 2 * math.pi)) < math.radians(10.0), p
    assert r["error_after"]["nrmse"] < 0.015, r["error_after"]


@pytest.mark.parametrize("rpm, order, amplitude, phase", [
    (350.0, 1, 6e-3, 2.0),     # 5.8 Hz: the 5.9 Hz mode
    (415.5, 2, 8.7e-3, 5.66),  # 13.9 Hz: the 14.1 Hz mode
])
def test_a_ripple_on_a_belt_mode_is_found(tmp_path, rpm, order, amplitude, phase):
    """A ripple whose frequency sits on a belt mode swings the camshaft by tens of degrees: its
    response is far from linear in its size. At 350 rpm the linear pair's size and phase left
    0.51 of 0.99, and a vestigial unbalance was named beside the ripple in 378 s. At 415.5 rpm
    the swing looks like the tachometer 4.8 deg late; fitted from there the ripple left 0.33,
    and a process load with a flywheel change were named."""
    ripple = {"name": "input_speed_ripple",
              "parameters": {"amplitude": amplitude, "order": order, "phase": phase}}
    rec = simulate(PlantConfig(rpm=rpm, cycles=10, seed=7, noise_rel=0.005), [ripple])
    r = run(tmp_path, rec)
    assert [e["name"] for e in r["effects"]] == ["input_speed_ripple"], r["effects"]
    p = r["effects"][0]["parameters"]
    assert p["order"] == order and abs(p["amplitude"] / amplitude - 1.0) < 0.05, p
    assert abs(math.remainder(p["phase"] - phase, 2 * math.pi)) < math.radians(5.0), p
    assert r["error_after"]["nrmse"] < 0.015, r["error_after"]
    assert abs(r["tacho_offset_deg"]["value"]) < 0.3, r["tacho_offset_deg"]


def test_a_load_running_into_the_dwell_is_sized_and_its_closing_edge_said_uncertain(tmp_path):
    """At 382 rpm a 1.77 N m load over 270-337 deg closes in the dwell, where the rocker hardly
    moves: no screened window lay near it, and the best refined to 1.01 N m over 259-307 deg
    at 0.027 NRMSE, the closing edge reported to 1.5 deg. Now the torque and the opening edge
    are found, and the closing edge's uncertainty spans where it could be."""
    load = {"name": "process_load",
            "parameters": {"torque": 1.766, "from_deg": 269.7, "to_deg": 337.2}}
    r = run(tmp_path, simulate(PlantConfig(rpm=382.1, cycles=10, seed=11, noise_rel=0.003),
                               [load]))
    assert [e["name"] for e in r["effects"]] == ["process_load"], r["effects"]
    e = r["effects"][0]
    p, u = e["parameters"], e["uncertainty"]
    assert abs(p["torque"] / 1.766 - 1.0) < 0.1 and abs(p["from_deg"] - 269.7) < 2.0, e
    assert abs(p["to_deg"] - 337.2) < 2.0 * u["to_deg"] + 2.0, e
    assert u["from_deg"] < 2.0, e  # the opening edge, on the rise, stays sharp
    assert r["error_after"]["nrmse"] < 0.015, r["error_after"]


@pytest.mark.parametrize("deg", [1.0, 3.0, 10.0])
def test_tachometer_offset_is_estimated_and_blames_nothing(tmp_path, deg):
    rec = simulate(PlantConfig(rpm=250.0, cycles=8, seed=20 + int(deg), noise_rel=0.003,
                               tacho_offset_deg=deg))
    r = run(tmp_path, rec)
    assert r["effects"] == [], r["effects"]
    assert abs(r["tacho_offset_deg"]["value"] - deg) < 0.3, r["tacho_offset_deg"]


@pytest.mark.slow
def test_tachometer_offset_moves_no_effect_parameter(tmp_path):
    """A cam profile error's centre is the parameter an offset could masquerade as: with the
    tachometer 10 deg off, the same machine gives the same effect, its parameters the same within
    their uncertainty (plus 0.3 deg, the offset's own tolerance, or 1 % of a size), and the
    offset found. Before the offset was refitted with the leading candidates, a speed ripple
    was named here."""
    bump = {"name": "cam_profile_error",
            "parameters": {"height": 0.0012, "center_deg": 140.0, "width_deg": 18.0}}
    r = {deg: run(tmp_path, simulate(PlantConfig(rpm=262.0, cycles=8, seed=41, noise_rel=0.003,
                                                 tacho_offset_deg=deg), [bump]), f"off{deg}")
         for deg in (0.0, 10.0)}
    assert abs(r[10.0]["tacho_offset_deg"]["value"] - 10.0) < 0.3, r[10.0]["tacho_offset_deg"]
    assert [e["name"] for e in r[0.0]["effects"]] == [e["name"] for e in r[10.0]["effects"]] \
        == ["cam_profile_error"], (r[0.0]["effects"], r[10.0]["effects"])
    a, b = r[0.0]["effects"][0], r[10.0]["effects"][0]
    for k in ("height", "center_deg", "width_deg"):
        # the reported uncertainty is the noise's; the twin's own mismatch with an
        # independent plant moves a size by about 1 % (the shared recordings: 0.2-0.9 %)
        u = 3 * math.hypot(a["uncertainty"][k], b["uncertainty"][k])
        tol = u + (0.3 if k.endswith("_deg") else 0.01 * abs(a["parameters"][k]))
        assert abs(a["parameters"][k] - b["parameters"][k]) <= tol, (k, a, b)


def test_a_slow_daq_is_compared_low_passed_and_its_effect_still_found(tmp_path):
    """A 1 kHz DAQ (below 2.5x the 424 Hz mode, above it: no aliasing of the mode): the notes
    say so and which effects cannot be judged, those are not tried, and an unbalance (a low
    band effect) is still named and fitted."""
    unb = {"name": "rocker_unbalance", "parameters": {"torque": 0.9, "phase": 2.1}}
    r = run(tmp_path, simulate(PlantConfig(rpm=251.3, cycles=10, fs=1000.0, seed=61,
                                           noise_rel=0.003), [unb]))
    slow = [n for n in r["notes"] if "sampled at 1000 Hz" in n]
    assert slow and all(x in slow[0] for x in ("cam_backlash", "belt_meshing",
                                               "cam_profile_error")), r["notes"]
    tried = {c["name"] for c in r["candidates"]}
    assert not tried & {"cam_backlash", "belt_meshing", "cam_profile_error"}, tried
    assert [e["name"] for e in r["effects"]] == ["rocker_unbalance"], r["effects"]
    assert not parameters_off(Effect(unb["name"], unb["parameters"]), r["effects"][0])


def test_two_speeds_fit_one_machine(tmp_path):
    """The machine restarted at another speed: never one average nor one noise floor; one
    belt fitted to both, the error reported per part."""
    rec = simulate(PlantConfig(segments=((280.0, 6), (320.0, 6)), seed=31, noise_rel=0.003),
                   [{"name": "belt_stiffness_loss", "parameters": {"k4": 3000.0}}])
    r = run(tmp_path, rec)
    assert len(r["speeds_rpm"]) == 2
    assert [e["name"] for e in r["effects"]] == ["belt_stiffness_loss"]
    assert abs(r["effects"][0]["parameters"]["k4"] - 3000.0) < 0.1 * (4378.0 - 3000.0)
    assert len(r["error_after"]["parts"]) == 2
    assert all(p["nrmse"] < 0.03 for p in r["error_after"]["parts"]), r["error_after"]
    # physics transfers: each speed predicted by the belt fitted at the other alone
    assert sorted(x["speed_rpm"] for x in r["transfer"]) == sorted(r["speeds_rpm"])
    for x in r["transfer"]:
        assert x["fitted_at_rpm"] == [s for s in r["speeds_rpm"] if s != x["speed_rpm"]]
        assert x["nrmse_held_out"] < 0.2 * x["nrmse_before"], r["transfer"]


def test_the_loop_can_be_iterated(tmp_path):
    """close_loop --machine REPORT.machine.yaml starts from what the first run found."""
    load = {"name": "process_load",
            "parameters": {"torque": 1.8, "from_deg": 215.0, "to_deg": 262.0}}
    rec = simulate(PlantConfig(rpm=302.7, cycles=10, seed=2, noise_rel=0.003), [load])
    first = run(tmp_path, rec, "first")
    assert [e["name"] for e in first["effects"]] == ["process_load"]
    bag = tmp_path / "first"
    out = tmp_path / "second.json"
    assert main([str(bag), "--json", str(out), "--no-figures", "--machine",
                 str(tmp_path / "first.machine.yaml")]) == 0
    second = json.loads(out.read_text())
    assert second["error_before"]["nrmse"] == pytest.approx(first["error_after"]["nrmse"],
                                                             rel=0.05)
    assert second["effects"] == []
    # started where the first run left the machine: the response its file carries
    assert second["branch"]["used"][0].startswith(CARRIED), second["branch"]


@pytest.mark.slow
def test_a_drifting_belt_is_refitted_from_the_adopted_machine(tmp_path):
    """The belt goes on losing tension after its loss was adopted (k4 3300, then 2900 N m/rad):
    the analysis from the adopted machine (what the comparator's re-fit runs) names the same
    effect again at its new value, and the machine it writes holds it once, at that value."""
    def belt(k4):
        return [{"name": "belt_stiffness_loss", "parameters": {"k4": k4}}]
    first = run(tmp_path, simulate(PlantConfig(rpm=285.0, cycles=8, seed=51, noise_rel=0.003),
                                   belt(3300.0)), "shift1")
    assert [e["name"] for e in first["effects"]] == ["belt_stiffness_loss"]
    write_bag(simulate(PlantConfig(rpm=285.0, cycles=8, seed=52, noise_rel=0.003),
                       belt(2900.0)), tmp_path / "shift2")
    out = tmp_path / "shift2.json"
    assert main([str(tmp_path / "shift2"), "--json", str(out), "--no-figures", "--machine",
                 str(tmp_path / "shift1.machine.yaml")]) == 0
    second = json.loads(out.read_text())
    assert [e["name"] for e in second["effects"]] == ["belt_stiffness_loss"], second["effects"]
    assert second["effects"][0]["parameters"]["k4"] == pytest.approx(2900.0, rel=0.03)
    assert second["error_after"]["nrmse"] < 0.5 * second["error_before"]["nrmse"]
    m = load_machine(tmp_path / "shift2.machine.yaml")
    assert m.k4 == pytest.approx(2900.0, rel=0.03)
    held = [e for e in m.extra["effects"] if e["name"] == "belt_stiffness_loss"]
    assert len(held) == 1 and held[0]["parameters"]["k4"] == pytest.approx(m.k4)


def test_augmented_machine_loads(tmp_path):
    eff = Effect("belt_stiffness_loss", {"k4": 2500.0})
    rec = simulate(PlantConfig(rpm=250.0, cycles=8, seed=9, noise_rel=0.003), eff)
    r = run(tmp_path, rec, "k4")
    m = load_machine(tmp_path / "k4.machine.yaml")
    assert r["effect"]["name"] == "belt_stiffness_loss"
    assert m.k4 == pytest.approx(r["effect"]["parameters"]["k4"])
    assert [e["name"] for e in m.extra["effects"]] == ["belt_stiffness_loss"]


@pytest.mark.parametrize("case", ["missing", "too_short", "no_tacho"])
def test_bad_input_exit_2(tmp_path, case):
    bag = tmp_path / "bag"
    if case != "missing":
        rec = simulate(PlantConfig(rpm=300.0, cycles=1 if case == "too_short" else 4, seed=1))
        if case == "no_tacho":
            rec.tacho = rec.tacho[:0]
        write_bag(rec, bag)
    p = subprocess.run([sys.executable, "-m", "ked_twin.close_loop", str(bag), "--json",
                        str(tmp_path / "r.json")], capture_output=True, text=True)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert not (tmp_path / "r.json").exists()


def test_a_narrow_bump_with_more_friction_is_a_bump_and_the_friction_named(tmp_path):
    """An 11 deg cam bump at 369 rpm under a friction increase (a pair drawn by seed 2): the
    profile's screen at 5 deg steps and one width took it for a dent 7 deg on (height -0.00196,
    error after 0.11), and later rounds tried only the first round's best four, where the
    friction increase, which does nothing alone, never was. Then the bump was found, and the
    friction fitted under the tachometer correction refitted with the bump alone (0.086 deg
    here) stopped at Mf2 1.4 for 3.5 and lost to a small process load: a friction shifts the
    cycle as the correction does, and the correction had taken its share. With the correction
    freed (`selection._offset_freed`) the friction is named second, its drift within the
    rates' bar, or (a flywheel change and a speed ripple explain what the bump leaves about as
    well at this speed, a resonance's flank) the one named second is said as good as it."""
    bump = Effect("cam_profile_error", {"height": 0.00186, "center_deg": 297.0, "width_deg": 11.5})
    friction = Effect("friction_increase", {"Mf2": 3.53})
    rec = simulate(PlantConfig(rpm=369.3, cycles=8, noise_rel=0.003, seed=369), [bump, friction])
    r = run(tmp_path, rec)
    found = {e["name"]: e for e in r["effects"]}
    assert len(r["effects"]) == 2 and r["effects"][0]["name"] == "cam_profile_error", \
        (r["effects"], r["reason"])
    assert not parameters_off(bump, found["cam_profile_error"]), found["cam_profile_error"]
    second = r["effects"][1]
    if second["name"] == "friction_increase":
        assert not parameters_off(friction, second), second
    else:
        assert "friction_increase" in second["ambiguous_with"], second
    assert r["error_after"]["nrmse"] < 0.02, r["error_after"]
