"""ked_sim: the twin in real time (wall clock, or /clock with use_sim_time).

Computes ahead of the clock in chunks (model.runner), then publishes each sample when its time
comes: /twin/rocker/accel (Imu, the virtual accelerometer), /twin/joint_states, one
/twin/camshaft/tacho per simulated cycle, /twin/cycle (the cycle on a cam-angle grid), and its
health on /diagnostics. Speed and flywheel inertia come from ked_params while it runs.

The machine can change while it runs, without a restart or a jump in the signals: a new
`machine_config` on ked_params (a YAML path, '' = nominal; set again to the value it holds, it
replaces an adopted machine), or, with `follow_adopted_machine`, each machine the comparator
adopts (comparator/adopted_machine, YAML, transient local; an empty string there retracts it:
a pending or running adoption is dropped and machine_config's machine runs). The twin switches
at its next cycle boundary (alpha2 = 2 pi k), continuing from its state. An adopted machine runs
with its own J2 and sets ked_params' flywheel_inertia to it, so flywheel_inertia and model.J2
say what runs.
"""

from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterEvent
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState, TimeReference
from std_msgs.msg import Float64MultiArray, String

from ..model import dynamics as d
from ..model import effects
from ..model.integrate import STEPS_PER_PERIOD, C, highest_frequency
from ..model.machine import ConfigError, Machine, machine_from_dict
from ..model.runner import Runner
from . import messages as msgs
from ._cli import (
    MACHINE_CONFIG,
    Decl,
    declare_one,
    declare_table,
    machine_parameter,
    owned_by,
    parser_for,
    run_node,
    set_own,
    startup,
)
from .branch_watch import BranchWatch, steadiest_start
from .param_node import J2_DEFAULT_TEXT, RUNTIME, check_runtime, load_config

SAMPLE_COLS = ("ddgamma5", "alpha2", "dalpha2", "gamma5", "dgamma5")
PUBLISH_PERIOD_S = 0.005  # s between wake-ups: 10 samples at a time at 2 kHz
MAX_CLOCK_JUMP_S = 5.0    # s: a clock further ahead of (or behind) the twin than this jumped
TWO_PI = 2.0 * np.pi


def mirror_descriptor(name: str) -> ParameterDescriptor:
    """A runtime parameter as this twin runs it: set on params_node, shown here."""
    _d, lo, hi, unit = RUNTIME[name]
    return ParameterDescriptor(
        description=f"{unit}, in ({lo:g}, {hi:g}]: what this twin runs (towards); owned by "
                    f"params_node",
        additional_constraints="set it on params_node (ked_params); refused here",
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])


PARAMETERS = (  # what the node declares, in this order, and what --help lists
    Decl("sample_rate_hz", 2000.0, startup("Hz, published samples", 1.0, 50000.0)),
    Decl("points_per_cycle", 720, startup("cam-angle grid of /twin/cycle", 16, 100000)),
    Decl("chunk_s", 0.05, startup("s of model computed at a time", 0.001, 1.0)),
    Decl("lead_s", 0.1, startup("s computed ahead of the clock", 0.0, 5.0)),
    Decl("publish_period_s", PUBLISH_PERIOD_S, startup(
        "s between wake-ups; the samples due by then go out together, stamps unchanged",
        1e-4, 0.1)),
    Decl("speed_ramp_rpm_per_s", 200.0, startup("rpm/s, the drive's ramp", 1.0, 1e5)),
    Decl("params_node", "ked_params", ParameterDescriptor(
        description="owner of the runtime parameters (relative: in this node's namespace)",
        read_only=True)),
    Decl("follow_adopted_machine", False, ParameterDescriptor(
        description="run each machine the comparator adopts (comparator/adopted_machine)",
        read_only=True)),
    MACHINE_CONFIG,
    *(Decl(n, RUNTIME[n][0], mirror_descriptor(n), check_runtime,
           J2_DEFAULT_TEXT if n == "flywheel_inertia" else "")
      for n in RUNTIME),
)
INTERFACES = (  # (kind, name, type, what) for --help
    ("publishes", "twin/rocker/accel", "sensor_msgs/Imu", "the virtual accelerometer"),
    ("publishes", "twin/joint_states", "sensor_msgs/JointState", "camshaft and rocker"),
    ("publishes", "twin/camshaft/tacho", "sensor_msgs/TimeReference", "one a cycle"),
    ("publishes", "twin/cycle", "std_msgs/Float64MultiArray", "the cycle on a cam-angle grid"),
    ("publishes", "/diagnostics", "diagnostic_msgs/DiagnosticArray", "ked_sim once a second"),
    ("publishes", "/tf_static", "tf2_msgs/TFMessage",
     "frames rocker_accel and camshaft (in frame machine), latched; only if tf2_msgs is installed"),
    ("subscribes", "comparator/adopted_machine", "std_msgs/String",
     "with follow_adopted_machine: YAML, transient local; '' = none, run machine_config"),
    ("subscribes", "/parameter_events", "rcl_interfaces/ParameterEvent",
     "params_node's sets, as hints"),
    ("calls", "<params_node>/get_parameters", "rcl_interfaces/GetParameters",
     "the values it runs"),
    ("calls", "<params_node>/set_parameters", "rcl_interfaces/SetParameters",
     "flywheel_inertia of an adopted machine"),
)


def to_cycle_boundary(runner: Runner, chunk: float) -> float:
    """How long to advance next so that a run of such advances ends a few steps past the
    camshaft's next tachometer instant (alpha2 = 2 pi k): a chunk while far, half the
    estimated rest when near (the speed swings +-15 % within a cycle), then the rest and 4
    steps. The instant always falls inside an advance, never on its first step (the runner
    cuts cycles within an advance's rows); one too close to call waits for the next cycle."""
    sim = runner.sim
    a2, da2 = float(sim.q[1]), max(float(sim.v[1]), 1e-3)
    steps = ((np.floor(a2 / TWO_PI) + 1.0) * TWO_PI - a2) / (da2 * sim.dt)
    if steps * sim.dt > 2.0 * chunk or steps < 3.0:
        return chunk
    if steps > 40.0:
        return 0.5 * steps * sim.dt
    return (steps + 4.0) * sim.dt


def publish_static_frames(node: Node, R_a: float,
                          pub: Publisher | None = None) -> Publisher | None:
    """Publish the frames rocker_accel and camshaft on /tf_static (latched, as
    static_transform_publisher does) when tf2_msgs is installed; it has no PyPI wheel, so
    without it the twin says so once and publishes none. The publisher (pub, when given, is
    published on again: the accelerometer moved), or None."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        node.get_logger().info("tf2_msgs is not installed: no /tf_static (frames rocker_accel, "
                               "camshaft)")
        return None
    if pub is None:
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
        pub = node.create_publisher(TFMessage, "/tf_static", qos)
    pub.publish(TFMessage(transforms=msgs.static_frames(R_a, node.get_clock().now().to_msg())))
    return pub


def switch_machine(runner: Runner, m: Machine) -> None:
    """Run machine m (its file's effects applied) from the runner's present state: positions,
    velocities, drive phase, speed and ramp carry on, so the signals continue; only the
    parameters, the hooks, the cam table and the step change. Call it at a cycle boundary."""
    sim, old = runner.sim, runner.sim.p
    m2, p, tab = effects.apply(m, runner.rpm, effects.from_machine(m))
    p = p.copy()
    for i in (d.OMEGA, d.A0, d.OMEGA_DOT):
        p[i] = old[i]
    p[d.VS] = d.creep_scale(m2, runner.target_omega * 60.0 / d.TWO_PI)  # where it is heading
    sim.p = p
    sim.tab = d.cam_coefficients(tab)
    sim.dt = 1.0 / (STEPS_PER_PERIOD * highest_frequency(m2))
    runner.m = m2


class SimNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("ked_sim", **node_kwargs)
        self.setting_own = False
        # integers taken for doubles, ranges checked; machine_config and the runtime mirrors
        # below (the flywheel's default is the machine's J2)
        declare_table(self, PARAMETERS, skip=("machine_config", *RUNTIME))
        g = self.get_parameter
        self.machine = machine_parameter(self)
        # fully qualified, as /parameter_events names it: /line2/m7/ked_params under __ns
        self.params_node = self.resolve_service_name(str(g("params_node").value))
        # the runtime parameters as this twin runs them: set on params_node, shown here (a
        # start-up value is where the twin starts until params_node answers)
        declare_one(self, PARAMETERS, "camshaft_speed_rpm")
        self.fs = float(g("sample_rate_hz").value)
        self.n_cycle = int(g("points_per_cycle").value)
        self.chunk = float(g("chunk_s").value)
        self.lead = float(g("lead_s").value)
        rpm0 = float(g("camshaft_speed_rpm").value)
        self.runner = Runner(self.machine, rpm0, float(g("speed_ramp_rpm_per_s").value))
        J2 = float(self.runner.sim.p[d.J2])  # the machine's, with any effect its file carries
        declare_one(self, PARAMETERS, "flywheel_inertia", J2)
        if g("flywheel_inertia").value != J2:
            self.runner.set_J2(float(g("flywheel_inertia").value))
        self.add_on_set_parameters_callback(owned_by(self, self.params_node, RUNTIME))
        # start on the machine's steady cycle (the response its file carries where that
        # repeats, else the steadiest: the comparator's twin's), not from rest: the 6 Hz mode
        # takes a minute to settle
        self.runner.sim.set_state(steadiest_start(
            self.machine, rpm0, float(self.runner.sim.p[d.J2])), 0.0)
        self.watch = BranchWatch(self.machine, self.n_cycle)
        self.R_a = self.machine.R_a

        self.pub_accel = self.create_publisher(Imu, "twin/rocker/accel", msgs.sensor_qos(100))
        self.pub_joints = self.create_publisher(JointState, "twin/joint_states", 100)
        self.pub_tacho = self.create_publisher(TimeReference, "twin/camshaft/tacho", 10)
        self.pub_cycle = self.create_publisher(Float64MultiArray, "twin/cycle", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_tf = publish_static_frames(self, self.R_a)
        self._imu_cdr, self._joints_cdr = msgs.imu_template(), msgs.joint_state_template()

        self.t0_clock: float | None = None   # clock time (s) of model time 0
        self._next_sample = 0                 # index k of the next sample, at k / fs
        self._samples: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self._events: deque[tuple[float, str, object]] = deque()  # (t, kind, payload)
        self._compute_wall = 0.0
        self._late: list[float] = []
        self._published = 0
        self.cycles_published = 0

        # (machine, where from, machine_config value): run from the next cycle boundary
        self._pending: tuple[Machine, str, str | None] | None = None
        self.machine_source = str(g("machine_config").value) or "(nominal)"
        # the machine_config value the machine run (or pending) came from; None: adopted
        self._towards_config: str | None = str(g("machine_config").value)
        self._running_config: str | None = self._towards_config  # of the machine running
        self.machine_switches = 0
        if g("follow_adopted_machine").value:
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, "comparator/adopted_machine", self._on_adopted,
                                     latched)
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_param_event, 50)
        self._get_client = self.create_client(GetParameters, f"{self.params_node}/get_parameters")
        self._set_client = self.create_client(SetParameters, f"{self.params_node}/set_parameters")
        self._fetched = False
        self._asking = False
        self._ask_again: set[str] = set()
        self._claims: dict[str, object] = {}  # name -> value an event said params_node set
        self._owner_values: dict[str, object] = {}  # what params_node held when last asked
        self.create_timer(float(g("publish_period_s").value), self._tick)
        self.create_timer(1.0, self._diagnose)
        self.create_timer(0.2, self._fetch_params)

    # --- runtime parameters, owned by ked_params -------------------------------------------
    def _fetch_params(self) -> None:
        if self._fetched or not self._get_client.service_is_ready():
            return
        self._fetched = True
        self._ask_owner([*RUNTIME, "machine_config"])

    def _ask_owner(self, names: list[str]) -> None:
        """Get names from params_node and run what it holds (one request at a time; names
        asked for meanwhile go in the next one)."""
        if self._asking:
            self._ask_again.update(names)
            return
        self._asking = True
        fut = self._get_client.call_async(GetParameters.Request(names=names))
        fut.add_done_callback(lambda f: self._owner_answered(names, f.result()))

    def _owner_answered(self, names: list[str], res) -> None:
        self._asking = False
        if res is not None and len(res.values) == len(names):
            held = {n: parameter_value_to_python(v) for n, v in zip(names, res.values,
                                                                     strict=True)}
            again: set[str] = set()
            for n, v in held.items():
                claim = self._claims.pop(n, None)
                if n == "machine_config" and claim == v and v != self._towards_config:
                    again.add(n)  # set again (to go back to it): an adopted machine runs
                if claim is not None and claim != v and n not in self._ask_again:
                    self.get_logger().warning(
                        f"ignored /parameter_events saying {self.params_node} set {n}={claim!r}: "
                        f"it holds {v!r} (a replayed recording?)", throttle_duration_sec=10.0)
            mc = held.get("machine_config")
            # the first answer: only a machine of the owner's that is not the start-up one
            if mc is not None and "machine_config" not in self._owner_values and \
                    (not mc or mc == self.get_parameter("machine_config").value):
                self._owner_values["machine_config"] = mc
            self._apply((n, v) for n, v in held.items()
                        if v != self._owner_values.get(n) or n in again)
            self._owner_values.update(held)
        if self._ask_again:
            again, self._ask_again = sorted(self._ask_again), set()
            self._ask_owner(again)

    def _on_param_event(self, ev: ParameterEvent) -> None:
        """An event naming params_node is a hint, not a value: anyone can publish one (a bag
        recorded with -a replayed); the values run are what params_node answers."""
        if ev.node != self.params_node:
            return
        claims = {p.name: parameter_value_to_python(p.value)
                  for p in list(ev.new_parameters) + list(ev.changed_parameters)
                  if p.name in RUNTIME or p.name == "machine_config"}
        if claims and self._get_client.service_is_ready():
            self._claims.update(claims)
            self._ask_owner(sorted(claims))
        elif claims:
            self.get_logger().warning(
                f"ignored /parameter_events for {self.params_node}: it does not answer",
                throttle_duration_sec=10.0)

    def _on_adopted(self, msg: String) -> None:
        import yaml

        if not msg.data.strip():
            self._adoption_retracted()
            return
        try:
            m = machine_from_dict(yaml.safe_load(msg.data))
        except (ConfigError, yaml.YAMLError) as e:
            self.get_logger().warning(f"ignored an adopted machine that does not load: {e}")
            return
        self._switch_to(m, "comparator/adopted_machine")

    def _adoption_retracted(self) -> None:
        """The comparator took machine_config again (an empty adopted_machine): drop a pending
        or running adoption and run params_node's machine_config (no J2 told: that machine's
        J2 came to params_node with machine_config)."""
        if self._towards_config is not None:
            return  # a machine_config's machine runs, or is next: no adoption to drop
        value = self._owner_values.get("machine_config", self.get_parameter("machine_config").value)
        if self._running_config is not None and self._running_config == value:
            self._pending, self._towards_config = None, value  # it still runs: keep it
            self.get_logger().info("adopted machine retracted: keeping machine_config "
                                   f"{value or '(nominal)'}")
            return
        m, why = load_config(value)
        if m is None:
            self._pending = None
            self.get_logger().warning(f"adopted machine retracted; machine_config={value!r} "
                                      f"does not load: {why}")
            return
        self._switch_to(m, f"machine_config {value or '(nominal)'} (adoption retracted)",
                        str(value))

    def _switch_to(self, m: Machine, source: str, config: str | None = None) -> None:
        """Run machine m from the next cycle boundary on (a later request replaces it);
        config: the machine_config value it came from, if any."""
        self._pending = (m, source, config)
        self._towards_config = config
        self.get_logger().info(f"machine {source}: switching at the next cycle boundary")

    def _apply(self, items) -> None:
        for name, value in items:
            if name == "machine_config":
                m, why = load_config(value)
                if m is None:  # ked_params refuses these; the sim keeps its machine
                    self.get_logger().warning(f"ignored machine_config={value!r}: {why}")
                else:
                    self._switch_to(m, f"machine_config {value or '(nominal)'}", value)
                continue
            if name not in RUNTIME:
                continue
            why = check_runtime(name, value)
            if why:  # ked_params refuses these; a stray publisher must not reach the model
                self.get_logger().warning(f"ignored {name}={value!r}: {why}")
                continue
            if name == "camshaft_speed_rpm":
                self.runner.set_speed(float(value))
            else:
                self.runner.set_J2(float(value))
            if self.get_parameter(name).value != float(value):
                self.watch.reset()
                set_own(self, name, float(value))
                self.get_logger().info(f"{name} -> {float(value):g}")

    # --- the real-time loop ----------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _compute_ahead(self, until: float) -> None:
        while self.runner.t < until:
            w0 = time.perf_counter()
            step = self.chunk if self._pending is None else to_cycle_boundary(self.runner,
                                                                              self.chunk)
            rows, cycles = self.runner.advance(step)
            t = rows[:, 0]
            k1 = int(np.floor(t[-1] * self.fs))
            ks = np.arange(self._next_sample, k1 + 1)
            ts = ks / self.fs
            vals = np.column_stack([np.interp(ts, t, rows[:, C[c]]) for c in SAMPLE_COLS])
            self._next_sample = k1 + 1
            self._samples.append((ts, vals))
            tachos = self.runner.tacho_instants(rows)
            for tc in tachos:
                self._events.append((tc, "tacho", None))
            settled = abs(self.runner.sim.p[d.OMEGA] - self.runner.target_omega) < 1e-9
            for cyc in cycles:
                per = cyc.per_angle(self.n_cycle)
                self.watch.feed(per["rocker_accel"], per["camshaft_speed_rpm"], settled)
                self._events.append((cyc.t1, "cycle", per))
            if self._pending is not None and len(tachos):  # just past a tachometer instant
                self._switch_now(*self._pending)
                self._pending = None
            self._compute_wall += time.perf_counter() - w0

    def _switch_now(self, m: Machine, source: str, config: str | None) -> None:
        switch_machine(self.runner, m)
        self.machine = m
        if m.R_a != self.R_a:  # the accelerometer sits elsewhere: its reading and its frame
            self.R_a = m.R_a
            if self.pub_tf is not None:
                publish_static_frames(self, self.R_a, self.pub_tf)
        self.watch = BranchWatch(m, self.n_cycle)
        self.machine_switches += 1
        self.machine_source = source
        self._running_config = config
        J2 = float(self.runner.sim.p[d.J2])
        if self.get_parameter("flywheel_inertia").value != J2:
            set_own(self, "flywheel_inertia", J2)
        if config is None:  # adopted: params_node's machine_config did not bring this J2
            self._tell_owner_J2(J2)
        if config is not None and config != self.get_parameter("machine_config").value:
            set_own(self, "machine_config", config)  # shows the file this twin runs
        names = [e["name"] for e in m.extra.get("effects") or []]
        self.get_logger().info(f"machine switched at t={self.runner.t:.3f} s ({source}): "
                               f"effects {', '.join(names) or 'none'}")

    def _tell_owner_J2(self, J2: float) -> None:
        """An adopted machine runs with its own J2 (fitted with it: a flywheel_change, or the
        comparator's machine's), as a machine_config brings its J2 to params_node; so tell
        params_node, whose flywheel_inertia and model.J2 then say what this twin runs."""
        if self._owner_values.get("flywheel_inertia") == J2:
            return
        if not self._set_client.service_is_ready():
            self.get_logger().warning(f"{self.params_node} does not answer: its flywheel_inertia "
                                      f"is not this twin's J2 {J2:g} (an adopted machine's)")
            return
        req = SetParameters.Request(parameters=[
            Parameter("flywheel_inertia", value=J2).to_parameter_msg()])
        fut = self._set_client.call_async(req)
        fut.add_done_callback(lambda f: self._owner_told(J2, f.result()))

    def _owner_told(self, J2: float, res) -> None:
        ok = res is not None and len(res.results) == 1 and res.results[0].successful
        if ok:
            self.get_logger().info(f"{self.params_node} flywheel_inertia -> {J2:g} (the adopted "
                                   f"machine's J2)")
        else:
            why = res.results[0].reason if res is not None and res.results else "no answer"
            self.get_logger().warning(f"{self.params_node} refused flywheel_inertia={J2:g} (the "
                                      f"adopted machine's J2): {why}")

    def _tick(self) -> None:
        now = self._now()
        if now <= 0.0:
            return  # use_sim_time and no /clock yet
        if self.t0_clock is None:
            self.t0_clock = now
        rel = now - self.t0_clock
        gap = rel + self.lead - self.runner.t
        if abs(gap) > MAX_CLOCK_JUMP_S + self.lead:
            # the clock jumped (a bag's /clock, a suspended process) or the twin fell that far
            # behind: follow the clock from the twin's state instead of computing the whole gap
            # in one callback, deaf to everything
            self.t0_clock += gap
            rel -= gap
            self.get_logger().warning(
                f"the clock is {gap:+.1f} s from the twin (it jumped, or the twin fell behind): "
                "the twin runs on from its state, the time in between is not simulated",
                throttle_duration_sec=10.0)
        self._compute_ahead(rel + self.lead)
        base = self.t0_clock
        imu, joints = self._imu_cdr.pack, self._joints_cdr.pack
        pub_a, pub_j, R_a = self.pub_accel.publish, self.pub_joints.publish, self.R_a
        while self._samples and self._samples[0][0][0] <= rel:
            # every sample due by now goes out at this wake-up, each with its own stamp
            ts, vals = self._samples[0]
            n = int(np.searchsorted(ts, rel, side="right"))
            for t, (a, a2, da2, g5, dg5) in zip(ts[:n].tolist(), vals[:n].tolist(),
                                                strict=True):
                stamp = base + t
                pub_a(imu(stamp, R_a * a))
                pub_j(joints(stamp, a2 % TWO_PI, g5, da2, dg5))
            self._late.extend((rel - ts[:n]).tolist())
            self._published += n
            if n == len(ts):
                self._samples.popleft()
            else:
                self._samples[0] = (ts[n:], vals[n:])
                break
        while self._events and self._events[0][0] <= rel:
            t, kind, payload = self._events.popleft()
            if kind == "tacho":
                self.pub_tacho.publish(msgs.time_reference(base + t))
            else:
                self.pub_cycle.publish(msgs.labelled_array(payload))
                self.cycles_published += 1

    def _diagnose(self) -> None:
        if self.t0_clock is None:
            return
        rel = self._now() - self.t0_clock
        late = np.array(self._late) if self._late else np.zeros(1)
        self._late.clear()
        rtf = self.runner.t / max(self._compute_wall, 1e-9)
        lag = float(late.max())
        J2 = float(self.runner.sim.p[d.J2])
        target = self.runner.target_omega * 30.0 / np.pi
        st = self.watch.status(target, J2, ramping=abs(self.runner.rpm - target) > 1e-6)
        behind = not (rtf > 2.0 and lag < 0.05)
        level = DiagnosticStatus.WARN if behind or st.level == "WARN" else DiagnosticStatus.OK
        text = f"falling behind; {st.message}" if behind else st.message
        self.pub_diag.publish(msgs.diagnostic(msgs.status_name(self), level, text, {
            "compute_real_time_factor": rtf, "publish_lag_max_ms": 1e3 * lag,
            "publish_lag_mean_ms": 1e3 * float(late.mean()), "model_time_s": rel,
            "camshaft_speed_rpm": self.runner.rpm, "target_speed_rpm": target,
            "flywheel_inertia": J2, "samples_published": self._published,
            "machine": self.machine_source, "machine_switches": self.machine_switches,
            **st.values},
            self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> None:
    parser = parser_for("sim_node", "ked_sim: the twin in real time; see INTERFACE.md.",
                        PARAMETERS, INTERFACES)
    sys.exit(run_node(lambda _ns: SimNode(), parser, args))


if __name__ == "__main__":
    main()
