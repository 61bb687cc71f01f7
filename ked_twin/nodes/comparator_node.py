"""ked_comparator: each measured cycle against the twin at the measured speed and phase.

Subscribes (SENSOR_DATA QoS, remappable, reliability by the standard `qos_overrides.` parameters)
to /rocker/accel (Imu) and /camshaft/tacho (TimeReference), reads them straight from their CDR
bytes, cuts cycles at the pulses and publishes per cycle /comparator/cycle_error (labelled
Float64MultiArray: t_start, rpm, nrmse, rms_error, peak_error of rocker acceleration),
/comparator/residual (the cycle's measured, twin and residual signals) and a /diagnostics
status by NRMSE thresholds.

Bad input never stops it: malformed messages, non-finite, absurd or out-of-order samples are
refused and counted; a cycle with a tachometer glitch or a gap of dropped samples is skipped,
not compared at a wrong speed; a cycle that is no cam motion at all (a dead sensor) is an ERROR,
not an error figure. Once a second a `ked_comparator/input` status says whether both sensors
arrive (STALE, ERROR when one goes silent) and what was refused lately (WARN).

On demand (std_srvs/Trigger ~/close_loop) it runs close_loop's analysis over the last
`window_cycles` cycles, in a worker, and publishes the report (/comparator/close_loop, JSON in a
std_msgs/String), the augmented machine (/comparator/augmented_machine, YAML, transient local;
also written to `augmented_config_path` when that parameter names a file) and a diagnostic, so a
running twin can adopt it (sim_node -p machine_config:=...).

By itself, with `auto_close_loop` on (runtime, off by default): when the per-cycle NRMSE stays
above `warn_nrmse` for `auto_window_cycles` compared cycles (a cycle below
(1 - `auto_hysteresis`) * warn_nrmse starts the count again, one in between holds it), the same
analysis runs on those cycles in a worker; when it finds effects and its error_after is at most
(1 - `auto_min_improvement`) * error_before, the augmented machine becomes this comparator's
twin and is published (comparator/adopted_machine, YAML, transient local: sim_node
-p follow_adopted_machine:=true runs it; an empty string there retracts it: no adopted
machine, run machine_config). Each adoption (before, after, effects, parameters,
uncertainty) goes to /diagnostics (`ked_comparator/auto_close_loop`, also once a second) and
the log. It never flaps: after an analysis the count starts again on cycles compared with the
twin then in use, and two analyses are at least `auto_min_interval_s` apart; so a machine that
drifts is re-fitted when its error creeps above warn again for a window.

The twin follows `machine_config` and `flywheel_inertia` on ked_params (`params_node`) as the
sim does: learnt from /parameter_events naming them, run as ked_params answers (GetParameters).
A machine_config set there, even to the value it already holds (`ros2 param set /ked_params
machine_config ''`: back to nominal), replaces an adopted twin, so comparator and sim go back
together; a flywheel_inertia set gives the twin in use (an adopted one with its effects) that J2,
as the sim's J2 changes. The twin's J2 is shown read-only as this node's `flywheel_inertia`.
camshaft_speed_rpm is not followed: each cycle is compared at the speed its tachometer pulses
measure. A twin changes between two cycles, never within one.
"""

from __future__ import annotations

import datetime
import queue
import sys
import threading
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterEvent,
    SetParametersResult,
)
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import Imu, TimeReference
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..analysis import health, screen
from ..analysis.compare import TwinCache, compare_cycle
from ..analysis.recording import ABSURD_ACCEL, RecordingError, make_recording
from ..analysis.stream import EXPECTED, CycleStream
from ..model import effects
from ..model.machine import ConfigError, Machine, machine_from_dict
from . import messages as msgs
from ._cli import (
    MACHINE_CONFIG,
    Decl,
    declare_one,
    declare_table,
    integers_as_doubles,
    machine_parameter,
    parser_for,
    run_node,
    set_own,
    startup,
    why_not_in,
)
from .param_node import J2_DEFAULT_TEXT, RUNTIME, check_runtime, load_config

DRAIN_MAX = 2000  # messages taken per wake-up at most, so timers still get their turn
THRESHOLDS = ("warn_nrmse", "error_nrmse")  # runtime doubles, in [0, 100]
AUTO_DOUBLES = {  # name: (default, lo, hi, what)
    "auto_hysteresis": (0.25, 0.0, 0.9, "a cycle below (1 - this) * warn_nrmse starts the "
                        "count of cycles above warn again; one in between holds it"),
    "auto_min_interval_s": (60.0, 0.0, 86400.0, "s, at least this long between two automatic "
                            "analyses"),
    "auto_min_improvement": (0.5, 0.05, 1.0, "adopt only when error_after <= (1 - this) * "
                             "error_before"),
}
AUTO_MAX_CYCLES = 200  # auto_window_cycles at most (a cycle at 5 kHz, 160 rpm: 30 kB)
LEVEL = {health.OK: DiagnosticStatus.OK, health.WARN: DiagnosticStatus.WARN,
         health.ERROR: DiagnosticStatus.ERROR, health.STALE: DiagnosticStatus.STALE}
BAD_MESSAGES = "malformed messages"
TWO_SOURCES = "sources on one topic"
JUMPS_BACK_MAX = 50  # time jumps back in the health's recent_s: more is two interleaved feeds
LOG_EVERY_S = 10.0  # an input problem that lasts is logged again this often
OWNED = ("machine_config", "flywheel_inertia")  # followed on params_node, asked in this order
RETRACTED = ""  # on comparator/adopted_machine: no adopted machine, run machine_config




def _range(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]


PARAMETERS = (  # what the node declares, in this order, and what --help lists
    Decl("points_per_cycle", 720, startup("comparison grid per cycle", 16, 100000)),
    *(Decl(name, default, ParameterDescriptor(
        description=f"NRMSE above which a cycle is {what}, in [0, 100]",
        floating_point_range=_range(0.0, 100.0)))
      for name, default, what in (("warn_nrmse", 0.2, "WARN"), ("error_nrmse", 0.5, "ERROR"))),
    Decl("window_cycles", 10, startup("cycles ~/close_loop analyses", 2, 1000)),
    Decl("augmented_config_path", "", ParameterDescriptor(
        description="file for the augmented machine ('' = publish only), in an existing "
                    "directory")),
    Decl("auto_close_loop", False, ParameterDescriptor(
        description="run the analysis by itself when the error stays above warn_nrmse, and "
                    "adopt the augmented machine it finds")),
    Decl("auto_window_cycles", 8, ParameterDescriptor(
        description="compared cycles above warn_nrmse that start an automatic analysis (of "
                    "those cycles)",
        integer_range=[IntegerRange(from_value=3, to_value=AUTO_MAX_CYCLES, step=1)])),
    *(Decl(name, default, ParameterDescriptor(description=f"{what}, in [{lo:g}, {hi:g}]",
                                              floating_point_range=_range(lo, hi)))
      for name, (default, lo, hi, what) in AUTO_DOUBLES.items()),
    Decl("params_node", "ked_params", ParameterDescriptor(
        description="owner of machine_config and flywheel_inertia, followed as the sim follows "
                    "them (relative: in this node's namespace)", read_only=True)),
    MACHINE_CONFIG,
    Decl("flywheel_inertia", RUNTIME["flywheel_inertia"][0], ParameterDescriptor(
        description="kg m^2, the J2 of the twin in use: follows params_node's flywheel_inertia "
                    "(a start-up value is the twin's until params_node answers)",
        read_only=True, floating_point_range=_range(0.0, 10.0)), check_runtime,
        J2_DEFAULT_TEXT),
)
INTERFACES = (  # (kind, name, type, what) for --help
    ("subscribes", "rocker/accel", "sensor_msgs/Imu", "the machine's accelerometer, SENSOR_DATA "
     "(-p qos_overrides./rocker/accel.subscription.reliability:=reliable: every sample of a "
     "reliable source; the name holds the topic as resolved, /ns/rocker/accel in /ns)"),
    ("subscribes", "camshaft/tacho", "sensor_msgs/TimeReference", "its tachometer, SENSOR_DATA "
     "(qos_overrides. likewise)"),
    ("subscribes", "/parameter_events", "rcl_interfaces/ParameterEvent",
     "params_node's machine_config and flywheel_inertia, as hints"),
    ("publishes", "comparator/cycle_error", "std_msgs/Float64MultiArray",
     "t_start, rpm, nrmse, rms_error, peak_error per cycle"),
    ("publishes", "comparator/residual", "std_msgs/Float64MultiArray",
     "measured, twin, residual per cycle"),
    ("publishes", "comparator/close_loop", "std_msgs/String", "the JSON report, transient local"),
    ("publishes", "comparator/augmented_machine", "std_msgs/String",
     "YAML, transient local"),
    ("publishes", "comparator/adopted_machine", "std_msgs/String",
     "each machine auto_close_loop adopts: YAML, transient local; '' once machine_config "
     "is taken again (no adopted machine: run machine_config)"),
    ("publishes", "/diagnostics", "diagnostic_msgs/DiagnosticArray",
     "ked_comparator, /input, /close_loop, /auto_close_loop"),
    ("serves", "~/close_loop", "std_srvs/Trigger", "close_loop's analysis of window_cycles"),
    ("calls", "<params_node>/get_parameters", "rcl_interfaces/GetParameters",
     "machine_config, flywheel_inertia"),
)


def twin_J2(m: Machine) -> float:
    """The J2 machine m's twin runs: a flywheel_change it carries, else its own."""
    return next((float(e.parameters["J2"]) for e in effects.from_machine(m)
                 if e.name == "flywheel_change"), float(m.J2))


def with_J2(m: Machine, J2: float) -> Machine:
    """Machine m with flywheel inertia J2 and its effects kept (a flywheel_change it carries
    says J2 too): what the sim runs after a flywheel_inertia set, whatever machine it runs."""
    effs = [effects.Effect(e.name, {**e.parameters, "J2": J2}) if e.name == "flywheel_change"
            else e for e in effects.from_machine(m)]
    extra = {k: v for k, v in m.extra.items() if k not in ("effect", "effects")}
    if effs:
        extra["effects"] = [e.to_dict() for e in effs]
    return m.with_(J2=float(J2), extra=extra)


class ComparatorNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("ked_comparator", **node_kwargs)
        self.add_pre_set_parameters_callback(integers_as_doubles((*THRESHOLDS, *AUTO_DOUBLES)))
        self.add_on_set_parameters_callback(self._check_params)
        # integers taken for doubles, ranges checked
        declare_table(self, PARAMETERS, skip=("machine_config", "flywheel_inertia"))
        g = self.get_parameter
        self.machine = machine_parameter(self)
        declare_one(self, PARAMETERS, "flywheel_inertia", twin_J2(self.machine))
        if g("flywheel_inertia").value != twin_J2(self.machine):  # a start-up value
            self.machine = with_J2(self.machine, float(g("flywheel_inertia").value))
        self.n = int(g("points_per_cycle").value)
        self.twins = TwinCache(self.machine)
        self.stream = CycleStream(absurd=ABSURD_ACCEL / self.machine.R_a)
        self.screen = screen.CycleScreen()
        self.health = health.InputHealth(tacho_stale_s=self.stream.max_cycle_s)
        self.skipped: Counter[str] = Counter()  # cycles left out, by reason
        self.received_accel = 0
        self.received_tacho = 0
        self.bad_messages = 0
        self.input_status: health.Health | None = None
        self._logged: tuple[str, float] = ("", 0.0)  # (level, monotonic s) of the last input log
        self._resyncs_seen = 0
        self._fs: float | None = None
        self.results: deque = deque(maxlen=100)  # the latest comparisons (17 kB each), bounded
        self.cycles_compared = 0
        qos = msgs.sensor_qos()
        # best effort by default; `-p qos_overrides./rocker/accel.subscription.reliability:=
        # reliable` (the standard ROS override, named by the resolved topic: namespace and
        # remaps included) takes every sample from a reliable source
        over = QoSOverridingOptions.with_default_policies()
        self._accel_sub = self.create_subscription(Imu, "rocker/accel", self._on_accel, qos,
                                                   raw=True, qos_overriding_options=over)
        self._tacho_sub = self.create_subscription(TimeReference, "camshaft/tacho",
                                                   self._on_tacho, qos, raw=True,
                                                   qos_overriding_options=over)
        self._jumps: deque[tuple[float, int]] = deque()  # (monotonic s, stream.resyncs)
        self.pub_err = self.create_publisher(Float64MultiArray, "comparator/cycle_error", 10)
        self.pub_res = self.create_publisher(Float64MultiArray, "comparator/residual", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_report = self.create_publisher(String, "comparator/close_loop", latched)
        self.pub_machine = self.create_publisher(String, "comparator/augmented_machine", latched)
        self.pub_adopted = self.create_publisher(String, "comparator/adopted_machine", latched)
        self.window_cycles = int(g("window_cycles").value)
        self.window: deque = deque(maxlen=self.window_cycles)
        # automatic close_loop: cycles compared with the twin in use, their count above warn
        self._recent: deque = deque(maxlen=AUTO_MAX_CYCLES)
        self._twin_gen = 0           # +1 at each adoption: older comparisons are not counted
        self._streak = 0
        self._streak_t0: float | None = None  # monotonic s of the streak's first cycle
        self._last_auto: float | None = None  # monotonic s the last automatic analysis began
        self.auto_state = "off"
        self.auto_runs = 0
        self.adoptions: list[dict] = []
        self.last_auto: dict | None = None  # the last automatic analysis's outcome
        self._analysing = threading.Lock()
        self._adoption_due: queue.Queue = queue.Queue()  # from the worker, adopted in _cut
        self._twin_lock = threading.Lock()  # _use_twin (executor) against _watch (compare worker)
        self.last_report: dict | None = None
        self.requests = 0  # close_loop analyses asked for: each report's request_id
        self._ids = threading.Lock()
        self.create_service(Trigger, "~/close_loop", self._on_close_loop)
        # machine_config and flywheel_inertia on params_node, as the sim takes them: an event
        # is a hint, the value is what params_node answers; _config_in_use is None while an
        # adopted twin runs
        self.setting_own = False
        self.params_node = self.resolve_service_name(str(g("params_node").value))
        self._config_in_use: str | None = str(g("machine_config").value)
        self._owner_config: str | None = None  # what params_node held when last asked
        self._owner_J2: float | None = None    # its flywheel_inertia then
        self.twin_J2 = twin_J2(self.machine)   # the J2 of the twin in use (self.twins)
        self._get_client = self.create_client(GetParameters, f"{self.params_node}/get_parameters")
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_param_event, 50)
        self._config_fetched = False
        self._fetch_timer = self.create_timer(0.2, self._fetch_config)
        # cutting is cheap and stays on the executor; the twin (shooting: ~0.1-0.5 s at a new
        # speed) runs in a worker so the subscriptions keep draining the DDS queues meanwhile
        self._work: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._life, self._closed = threading.Lock(), False  # see _send
        self._worker = threading.Thread(target=self._compare_loop, daemon=True)
        self._worker.start()
        self.create_timer(0.05, self._cut)
        self.create_timer(1.0, self._diagnose_input)

    def _check_params(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "augmented_config_path" and p.value:
                path = Path(str(p.value))
                if path.is_dir() or not path.parent.is_dir():
                    return SetParametersResult(successful=False, reason=(
                        f"augmented_config_path: {path} is no file in an existing directory"))
        for p in params:
            if p.name in AUTO_DOUBLES:
                _d, lo, hi, _w = AUTO_DOUBLES[p.name]
                why = why_not_in(p.name, p.value, lo, hi, "")
                if why:
                    return SetParametersResult(successful=False, reason=why)
        new = {p.name: p.value for p in params if p.name in THRESHOLDS}
        for name, value in new.items():
            why = why_not_in(name, value, 0.0, 100.0, "(NRMSE)")
            if why:
                return SetParametersResult(successful=False, reason=why)
        if new:
            def value(n):  # the one being set, else the current one (None while declaring)
                return new.get(n, self.get_parameter(n).value if self.has_parameter(n) else None)
            warn, err = value("warn_nrmse"), value("error_nrmse")
            if warn is not None and err is not None and warn > err:
                return SetParametersResult(successful=False, reason=(
                    f"warn_nrmse ({warn}) must not exceed error_nrmse ({err})"))
        return SetParametersResult(successful=True)

    def _on_accel(self, raw: bytes) -> None:
        self.health.accel(time.monotonic())  # once a wake-up: the drain below is one arrival
        self._accel(raw)
        # At 20 kHz the executor's cost per wake-up is the bottleneck: drain what is queued with
        # the same take the executor itself makes (rclpy.executors._take_subscription).
        sub = self._accel_sub
        for _ in range(DRAIN_MAX):
            with sub.handle:
                info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                break
            self._accel(info[0])

    def _accel(self, raw: bytes) -> None:
        self.received_accel += 1
        try:
            t, a = msgs.ImuCdr.parse(raw)
        except Exception:  # a malformed message is counted, never raised into the executor
            self.bad_messages += 1
            return
        self.stream.add_sample(t, a / self.machine.R_a)

    def _on_tacho(self, raw: bytes) -> None:
        self.received_tacho += 1
        self.health.tacho(time.monotonic())
        try:
            t = msgs.TimeReferenceCdr.parse(raw)
        except Exception:
            self.bad_messages += 1
            return
        self.stream.add_pulse(t)

    def _cut(self) -> None:
        self._adopt_due()
        self._show_J2()
        cycles = self.stream.ready()
        if self.stream.resyncs != self._resyncs_seen:  # started over: the last speed is no guide
            self._resyncs_seen = self.stream.resyncs
            self.screen.reset()
            self._fs = None
        for cycle in cycles:
            steps = self.screen.speed_steps
            compare, skipped = self.screen.feed(cycle)
            for _c, why in skipped:
                self.skipped[why] += 1
            if compare and self.screen.speed_steps != steps:
                t0, t1 = compare[-1][:2]
                self.get_logger().info(f"the speed changed to {60.0 / (t1 - t0):.1f} rpm: "
                                       f"comparing again")
            for c in compare:
                self._note_rate(c[2])
                self._work.put(c)
                self.window.append(c)

    def _note_rate(self, t: np.ndarray) -> None:
        fs = 1.0 / float(np.median(np.diff(t)))
        if self._fs is not None and abs(fs / self._fs - 1.0) > 0.2:
            self.get_logger().info(f"the sample rate changed ({self._fs:.0f} -> {fs:.0f} Hz): "
                                   f"samples are used at their own stamps")
        self._fs = fs

    def faults(self) -> Counter[str]:
        """Everything refused or skipped so far, by kind."""
        out = self.stream.faults + self.skipped
        out[BAD_MESSAGES] = self.bad_messages
        return out

    def _diagnose_input(self) -> None:
        now = time.monotonic()
        faults = self.faults()
        h = self.input_status = self.health.status(
            now, {k: v for k, v in faults.items() if k not in EXPECTED})
        two = self.two_sources(now)
        if two and h.level != health.STALE:
            h = self.input_status = health.Health(health.ERROR, two, h.recent)
        values: dict[str, object] = {
            "accel_received": self.received_accel, "tacho_received": self.received_tacho,
            "cycles_compared": self.cycles_compared,
            "sample_rate_hz": self._fs if self._fs is not None else "unknown"}
        values.update(sorted(faults.items()))
        values.update({f"last {self.health.recent_s:.0f} s: {k}": v
                       for k, v in sorted(h.recent.items())})
        self._send(self.pub_diag, msgs.diagnostic(
            msgs.status_name(self, "input"), LEVEL[h.level], h.message, values,
            self.get_clock().now().to_msg()))
        last_level, last_t = self._logged
        if h.level != last_level or (h.level != health.OK and now - last_t >= LOG_EVERY_S):
            log = self.get_logger()
            if h.level == health.ERROR:  # rclpy: one severity per call site
                log.error(f"input: {h.message}")
            elif h.level == health.WARN:
                log.warning(f"input: {h.message}")
            else:
                log.info(f"input: {h.message}")
            self._logged = (h.level, now)
        self._diagnose_auto()

    def two_sources(self, now: float) -> str | None:
        """Why the input is two feeds on one topic (two players looping onto it, a replay on
        a live machine's topic), or None: more than one publisher on the accelerometer's or
        the tachometer's topic, or time jumping back again and again."""
        for sub in (self._accel_sub, self._tacho_sub):
            pubs = self.get_publishers_info_by_topic(sub.topic_name)
            if len(pubs) > 1:
                names = ", ".join(sorted(  # a node's name follows its endpoints in discovery
                    "a node not yet named" if p.node_name.startswith("_NODE_NAME_UNKNOWN")
                    else f"{p.node_namespace.rstrip('/')}/{p.node_name}" for p in pubs))
                return (f"{len(pubs)} {TWO_SOURCES} {sub.topic_name} ({names}): their samples "
                        f"interleave; stop all but one, or remap one elsewhere")
        self._jumps.append((now, self.stream.resyncs))
        while len(self._jumps) > 1 and self._jumps[1][0] <= now - self.health.recent_s:
            self._jumps.popleft()
        n = self._jumps[-1][1] - self._jumps[0][1]
        if n > JUMPS_BACK_MAX:
            return (f"time jumped back {n} times in {self.health.recent_s:.0f} s: two feeds "
                    f"interleaved on one topic? (one publisher seen)")
        return None

    # --- close_loop over live cycles, on demand -------------------------------------------
    def _on_close_loop(self, _req, resp):
        cycles = list(self.window)
        if len(cycles) < 2:
            resp.success, resp.message = False, (f"need at least 2 whole cycles, have "
                                                 f"{len(cycles)}")
            return resp
        if not self._analysing.acquire(blocking=False):
            resp.success, resp.message = False, "an analysis is already running"
            return resp
        rid = self._next_request()
        threading.Thread(target=self._close_loop, args=(cycles, rid), daemon=True).start()
        resp.success = True
        resp.message = (f"analysing the last {len(cycles)} cycles (request {rid}); the report "
                        f"follows on comparator/close_loop")
        return resp

    def _next_request(self) -> int:
        with self._ids:
            self.requests += 1
            return self.requests

    def _analyse(self, cycles, m: Machine, rid: int | None = None,
                 by: str = "~/close_loop", publish: bool = True) -> tuple[object, dict, str, str]:
        """(analysis, report, residual line, augmented machine YAML) of these live cycles of
        machine m, by close_loop's analysis; the report is published on comparator/close_loop
        with its request id (rid: from _next_request, a new one if None), who asked, and when
        it was made (UTC ISO time and ROS time), so an old latched report is told from a new
        one."""
        from ..analysis.report import analyse_recordings, augmented_yaml

        t = np.concatenate([c[2] for c in cycles])
        a = np.concatenate([c[3] for c in cycles]) * m.R_a
        t, idx = np.unique(t, return_index=True)
        # every pulse once: consecutive cycles share one, a cycle left out leaves a hole
        tacho = np.unique([c[0] for c in cycles] + [c[1] for c in cycles])
        rec = make_recording(t, a[idx], tacho, "live window")
        ident, report, line = analyse_recordings([(rec, "live window")], m,
                                                 progress=lambda _s: None)
        now = self.get_clock().now()
        sec, nsec = now.seconds_nanoseconds()
        report = {"request_id": self._next_request() if rid is None else rid,
                  "requested_by": by,
                  "stamp": {"iso": datetime.datetime.now(datetime.UTC).isoformat(
                      timespec="milliseconds"), "ros": {"sec": sec, "nanosec": nsec}},
                  "window": {"cycles": len(cycles), "t_start": float(cycles[0][0]),
                             "t_end": float(cycles[-1][1])},
                  **report}
        if publish:
            self._send_report(report)
        return ident, report, line, augmented_yaml(m, ident)

    def _send_report(self, report: dict) -> None:
        """The report on comparator/close_loop, as strict JSON (close_loop's file's)."""
        from ..analysis.report import to_json

        self._send(self.pub_report, String(data=to_json(report)))

    def _close_loop(self, cycles, rid: int | None = None) -> None:
        from ..analysis.pipeline import InputError

        report = None
        try:
            _ident, report, line, text = self._analyse(cycles, self.machine, rid, publish=False)
            self.last_report = report
            self._send(self.pub_machine, String(data=text))
            path = self.get_parameter("augmented_config_path").value
            if path:
                with open(path, "w") as f:
                    f.write(text)
            eff = report["effect"]
            self._send(self.pub_diag, msgs.diagnostic(
                msgs.status_name(self, "close_loop"), DiagnosticStatus.OK if eff is None
                else DiagnosticStatus.WARN,
                f"effect: {eff['name'] if eff else 'none'}", {
                    "nrmse_before": report["error_before"]["nrmse"],
                    "nrmse_after": report["error_after"]["nrmse"], "residual": line,
                    "augmented_config_path": path or "(published only)"},
                self.get_clock().now().to_msg()))
            self.get_logger().info(f"close_loop: effect {eff['name'] if eff else 'none'}, "
                                   f"nrmse {report['error_before']['nrmse']:.3f} -> "
                                   f"{report['error_after']['nrmse']:.3f}")
        except (InputError, RecordingError) as e:
            self.get_logger().warning(f"close_loop not run: {e}")
        except Exception as e:  # the analysis must never take the comparator down
            self.get_logger().error(f"close_loop failed: {e}")
        finally:
            self._analysing.release()
        if report is not None:  # last: whoever reads it may ask for the next one at once
            self._send_report(report)

    # --- close_loop by itself: watch, analyse, adopt ---------------------------------------
    def _watch(self, cycle, c, gen: int, counts: bool) -> None:
        """Count a compared cycle towards an automatic analysis; start one when due.

        counts: the cycle is a cam motion (a dead sensor's cycles never start a fit)."""
        with self._twin_lock:  # not between _use_twin's steps
            g = self.get_parameter
            if gen != self._twin_gen:
                return  # compared with the twin before the last adoption
            self._recent.append(cycle)
            if not g("auto_close_loop").value:
                self._streak, self._streak_t0 = 0, None
                self.auto_state = "off"
                return
            warn, hyst = float(g("warn_nrmse").value), float(g("auto_hysteresis").value)
            if counts and c.nrmse > warn:
                if self._streak == 0:
                    self._streak_t0 = time.monotonic()
                self._streak += 1
            elif c.nrmse < (1.0 - hyst) * warn:
                self._streak, self._streak_t0 = 0, None
            need = int(g("auto_window_cycles").value)
            now = time.monotonic()
            wait = float(g("auto_min_interval_s").value)
            if self._streak < need:
                self.auto_state = f"watching: {self._streak} of {need} cycles above warn"
            elif self._last_auto is not None and now - self._last_auto < wait:
                self.auto_state = (f"waiting: {self._streak} cycles above warn, next analysis in "
                                   f"{wait - (now - self._last_auto):.0f} s")
            elif self._analysing.acquire(blocking=False):
                cycles = list(self._recent)[-need:]
                self._last_auto = now
                self.auto_runs += 1
                self.auto_state = f"analysing the last {len(cycles)} cycles"
                self.get_logger().info(f"auto close_loop: {self._streak} cycles above warn_nrmse "
                                       f"{warn:g}: {self.auto_state}")
                t_warn = self._streak_t0
                self._streak, self._streak_t0 = 0, None  # a fresh window after this analysis
                threading.Thread(target=self._auto_fit, args=(cycles, gen, t_warn),
                                 daemon=True).start()

    def _auto_fit(self, cycles, gen: int, t_warn: float | None) -> None:
        """The automatic analysis, in a worker: a machine clearly better is handed to the
        executor to adopt (_adopt_due), so it never interleaves with a machine_config taken."""
        import yaml

        from ..analysis.pipeline import InputError

        t_start = time.monotonic()
        handed = False  # to the executor, which releases _analysing once it has decided
        try:
            base = self.machine
            _ident, report, line, text = self._analyse(cycles, base, by="auto_close_loop")
            self.last_report = report
            before = float(report["error_before"]["nrmse"])
            after = float(report["error_after"]["nrmse"])
            gain = float(self.get_parameter("auto_min_improvement").value)
            effs = report["effects"]
            outcome = {"nrmse_before": before, "nrmse_after": after, "effects": effs,
                       "cycles": len(cycles), "residual": line,
                       "analysis_s": time.monotonic() - t_start,
                       "since_first_warn_s": (time.monotonic() - t_warn
                                              if t_warn is not None else None),
                       "unexplained": report.get("unexplained")}
            if not effs:
                outcome["adopted"], why = False, (outcome["unexplained"]
                                                  or "no effect explains the residual")
            elif not after <= (1.0 - gain) * before:
                outcome["adopted"], why = False, (f"error {before:.3f} -> {after:.3f} is not "
                                                  f"{gain:g} of it better")
            else:
                m = machine_from_dict(yaml.safe_load(text))
                twins = TwinCache(m)
                rpm = 60.0 / (cycles[-1][1] - cycles[-1][0])
                twins(rpm)  # computed here, so the next cycle is compared at once
                self._adoption_due.put((gen, m, text, twins, outcome, t_warn))
                handed = True
                return
            self._auto_done(outcome, why)
        except (InputError, RecordingError, ConfigError) as e:
            self.last_auto = {"adopted": False, "error": str(e)}
            self.auto_state = f"analysis not run: {e}"
            self.get_logger().warning(f"auto close_loop not run: {e}")
        except Exception as e:  # the analysis must never take the comparator down
            self.last_auto = {"adopted": False, "error": str(e)}
            self.auto_state = f"analysis failed: {e}"
            self.get_logger().error(f"auto close_loop failed: {e}")
        finally:
            if not handed:
                self._analysing.release()

    def _adopt_due(self) -> None:
        """On the executor, at a cycle cut: adopt the machine an automatic analysis handed
        over, unless the twin changed since its cycles were compared (a machine_config taken
        meanwhile wins). Here, not in the worker, so the check and the adoption are one step
        that _config_answered (also on the executor) cannot come between."""
        try:
            gen, m, text, twins, outcome, t_warn = self._adoption_due.get_nowait()
        except queue.Empty:
            return
        try:
            if gen != self._twin_gen:
                outcome["adopted"], why = False, "the twin changed during the analysis"
            else:
                outcome["adopted"], why = True, "adopted"
                outcome["since_first_warn_s"] = (time.monotonic() - t_warn
                                                 if t_warn is not None else None)
                self.adoptions.append(outcome)
                self.adopt(m, text, twins)
            self._auto_done(outcome, why)
        except Exception as e:  # never into the executor
            self.last_auto = {"adopted": False, "error": str(e)}
            self.auto_state = f"adoption failed: {e}"
            self.get_logger().error(f"auto close_loop: adoption failed: {e}")
        finally:
            self._analysing.release()

    def _auto_done(self, outcome: dict, why: str) -> None:
        """Say an automatic analysis's outcome: state, log, /diagnostics."""
        self.last_auto = outcome
        effs, before, after = outcome["effects"], outcome["nrmse_before"], outcome["nrmse_after"]
        names = " + ".join(f"{e['name']} {e['parameters']}" for e in effs) or "none"
        msg = (f"auto close_loop: {why}: effects {names}, nrmse {before:.3f} -> "
               f"{after:.3f} on {outcome['cycles']} cycles ({outcome['analysis_s']:.1f} s)")
        self.auto_state = (f"adopted {len(self.adoptions)}: {names}" if outcome["adopted"]
                           else f"not adopted ({why})")
        if outcome["adopted"]:
            self.get_logger().warning(msg)
        else:
            self.get_logger().info(msg)
        self._diagnose_auto()

    def _use_twin(self, m: Machine, twins: TwinCache | None = None) -> None:
        """Compare with machine m from now on (from the next cycle: a cycle takes its twin
        once); the automatic count starts again on cycles compared with it (older comparisons
        are not counted)."""
        twins = twins if twins is not None else TwinCache(m)
        with self._twin_lock:  # a cycle being counted (_watch) sees all of it or none
            self.machine, self.twins = m, twins
            self.twin_J2 = twin_J2(m)
            self._twin_gen += 1
            self._recent.clear()
            self._streak, self._streak_t0 = 0, None

    def adopt(self, m: Machine, text: str, twins: TwinCache | None = None) -> None:
        """Make machine m (its YAML text) this comparator's twin and publish it on
        comparator/adopted_machine, for a sim that follows adopted machines."""
        self._use_twin(m, twins)
        self._config_in_use = None
        self._send(self.pub_adopted, String(data=text))

    # --- machine_config and flywheel_inertia on params_node, followed as the sim does -----
    def _fetch_config(self) -> None:
        if self._config_fetched or not self._get_client.service_is_ready():
            return
        self._config_fetched = True
        self._fetch_timer.cancel()
        self._ask_config({})

    def _on_param_event(self, ev: ParameterEvent) -> None:
        """An event naming params_node's machine_config or flywheel_inertia is a hint (anyone
        can publish one): the machine taken is the one params_node answers."""
        if ev.node != self.params_node:
            return
        claims = {p.name: parameter_value_to_python(p.value)
                  for p in (*ev.new_parameters, *ev.changed_parameters) if p.name in OWNED}
        if claims and self._get_client.service_is_ready():
            self._ask_config(claims)

    def _ask_config(self, claims: dict[str, object]) -> None:
        fut = self._get_client.call_async(GetParameters.Request(names=list(OWNED)))
        fut.add_done_callback(lambda f: self._config_answered(claims, f.result()))

    def _config_answered(self, claims: dict[str, object], res) -> None:
        """Follow what params_node holds, each of machine_config and flywheel_inertia when it
        is new there, or an event said it was set to it (also unchanged) and the twin in use
        differs (an adopted machine, its J2). The first answer: a machine_config only when it
        names a machine other than the start-up one (as the sim), a J2 when it differs. A J2
        keeps the twin's effects; one that came with a machine_config taken (ked_params sets
        the machine's own) leaves that machine as it is."""
        if res is None or len(res.values) != len(OWNED):
            return
        held, inertia = (parameter_value_to_python(v) for v in res.values)
        before, self._owner_config = self._owner_config, held
        if before is None:
            take = bool(held) and held != self.get_parameter("machine_config").value
        else:
            take = held != self._config_in_use and (claims.get("machine_config") == held
                                                    or held != before)
        self._ignored_claims(claims, held, inertia, before, self._owner_J2)
        m = self.machine
        if take:
            m, why = load_config(held)
            if m is None:  # ked_params refuses these; keep the twin in use
                self.get_logger().warning(f"ignored machine_config={held!r}: {why}")
                m, take = self.machine, False
        inertia_before, self._owner_J2 = self._owner_J2, inertia
        why = check_runtime("flywheel_inertia", inertia)
        if why:  # ked_params refuses these; a stray value must not reach the twin
            self.get_logger().warning(f"ignored flywheel_inertia={inertia!r}: {why}")
            take_J2 = False
        else:
            take_J2 = (inertia != twin_J2(m) and not (take and inertia == m.J2)
                       and (inertia_before is None or inertia != inertia_before
                            or claims.get("flywheel_inertia") == inertia))
        if not (take or take_J2):
            return
        self._use_twin(with_J2(m, float(inertia)) if take_J2 else m)
        if take:
            self._config_in_use = str(held)
            # latched: a sim started later must not run an adopted machine given up here
            self._send(self.pub_adopted, String(data=RETRACTED))
            if held != self.get_parameter("machine_config").value:
                set_own(self, "machine_config", str(held))  # shows the file the twin is
            self.get_logger().info(f"twin: machine_config {held or '(nominal)'} of "
                                   f"{self.params_node}")
        if take_J2:
            kept = "" if take or self._config_in_use is not None else (
                " (the adopted machine's effects kept)")
            self.get_logger().info(f"twin: flywheel_inertia {float(inertia):g} of "
                                   f"{self.params_node}{kept}")
        self._show_J2()

    def _ignored_claims(self, claims: dict[str, object], held: object, J2: object,
                        before: object, J2_before: object) -> None:
        """Say (throttled) when an event claimed a value params_node does not hold."""
        for name, now, was in (("machine_config", held, before), ("flywheel_inertia", J2,
                                                                    J2_before)):
            claim = claims.get(name)
            if claim is not None and claim != now and now == was:
                self.get_logger().warning(
                    f"ignored /parameter_events saying {self.params_node} set {name}="
                    f"{claim!r}: it holds {now!r}", throttle_duration_sec=10.0)

    def _show_J2(self) -> None:
        """This node's flywheel_inertia shows the twin's J2 (set on the executor's thread, at a
        cycle cut: a test may adopt from its own thread)."""
        if self.get_parameter("flywheel_inertia").value != self.twin_J2:
            try:
                set_own(self, "flywheel_inertia", self.twin_J2)
            except RuntimeError as e:  # a machine file's J2 beyond (0, 10]: shown no further
                self.get_logger().warning(f"twin J2 not shown: {e}", throttle_duration_sec=60.0)

    def _diagnose_auto(self) -> None:
        """ked_comparator/auto_close_loop: the state and the last adoption, when it is on or
        has adopted anything."""
        from ..analysis.report import to_json

        if not self.get_parameter("auto_close_loop").value and not self.adoptions:
            return
        values: dict[str, object] = {"state": self.auto_state,
                                     "analyses": self.auto_runs,
                                     "adoptions": len(self.adoptions)}
        last = self.adoptions[-1] if self.adoptions else None
        if last is not None:
            values.update({
                "adopted_nrmse_before": last["nrmse_before"],
                "adopted_nrmse_after": last["nrmse_after"],
                "adopted_effects": to_json(last["effects"]),
                "seconds_from_first_warn_to_adoption": last["since_first_warn_s"]
                if last["since_first_warn_s"] is not None else "unknown"})
            for e in last["effects"]:
                for k, v in e["parameters"].items():
                    u = (e.get("uncertainty") or {}).get(k)
                    values[f"{e['name']}.{k}"] = f"{v:.6g}" + (f" +- {u:.2g}" if u is not None
                                                              else "")
        if self.last_auto is not None and self.last_auto is not last:
            values["last_analysis"] = to_json(
                {k: v for k, v in self.last_auto.items() if k != "residual"}, default=str)
        self._send(self.pub_diag, msgs.diagnostic(
            msgs.status_name(self, "auto_close_loop"), DiagnosticStatus.OK,
            self.auto_state, values, self.get_clock().now().to_msg()))

    def _compare_loop(self) -> None:
        while not self._stop.is_set():
            try:
                cycle = self._work.get(timeout=0.1)
            except queue.Empty:
                continue
            t0 = cycle[0]
            try:
                self._compare(cycle)
            except Exception as e:  # never let one bad cycle end the comparator
                self.get_logger().error(f"cycle at {t0:.3f} s not compared: {e}")

    def _compare(self, cycle) -> None:
        t0, t1, t, a = cycle
        gen = self._twin_gen
        twins = self.twins  # the whole cycle against one twin: a switch waits for the next
        twin = twins(60.0 / (t1 - t0))
        c = compare_cycle(t, a, t0, t1, twin, self.n)
        self.results.append(c)
        self.cycles_compared += 1
        self._send(self.pub_err, msgs.labelled_array({
            "t_start": [c.t_start], "rpm": [c.rpm], "nrmse": [c.nrmse],
            "rms_error": [c.rms_error], "peak_error": [c.peak_error]}))
        self._send(self.pub_res, msgs.labelled_array({
            "phase": np.arange(self.n) / self.n, "measured": c.measured, "twin": c.twin,
            "residual": c.residual}))
        no_motion = self._diagnose(c, twin_J2(twins.m))
        self._watch(cycle, c, gen, counts=not no_motion)
        self.get_logger().info(f"cycle {self.cycles_compared}: {c.rpm:.1f} rpm, nrmse "
                               f"{c.nrmse:.3f}, rms error {c.rms_error:.0f}, peak error "
                               f"{c.peak_error:.0f} rad/s^2", throttle_duration_sec=1.0)

    def _send(self, pub, msg) -> None:
        """Publish msg unless the node is being destroyed: the compare worker and the analyses
        publish from their own threads, and a publish racing destroy_node crashes rclpy."""
        with self._life:
            if not self._closed:
                pub.publish(msg)

    def destroy_node(self) -> None:
        self._stop.set()
        self._worker.join(timeout=2.0)
        with self._life:  # no thread publishes past this point
            self._closed = True
        super().destroy_node()

    def _diagnose(self, c, J2: float) -> str | None:
        """The cycle's ked_comparator status (J2: the twin's it was compared with); why it is
        no cam motion, or None."""
        warn, err = self.get_parameter("warn_nrmse").value, self.get_parameter("error_nrmse").value
        no_motion = screen.not_cam_motion(c.measured, c.twin, c.rpm)
        if no_motion:
            level, text = DiagnosticStatus.ERROR, no_motion
        elif c.nrmse > err:
            level, text = DiagnosticStatus.ERROR, "twin and machine disagree"
        elif c.nrmse > warn:
            level, text = DiagnosticStatus.WARN, "twin and machine drift apart"
        else:
            level, text = DiagnosticStatus.OK, "twin follows the machine"
        self._send(self.pub_diag, msgs.diagnostic(msgs.status_name(self), level, text, {
            "nrmse": c.nrmse, "rms_error_rad_s2": c.rms_error, "peak_error_rad_s2": c.peak_error,
            "camshaft_speed_rpm": c.rpm, "flywheel_inertia": J2,
            "cycles_compared": self.cycles_compared,
            "accel_received": self.received_accel, "tacho_received": self.received_tacho,
            "bad_messages": self.bad_messages, "rejected_samples": self.stream.rejected},
            self.get_clock().now().to_msg()))
        return no_motion


def main(args: list[str] | None = None) -> None:
    parser = parser_for("comparator_node", "ked_comparator: measured cycles against the twin.",
                        PARAMETERS, INTERFACES)
    sys.exit(run_node(lambda _ns: ComparatorNode(), parser, args))


if __name__ == "__main__":
    main()
