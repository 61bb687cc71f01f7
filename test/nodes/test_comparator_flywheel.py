"""The comparator's twin follows flywheel_inertia on ked_params (issue 12), as the sim's J2 does:
a set through the SetParameters service (what `ros2 param set` calls) gives the twin that J2,
an adopted machine keeps its effects with it, an event alone changes nothing, and machine_config
brings its machine's own J2."""

from __future__ import annotations

import time

import pytest
import yaml
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node

from ked_twin.model import dynamics as d
from ked_twin.model import effects
from ked_twin.model.effects import Effect, machine_with_effects
from ked_twin.model.machine import nominal
from ked_twin.nodes.param_node import ParamNode

from .rosutil import ros_context, spinning, wait_for
from .test_auto_close_loop import BELT, RPM, comparator
from .test_param_sim import set_param, value

pytestmark = pytest.mark.ros


def twin_J2(comp) -> float:
    """The J2 the comparator's twin integrates with (its TwinCache's machine, effects applied)."""
    m = comp.twins.m
    return float(effects.apply(m, RPM, effects.from_machine(m))[1][d.J2])


def test_comparator_twin_follows_flywheel_inertia_on_ked_params():
    J2_0 = nominal().J2
    with ros_context():
        params, comp, probe = ParamNode(), comparator(), Node("j2_probe")
        client = probe.create_client(SetParameters, "/ked_params/set_parameters")
        rogue = probe.create_publisher(ParameterEvent, "/parameter_events", 10)
        with spinning(params, comp, probe):
            wait_for(lambda: comp._config_fetched, 20, "ked_params reached")
            assert twin_J2(comp) == J2_0
            assert set_param(client, "flywheel_inertia", 0.2).successful
            wait_for(lambda: twin_J2(comp) == 0.2, 10, "the comparator's twin on J2 = 0.2")
            assert comp.twins.m is comp.machine and not comp.machine.extra.get("effects")
            wait_for(lambda: comp.get_parameter("flywheel_inertia").value == 0.2, 5, "shown")

            # an adopted machine (its own J2 0.15): a set, even to the value ked_params holds,
            # gives it that J2 and keeps its effects
            aug = machine_with_effects(nominal(), (BELT, Effect("flywheel_change", {"J2": 0.15})))
            comp.adopt(aug, yaml.safe_dump(aug.to_dict(), sort_keys=False))
            assert twin_J2(comp) == 0.15
            assert set_param(client, "flywheel_inertia", 0.2).successful
            wait_for(lambda: twin_J2(comp) == 0.2, 10, "the adopted twin on J2 = 0.2")
            assert comp.machine.k4 == 2500.0
            assert [e.name for e in effects.from_machine(comp.machine)] == [
                "belt_stiffness_loss", "flywheel_change"]

            # an event is a hint: the value is what ked_params answers
            rogue.publish(ParameterEvent(node="/ked_params", changed_parameters=[
                ParamMsg(name="flywheel_inertia", value=value(5.0))]))
            time.sleep(1.0)
            assert twin_J2(comp) == 0.2

            # machine_config brings its machine's J2 (ked_params sets flywheel_inertia to it)
            assert set_param(client, "machine_config", "").successful
            wait_for(lambda: not comp.machine.extra.get("effects"), 10, "back to nominal")
            assert twin_J2(comp) == J2_0 == params.get_parameter("flywheel_inertia").value
            wait_for(lambda: comp.get_parameter("flywheel_inertia").value == J2_0, 5, "shown")
