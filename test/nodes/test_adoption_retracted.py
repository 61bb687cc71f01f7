"""Going back to machine_config retracts an adoption (review item 1): comparator/adopted_machine
is latched, so after `ros2 param set /ked_params machine_config ''` it must no longer hold the
adopted machine, or a sim started later with follow_adopted_machine would run it and push its
J2 into ked_params (and the comparator would follow that J2)."""

from __future__ import annotations

import pytest
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String

from ked_twin.model.effects import Effect, machine_with_effects
from ked_twin.model.machine import nominal
from ked_twin.nodes.param_node import ParamNode
from ked_twin.nodes.sim_node import SimNode

from .rosutil import ros_context, spinning, wait_for
from .test_auto_close_loop import BELT, RPM, Probe, comparator
from .test_param_sim import set_param

pytestmark = pytest.mark.ros
J2_FIT = 0.2  # the adopted machine's own J2 (a fitted flywheel_change): not nominal's


def adopted_machine():
    return machine_with_effects(nominal(), (BELT, Effect("flywheel_change", {"J2": J2_FIT})))


def follower() -> SimNode:
    return SimNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM),
                                        Parameter("follow_adopted_machine", value=True)])


def test_a_sim_started_after_the_reset_runs_nominal():
    """Adopt, reset by machine_config '', then start a following sim: it runs the nominal
    machine, and ked_params' flywheel_inertia (and so the comparator's twin) stays nominal."""
    J2_0 = nominal().J2
    aug = adopted_machine()
    with ros_context():
        params = ParamNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM)])
        comp = comparator()
        probe = Probe()
        client = probe.create_client(SetParameters, "/ked_params/set_parameters")
        with spinning(params, comp, probe):
            wait_for(lambda: comp._config_fetched, 20, "ked_params reached")
            comp.adopt(aug, yaml.safe_dump(aug.to_dict(), sort_keys=False))
            assert comp.machine.extra.get("effects")
            assert set_param(client, "machine_config", "").successful
            wait_for(lambda: not comp.machine.extra.get("effects"), 10, "the comparator's reset")
            sim = follower()
            with spinning(sim):
                wait_for(lambda: sim._fetched and sim.cycles_published >= 4, 20,
                         "the late sim's cycles")
                switches, source = sim.machine_switches, sim.machine_source
                sim_effects = sim.machine.extra.get("effects")
                sim_J2 = float(sim.runner.sim.p[1])
            owner_J2 = params.get_parameter("flywheel_inertia").value
            comp_J2 = comp.twin_J2
            last = probe.adopted[-1] if probe.adopted else None
    assert switches == 0 and source == "(nominal)" and not sim_effects, source
    assert sim_J2 == J2_0
    assert owner_J2 == J2_0 and comp_J2 == J2_0
    assert last == ""  # the latched topic says: no adopted machine


def test_a_retraction_brings_a_following_sim_back_to_machine_config():
    """A sim running an adopted machine, told '' on comparator/adopted_machine: machine_config's
    machine again from its next cycle boundary, and no J2 pushed to ked_params for it."""
    aug = adopted_machine()
    with ros_context():
        params = ParamNode(parameter_overrides=[Parameter("camshaft_speed_rpm", value=RPM)])
        sim = follower()
        probe = Probe()
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = probe.create_publisher(String, "/comparator/adopted_machine", latched)
        with spinning(params, sim, probe):
            wait_for(lambda: sim._fetched, 20, "ked_params reached")
            pub.publish(String(data=yaml.safe_dump(aug.to_dict(), sort_keys=False)))
            wait_for(lambda: sim.machine_switches == 1, 10, "the sim following the adoption")
            wait_for(lambda: params.get_parameter("flywheel_inertia").value == J2_FIT, 10,
                     "ked_params told the adopted J2")
            pub.publish(String(data=""))
            wait_for(lambda: sim.machine_switches == 2, 10, "the sim back on machine_config")
            assert not sim.machine.extra.get("effects")
            assert sim.machine_source.startswith("machine_config (nominal)")
            assert float(sim.runner.sim.p[1]) == nominal().J2
            assert params.get_parameter("flywheel_inertia").value == J2_FIT  # nothing pushed
