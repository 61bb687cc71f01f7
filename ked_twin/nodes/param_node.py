"""ked_params: owns the twin's runtime parameters (INTERFACE.md), settable while everything runs.

`ros2 param set /ked_params camshaft_speed_rpm 400` sends an integer: a pre-set callback turns
it into the double the parameter is. Ranges live in ParameterDescriptors, so the middleware
refuses what is out of range with a reason; NaN, inf and the open lower bound are checked here.
The machine's model parameters are published read-only as model.*, for dashboards: always
the machine in use (model.J2 follows flywheel_inertia), never set apart from it.

`machine_config` (a machine YAML, '' = the nominal machine) is runtime too: a file that does
not load is refused with the loader's reason; a good one becomes the machine in use (model.*,
and flywheel_inertia takes its J2), and the sim switches to it at its next cycle boundary,
continuing from its state. Setting '' goes back to the nominal machine.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..model.machine import ConfigError, Machine, load_machine, nominal
from ._cli import (
    Decl,
    declare_one,
    integers_as_doubles,
    parser_for,
    run_node,
    set_own,
    why_not_in,
)

NOMINAL_J2 = float(nominal().J2)  # config/machine.yaml's, the one source of it
J2_DEFAULT_TEXT = f"the machine's J2 ({NOMINAL_J2:g} nominal)"  # --help's default
RUNTIME = {
    # name: (default, lower bound (open), upper bound (closed), unit)
    "camshaft_speed_rpm": (160.0, 0.0, 600.0, "rpm"),
    "flywheel_inertia": (NOMINAL_J2, 0.0, 10.0, "kg m^2 (J2)"),
}
MODEL_FIELDS = ("J1", "J2", "J3", "J4", "J5", "k1", "k2", "k3_low", "k3_high", "k4", "k5", "q",
                "tau_b", "R_a", "g1", "g2", "g3", "g4", "Mfb1", "Mfb2", "Mfb4", "Mf1", "Mf2",
                "Mf3", "Mf4")


def runtime_descriptor(name: str) -> ParameterDescriptor:
    _default, lo, hi, unit = RUNTIME[name]
    return ParameterDescriptor(
        name=name, type=ParameterType.PARAMETER_DOUBLE,
        description=f"{unit}, in ({lo:g}, {hi:g}]",
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


def load_config(value: object) -> tuple[Machine | None, str | None]:
    """(machine, None) for a machine_config value ('' = nominal), or (None, why not)."""
    if not isinstance(value, str):
        return None, f"machine_config must be a path (string), got {type(value).__name__}"
    try:
        return load_machine(value or None), None
    except ConfigError as e:
        return None, f"machine_config: {e}"


def check_runtime(name: str, value: object) -> str | None:
    """Why value can't be taken for runtime parameter name, or None when it can."""
    if name not in RUNTIME:
        return None
    _, lo, hi, unit = RUNTIME[name]
    return why_not_in(name, value, lo, hi, unit, lo_open=True)


PARAMETERS = (  # what the node declares, in this order, and what --help lists
    Decl("machine_config", "", ParameterDescriptor(
        description="machine YAML ('' = the nominal machine); settable while it runs: the sim "
                    "switches at its next cycle boundary")),
    *(Decl(n, RUNTIME[n][0], runtime_descriptor(n), check_runtime,
           J2_DEFAULT_TEXT if n == "flywheel_inertia" else "")
      for n in RUNTIME),
    # model.*: the machine in use, never a value of its own (a params file or -p cannot set
    # them); model.J2 is flywheel_inertia, changed with it
    *(Decl(f"model.{f}", 0.0, ParameterDescriptor(
        read_only=True, description=("the machine's J2 in use: follows flywheel_inertia"
                                     if f == "J2" else "the machine's (machine_config)"),
        additional_constraints="shows the machine in use: never set, not even at start-up"),
        default_text="the machine's") for f in MODEL_FIELDS),
)
INTERFACES = (
    ("serves", "~/get_parameters, ~/set_parameters, ...", "rcl_interfaces",
     "the parameter services every node has: the runtime parameters live here"),
    ("publishes", "/parameter_events", "rcl_interfaces/ParameterEvent", "each set, as rclpy does"),
)



class ParamNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("ked_params", **node_kwargs)
        self.setting_own = False
        declare_one(self, PARAMETERS, "machine_config")
        m, why = load_config(self.get_parameter("machine_config").value)
        if m is None:
            self.get_logger().error(str(why))
            raise SystemExit(2)
        self.machine: Machine = m
        self._loaded: Machine | None = None  # the machine_config being set, loaded once
        self.add_pre_set_parameters_callback(integers_as_doubles(RUNTIME))
        self.add_on_set_parameters_callback(self._validate)
        for name in RUNTIME:
            declare_one(self, PARAMETERS, name, m.J2 if name == "flywheel_inertia" else None)
        # model.*: the machine in use, never a value of its own. A params file or -p cannot set
        # them (ignored, said once); model.J2 is flywheel_inertia, changed with it.
        given = sorted(n for n in self._parameter_overrides if n.startswith("model."))
        if given:
            self.get_logger().warning(
                f"ignored {', '.join(given)}: model.* shows the machine in use (machine_config); "
                f"J2 is set through flywheel_inertia")
        J2 = self.get_parameter("flywheel_inertia").value
        for p in PARAMETERS:
            if p.name.startswith("model."):
                f = p.name.removeprefix("model.")
                v = J2 if f == "J2" else float(getattr(m, f))
                self.declare_parameter(p.name, v, p.descriptor, ignore_override=True)
        self.add_post_set_parameters_callback(self._follow)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "machine_config" and self.has_parameter("model.J2"):
                self._loaded, why = load_config(p.value)
                if why:
                    return SetParametersResult(successful=False, reason=why)
                continue
            why = check_runtime(p.name, p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _follow(self, params: list[Parameter]) -> None:
        """model.J2 takes every flywheel_inertia that was set (never apart from it); a new
        machine_config sets model.* and flywheel_inertia from that machine."""
        for p in params:
            if p.name == "flywheel_inertia" and self.has_parameter("model.J2"):
                set_own(self, "model.J2", float(p.value))
            if p.name == "machine_config" and self._loaded is not None:
                self.machine, self._loaded = self._loaded, None
                for f in MODEL_FIELDS:
                    if f != "J2":
                        set_own(self, f"model.{f}", float(getattr(self.machine, f)))
                set_own(self, "flywheel_inertia", float(self.machine.J2))
                self.get_logger().info(f"machine_config -> {p.value or '(nominal)'}")


def main(args: list[str] | None = None) -> None:
    parser = parser_for("param_node", "ked_params: the twin's runtime parameters.", PARAMETERS,
                        INTERFACES)
    sys.exit(run_node(lambda _ns: ParamNode(), parser, args))


if __name__ == "__main__":
    main()
