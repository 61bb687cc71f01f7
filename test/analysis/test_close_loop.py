"""close_loop on plant recordings: every effect named and fitted, nominal left alone, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ked_twin.close_loop import main
from ked_twin.model.effects import NAMES, Effect
from ked_twin.model.machine import load_machine
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate
from ked_twin.plant.spec import load as load_plant

from .effect_cases import draw_case, first_param_error

SEED = 2  # parameters and speeds are drawn from it; the shipped bags use others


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
    assert r["error_after"]["nrmse"] <= 0.5 * r["error_before"]["nrmse"]
    assert first_param_error(effect, r["effect"]) < 0.25
    assert next(c["name"] for c in r["candidates"]) == name
    assert {c["name"] for c in r["candidates"]} == set(NAMES)


def test_nominal_recording_names_nothing(tmp_path):
    rec = simulate(PlantConfig(rpm=187.3, cycles=10, seed=5))
    r = run(tmp_path, rec)
    assert r["schema"] == "ked_twin.close_loop/1"
    assert r["effect"] is None
    assert r["error_after"] == r["error_before"]
    assert r["speed_rpm"] == pytest.approx(187.3, rel=2e-3)  # found from the tachometer alone
    assert r["cycles"]["fitted"] >= 1 and r["cycles"]["evaluated"] >= 1


def test_effect_outside_the_list_is_described_not_forced(tmp_path):
    """A physical change EFFECTS.md lacks: a stiffer rocker shaft (k5 + 40 %, a reinforced
    rocker), which no candidate parametrises. Whatever is named must not make things worse."""
    rec = simulate(PlantConfig(rpm=203.0, cycles=10, seed=8, noise_rel=0.003),
                   machine=load_plant(k5=load_plant().k5 * 1.4))
    r = run(tmp_path, rec)
    assert r["error_after"]["nrmse"] <= r["error_before"]["nrmse"] + 1e-12
    assert r["residual"]["relative_rms"] > 0.0 and r["residual"]["top_orders"]
    assert r["reason"]


def test_augmented_machine_loads(tmp_path):
    eff = Effect("belt_stiffness_loss", {"k4": 2500.0})
    rec = simulate(PlantConfig(rpm=250.0, cycles=8, seed=9, noise_rel=0.003), eff)
    r = run(tmp_path, rec, "k4")
    m = load_machine(tmp_path / "k4.machine.yaml")
    assert r["effect"]["name"] == "belt_stiffness_loss"
    assert m.k4 == pytest.approx(r["effect"]["parameters"]["k4"])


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
