"""The machine configuration: the nominal file loads; bad input names the field."""

import copy

import pytest
import yaml

from ked_twin.model.machine import (
    DEFAULT_CONFIG,
    ConfigError,
    Response,
    load_machine,
    machine_from_dict,
)

RAW = yaml.safe_load(DEFAULT_CONFIG.read_text())


def test_nominal_loads_with_table1_values():
    m = load_machine()
    assert (m.J1, m.J2, m.k3_low, m.k3_high, m.tau_b) == (0.1206, 0.0922, 22346.0, 51498.0, 3.0)
    assert len(m.cam_law.segments) == 6


def test_round_trip():
    m = load_machine()
    assert machine_from_dict(m.to_dict()) == m


def test_a_response_the_file_carries_round_trips():
    """The steady response close_loop found the machine on (its cycle-start state at a speed)
    survives the YAML, as the numbers it was written with."""
    r = Response(396.3576, tuple(0.1 * k + 1e-9 for k in range(10)), "flank: alpha1 moved +2.5")
    m = load_machine().with_(responses=(r,))
    back = machine_from_dict(yaml.safe_load(yaml.safe_dump(m.to_dict())))
    assert back.responses == (r,)
    assert load_machine().responses == ()


RESPONSE = {"rpm": 300.0, "x0": [0.0] * 10, "origin": "run-up from rest"}


@pytest.mark.parametrize("bad,field", [
    ({"rpm": -1.0}, r"responses\[0\]\.rpm"),
    ({"rpm": "fast"}, r"responses\[0\]\.rpm"),
    ({"x0": [0.0] * 9}, r"responses\[0\]\.x0"),
    ({"x0": [0.0] * 9 + [float("nan")]}, r"responses\[0\]\.x0\[9\]"),
    ({"origin": 3}, r"responses\[0\]\.origin"),
])
def test_a_bad_response_names_its_field(bad, field):
    d = copy.deepcopy(RAW)
    d["responses"] = [{**RESPONSE, **bad}]
    with pytest.raises(ConfigError, match=field):
        machine_from_dict(d)
    d["responses"] = {"rpm": 300.0}
    with pytest.raises(ConfigError, match="responses: expected a list"):
        machine_from_dict(d)


def _broken(mutate):
    d = copy.deepcopy(RAW)
    mutate(d)
    return d


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d["inertia"].__setitem__("J2", -0.1), "J2"),
    (lambda d: d["inertia"].__setitem__("J4", 0.0), "J4"),
    (lambda d: d["stiffness"].__setitem__("k4", 0), "k4"),
    (lambda d: d["stiffness"].pop("k5"), "stiffness.k5"),
    (lambda d: d.pop("coulomb_friction"), "coulomb_friction"),
    (lambda d: d["inertia"].__setitem__("J1", "heavy"), "inertia.J1"),
    (lambda d: d["inertia"].__setitem__("J1", float("nan")), "inertia.J1"),
    (lambda d: d["cam_law"][2].__setitem__("type", "harmonic_wobble"), "cam_law[2].type"),
    (lambda d: d["cam_law"][3].__setitem__("from_deg", 155), "cam_law[3].from_deg"),
    (lambda d: d["cam_law"][-1].__setitem__("to_deg", 350), "to_deg"),
    (lambda d: d["cam_law"][1].__setitem__("lift", 0.4), "cam_law[1]"),
    (lambda d: d["cam_law"][0].__setitem__("lift_from", 0.1), "cam_law"),
    (lambda d: d["cam_law"][0].pop("lift_to"), "cam_law[0].lift_to"),
    (lambda d: d["backlash"].__setitem__("g1", -1e-3), "g1"),
])
def test_bad_config_names_field(mutate, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        machine_from_dict(_broken(mutate))


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_machine(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("inertia: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_machine(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level"):
        load_machine(bad)


def test_with_revalidates():
    with pytest.raises(ConfigError, match="J2"):
        load_machine().with_(J2=0.0)
