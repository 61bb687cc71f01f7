"""The loop closing by itself, live (issue 12): a recording with an effect replayed by the player
(a real process, looping) into a comparator with auto_close_loop on: WARN, an analysis of its
own, the augmented machine adopted, the following cycles at the noise floor, the sim following
the adopted machine; a nominal recording: nothing adopted. And the sim switching machines on
ked_params' machine_config and back, at a cycle boundary, without a jump."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64MultiArray, String

from ked_twin.analysis.compare import twin_cycle
from ked_twin.model.effects import Effect, machine_with_effects
from ked_twin.model.machine import machine_from_dict, nominal
from ked_twin.nodes.comparator_node import ComparatorNode
from ked_twin.nodes.messages import read_labelled_array
from ked_twin.nodes.param_node import ParamNode
from ked_twin.nodes.sim_node import SimNode
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate

from .rosutil import ros_context, spinning, wait_for
from .test_param_sim import set_param
from .test_replay import play

pytestmark = pytest.mark.ros
RPM = 250.0
BELT = Effect("belt_stiffness_loss", {"k4": 2500.0})  # cheap to identify (one parameter)
NOISE_FLOOR = 0.03


class Probe(Node):
    """Diagnostics, the adopted machine and the twin's cycles, as an outside tool sees them."""

    def __init__(self) -> None:
        super().__init__("auto_probe")
        self.diags: list[tuple[float, DiagnosticStatus]] = []
        self.adopted: list[str] = []
        self.cycles: list[tuple[float, dict]] = []
        self.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(
            (time.monotonic(), s) for s in m.status), 100)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, "/comparator/adopted_machine",
                                 lambda m: self.adopted.append(m.data), latched)
        self.create_subscription(Float64MultiArray, "/twin/cycle", lambda m: self.cycles.append(
            (time.monotonic(), read_labelled_array(m))), 50)

    def statuses(self, name: str) -> list[tuple[float, DiagnosticStatus]]:
        return [(t, s) for t, s in self.diags if s.name == name]


def nrmse_on_angle(cycle: dict, m, rpm: float) -> float:
    """A /twin/cycle (on cam angles) against machine m's steady cycle at rpm."""
    tw = twin_cycle(m, rpm)
    a = cycle["rocker_accel"]
    # the cycle's cam-angle grid to time, through its own camshaft speed
    dt = np.diff(cycle["cam_angle"], append=2 * np.pi) / (cycle["camshaft_speed_rpm"] * np.pi / 30)
    tau = np.concatenate([[0.0], np.cumsum(dt)[:-1]]) * tw.period / dt.sum()
    return float(np.sqrt(np.mean((a - tw.at(tau)) ** 2)) / np.sqrt(np.mean(a ** 2)))


def comparator(**params) -> ComparatorNode:
    return ComparatorNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("auto")
    out = {}
    for name, eff in (("belt", BELT), ("nominal", None)):
        rec = simulate(PlantConfig(rpm=RPM, cycles=14, fs=2500.0, noise_rel=0.003, seed=7),
                       *([eff] if eff else []))
        write_bag(rec, d / name)
        out[name] = d / name
    return out


def test_live_loop_adopts_the_effect_and_nothing_on_a_nominal_machine(bags):
    with ros_context():
        comp = comparator(auto_close_loop=True, warn_nrmse=0.05, auto_window_cycles=6,
                          auto_min_interval_s=5.0)
        sim = SimNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM),
                                           Parameter("follow_adopted_machine", value=True)])
        probe = Probe()
        with spinning(comp, sim, probe):
            proc = play(bags["belt"], "--loop")
            t0 = time.monotonic()
            try:
                wait_for(lambda: comp.adoptions, 60, "an adoption")
                t_adopt = time.monotonic()
                n_adopt = comp.cycles_compared
                wait_for(lambda: comp.cycles_compared >= n_adopt + 8, 30, "cycles after it")
                wait_for(lambda: sim.machine_switches >= 1, 10, "the sim's switch")
                n_switch = len(probe.cycles)
                wait_for(lambda: len(probe.cycles) >= n_switch + 4, 10, "the sim's new cycles")
                n_total = comp.cycles_compared
            finally:
                proc.terminate()
                proc.communicate(timeout=30)
        results = list(comp.results)[-(n_total - n_adopt):]
        levels = [s.level for _, s in probe.statuses("ked_comparator")]
        auto = [s for _, s in probe.statuses("ked_comparator/auto_close_loop")]
    a = comp.adoptions[0]
    print(f"\nadopted after {t_adopt - t0:.1f} s of replay ({a['since_first_warn_s']:.1f} s from "
          f"the first cycle above warn, analysis {a['analysis_s']:.1f} s): "
          f"{a['effects']}, nrmse {a['nrmse_before']:.3f} -> {a['nrmse_after']:.3f}; cycles "
          f"after: {[round(c.nrmse, 4) for c in results]}")
    # WARN first, then one analysis, one adoption, and only one in all
    assert DiagnosticStatus.WARN in levels or DiagnosticStatus.ERROR in levels
    assert len(comp.adoptions) == 1 and comp.auto_runs == 1
    assert [e["name"] for e in a["effects"]] == ["belt_stiffness_loss"]
    assert a["effects"][0]["parameters"]["k4"] == pytest.approx(2500.0, rel=0.05)
    assert a["nrmse_after"] < 0.5 * a["nrmse_before"]
    # the twin in use is the augmented machine: every cycle since at the noise floor
    assert [e["name"] for e in comp.machine.extra["effects"]] == ["belt_stiffness_loss"]
    after = [c.nrmse for c in results[2:]]  # the first may have been queued on the old twin
    assert len(after) >= 5 and max(after) < NOISE_FLOOR, after
    # said on /diagnostics with its parameters and uncertainty, and published latched
    said = [s for s in auto if any(kv.key == "adoptions" and kv.value == "1" for kv in s.values)]
    assert said, [s.message for s in auto]
    keys = {kv.key: kv.value for kv in said[-1].values}
    assert "belt_stiffness_loss.k4" in keys and "+-" in keys["belt_stiffness_loss.k4"]
    assert float(keys["adopted_nrmse_after"]) < float(keys["adopted_nrmse_before"])
    assert len(probe.adopted) == 1
    published = machine_from_dict(yaml.safe_load(probe.adopted[0]))
    assert published.extra["effects"][0]["name"] == "belt_stiffness_loss"
    # the sim follows it: its cycles are the augmented machine's, no longer the nominal one's
    assert sim.machine_switches == 1
    last = probe.cycles[-1][1]
    e_aug, e_nom = nrmse_on_angle(last, published, RPM), nrmse_on_angle(last, nominal(), RPM)
    print(f"sim's last cycle against the augmented twin {e_aug:.4f}, the nominal {e_nom:.4f}")
    assert e_aug < 0.03 and e_nom > 2 * e_aug

    # a nominal machine: the same number of cycles, every analysis allowed, nothing adopted
    with ros_context():
        comp = comparator(auto_close_loop=True, warn_nrmse=0.0, auto_window_cycles=6,
                          auto_min_interval_s=5.0)
        with spinning(comp):
            proc = play(bags["nominal"], "--loop")
            try:
                wait_for(lambda: comp.cycles_compared >= n_total, 75, "as many cycles")
            finally:
                proc.terminate()
                proc.communicate(timeout=30)
            wait_for(lambda: not comp._analysing.locked(), 30, "the last analysis")
    print(f"nominal: {comp.cycles_compared} cycles, {comp.auto_runs} analyses, "
          f"{len(comp.adoptions)} adoptions, last {comp.last_auto}")
    assert comp.auto_runs >= 1  # it did look (warn 0: every cycle is above it) ...
    assert comp.adoptions == [] and not comp.machine.extra.get("effects")  # ... and took nothing
    assert comp.last_auto is not None and comp.last_auto["adopted"] is False


def machine_file(m, path):
    """m written as a machine_config YAML at path (returned)."""
    path.write_text(yaml.safe_dump(m.to_dict(), sort_keys=False))
    return path


def params_and_sim(rpm: float = 250.0):
    """ked_params and a sim at rpm, a Probe, and a SetParameters client of ked_params."""
    params = ParamNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=rpm)])
    sim = SimNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=rpm)])
    probe = Probe()
    return params, sim, probe, probe.create_client(SetParameters, "/ked_params/set_parameters")


def test_sim_switches_machine_on_ked_params_and_back(tmp_path):
    """machine_config on ked_params: the sim runs that machine from its next cycle boundary,
    continuing from its state (no jump), and '' brings the nominal machine back."""
    aug = machine_with_effects(nominal(), Effect("belt_stiffness_loss", {"k4": 2500.0}))
    path = machine_file(aug, tmp_path / "belt.yaml")
    with ros_context():
        params, sim, probe, client = params_and_sim()
        with spinning(params, sim, probe):
            wait_for(lambda: sim._fetched and len(probe.cycles) >= 3, 20, "the sim's cycles")
            assert not set_param(client, "machine_config", str(tmp_path / "nope.yaml")).successful
            r = set_param(client, "machine_config", str(path))
            assert r.successful, r.reason
            wait_for(lambda: sim.machine_switches == 1, 10, "the switch")
            n1 = len(probe.cycles)
            wait_for(lambda: len(probe.cycles) >= n1 + 3, 10, "cycles of the new machine")
            on_aug = [c for _, c in probe.cycles]
            assert params.get_parameter("model.k4").value == 2500.0
            assert sim.get_parameter("machine_config").value == str(path)
            assert set_param(client, "machine_config", "").successful
            wait_for(lambda: sim.machine_switches == 2, 10, "the switch back")
            n2 = len(probe.cycles)
            wait_for(lambda: len(probe.cycles) >= n2 + 3, 10, "cycles of the nominal machine")
            back = [c for _, c in probe.cycles]
    m0 = nominal()
    assert params.get_parameter("model.k4").value == m0.k4
    before, settled = on_aug[n1 - 3], on_aug[-1]
    assert nrmse_on_angle(before, m0, 250.0) < 0.03
    assert nrmse_on_angle(settled, aug, 250.0) < 0.03 < nrmse_on_angle(settled, m0, 250.0)
    assert nrmse_on_angle(back[-1], m0, 250.0) < 0.03
    # continuous: where one cycle ends the next begins, as on any boundary of the run
    for c0, c1 in itertools.pairwise(on_aug):
        peak = np.abs(c0["rocker_accel"]).max()
        assert abs(c1["rocker_accel"][0] - c0["rocker_accel"][-1]) < 0.1 * peak


def test_machine_config_set_again_brings_comparator_and_sim_back_to_nominal():
    """After an adoption (the comparator's twin, the sim following it), `ros2 param set
    /ked_params machine_config ''`, the value ked_params already holds, brings both back to the
    nominal machine: the comparator follows machine_config as the sim does."""
    aug = machine_with_effects(nominal(), BELT)
    with ros_context():
        params = ParamNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM)])
        sim = SimNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM),
                                           Parameter("follow_adopted_machine", value=True)])
        comp = comparator()
        probe = Probe()
        client = probe.create_client(SetParameters, "/ked_params/set_parameters")
        with spinning(params, sim, comp, probe):
            wait_for(lambda: sim._fetched and comp._config_fetched, 20, "ked_params reached")
            comp.adopt(aug, yaml.safe_dump(aug.to_dict(), sort_keys=False))
            wait_for(lambda: sim.machine_switches == 1, 10, "the sim following the adoption")
            assert sim.machine.extra.get("effects")
            assert set_param(client, "machine_config", "").successful
            wait_for(lambda: not comp.machine.extra.get("effects"), 10, "the comparator's reset")
            wait_for(lambda: sim.machine_switches == 2, 10, "the sim's reset")
    assert comp.twins.m is comp.machine and not sim.machine.extra.get("effects")


def test_an_adopted_machine_brings_its_J2_to_ked_params():
    """The sim following an adopted machine runs its J2 (here a fitted flywheel_change) and
    tells ked_params: flywheel_inertia, model.J2 and the sim's J2 never disagree."""
    J2 = 0.2
    aug = machine_with_effects(nominal(), Effect("flywheel_change", {"J2": J2}))
    with ros_context():
        params = ParamNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM)])
        sim = SimNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM),
                                           Parameter("follow_adopted_machine", value=True)])
        probe = Probe()
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = probe.create_publisher(String, "/comparator/adopted_machine", latched)
        with spinning(params, sim, probe):
            wait_for(lambda: sim._fetched, 20, "ked_params reached")
            assert params.get_parameter("flywheel_inertia").value != J2
            pub.publish(String(data=yaml.safe_dump(aug.to_dict(), sort_keys=False)))
            wait_for(lambda: sim.machine_switches == 1, 10, "the sim following the adoption")
            wait_for(lambda: params.get_parameter("flywheel_inertia").value == J2, 10,
                     "ked_params told the adopted J2")
            assert params.get_parameter("model.J2").value == J2
            assert float(sim.runner.sim.p[1]) == J2 == sim.get_parameter("flywheel_inertia").value


def test_a_machine_with_its_accelerometer_elsewhere_scales_the_reading(tmp_path):
    """machine_config naming the same machine with the accelerometer at twice the radius: the
    dynamics are the same, so the Imu's tangential acceleration (R_a * ddgamma5) doubles from
    the switch on (before, the sim kept its start-up R_a)."""
    from sensor_msgs.msg import Imu

    from ked_twin.nodes.messages import sensor_qos

    m0 = nominal()
    far = machine_from_dict({**m0.to_dict(), "accelerometer_radius": 2.0 * m0.R_a})
    path = machine_file(far, tmp_path / "far.yaml")
    with ros_context():
        params, sim, probe, client = params_and_sim()
        accel: list[tuple[float, float]] = []
        probe.create_subscription(Imu, "/twin/rocker/accel", lambda m: accel.append(
            (time.monotonic(), abs(m.linear_acceleration.x))), sensor_qos())
        with spinning(params, sim, probe):
            wait_for(lambda: sim._fetched and len(probe.cycles) >= 3, 20, "the sim's cycles")
            t_set = time.monotonic()
            assert set_param(client, "machine_config", str(path)).successful
            wait_for(lambda: sim.machine_switches == 1, 10, "the switch")
            before = max(a for t, a in accel if t < t_set)
            # the probe takes the 2 kHz samples one an executor turn from a queue 10000 deep:
            # under load what it takes can be seconds old, so the new reading is waited for,
            # judged over 1200 samples at a time (0.6 s, 2.5 cycles)
            wait_for(lambda: max(a for _, a in accel[-1200:]) > 1.5 * before, 20,
                     "a reading from the accelerometer at its new radius")
            n = len(accel)
            wait_for(lambda: len(accel) >= n + 1200, 10, "2.5 cycles more")
            after = max(a for _, a in accel[n:n + 1200])
    assert after == pytest.approx(2.0 * before, rel=0.05), (before, after)
    assert sim.R_a == pytest.approx(2.0 * m0.R_a)


def test_the_adoption_on_diagnostics_is_strict_json_where_an_uncertainty_is_nan():
    """An adoption whose uncertainty could not be computed (NaN) and a later analysis whose
    error is infinite: /diagnostics' adopted_effects and last_analysis parse with a reader that
    refuses NaN and Infinity (a browser's JSON.parse, jq), the finite values kept."""
    import json

    def strict(text: str):
        def refuse(c):
            raise ValueError(f"not JSON: {c}")
        return json.loads(text, parse_constant=refuse)

    eff = {"name": "belt_stiffness_loss", "parameters": {"k4": 2500.0},
           "uncertainty": {"k4": float("nan")}}
    adopted = {"adopted": True, "effects": [eff], "nrmse_before": 0.2, "nrmse_after": 0.01,
               "cycles": 6, "analysis_s": 1.0, "since_first_warn_s": None}
    later = {"adopted": False, "effects": [], "nrmse_before": 0.2,
             "nrmse_after": float("inf"), "cycles": 6, "analysis_s": 1.0, "residual": "x"}
    with ros_context():
        comp = comparator(auto_close_loop=True)
        try:
            sent = []
            comp._send = lambda _pub, msg: sent.append(msg)
            comp.adoptions, comp.last_auto = [adopted], later
            comp._diagnose_auto()
        finally:
            comp.destroy_node()
    keys = {kv.key: kv.value for kv in sent[-1].status[0].values}
    effs = strict(keys["adopted_effects"])
    assert effs[0]["parameters"] == {"k4": 2500.0} and effs[0]["uncertainty"] == {"k4": None}
    last = strict(keys["last_analysis"])
    assert last["nrmse_after"] is None and last["nrmse_before"] == 0.2 and "residual" not in last


def test_an_unexplained_residual_is_said_as_the_reason_nothing_was_adopted():
    """An automatic analysis that names nothing while the residual is far above the floor: the
    state and /diagnostics give the analysis's `unexplained` as the reason, not a bare 'no
    effect explains the residual' that reads like a healthy machine."""
    import json

    said = ("unexplained: what is left on the select cycles (0.4949 NRMSE) is 32x the floor "
            "(0.0155); nothing tried explains it")
    report = {"error_before": {"nrmse": 0.495}, "error_after": {"nrmse": 0.495},
              "effects": [], "unexplained": said}
    with ros_context():
        comp = comparator(auto_close_loop=True)
        try:
            sent = []
            comp._send = lambda _pub, msg: sent.append(msg)
            comp._analyse = lambda _cycles, _base, by: (None, report, "residual", "")
            comp._analysing.acquire()  # as _watch holds it when it starts the worker
            comp._auto_fit([(0.0, 0.24)] * 6, comp._twin_gen, None)
            state = comp.auto_state
        finally:
            comp.destroy_node()
    assert state == f"not adopted ({said})"
    keys = {kv.key: kv.value for kv in sent[-1].status[0].values}
    assert json.loads(keys["last_analysis"])["unexplained"] == said
