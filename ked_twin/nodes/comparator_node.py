"""ked_comparator: each measured cycle against the twin at the measured speed and phase.

Subscribes (SENSOR_DATA QoS, remappable) to /rocker/accel (Imu) and /camshaft/tacho
(TimeReference), reads them straight from their CDR bytes, cuts cycles at the pulses and
publishes per cycle /comparator/cycle_error (labelled Float64MultiArray: t_start, rpm, nrmse,
rms_error, peak_error of rocker acceleration), /comparator/residual (the cycle's measured,
twin and residual signals) and a /diagnostics status by NRMSE thresholds.

On demand (std_srvs/Trigger ~/close_loop) it runs close_loop's analysis over the last
`window_cycles` cycles, in a worker, and publishes the report (/comparator/close_loop, JSON in a
std_msgs/String), the augmented machine (/comparator/augmented_machine, YAML, transient local;
also written to `augmented_config_path` when that parameter names a file) and a diagnostic, so a
running twin can adopt it (sim_node -p machine_config:=...).
"""

from __future__ import annotations

import queue
import sys
import threading
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu, TimeReference
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ..analysis.compare import TwinCache, compare_cycle
from ..analysis.recording import RecordingError, make_recording
from ..analysis.stream import CycleStream
from . import messages as msgs
from ._cli import machine_parameter, parser_for, run_node, startup

DRAIN_MAX = 2000  # messages taken per wake-up at most, so timers still get their turn


class ComparatorNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("ked_comparator", **node_kwargs)
        P = self.declare_parameter
        P("points_per_cycle", 720, startup("comparison grid per cycle", 16, 100000))
        P("warn_nrmse", 0.2, ParameterDescriptor(
            description="NRMSE above which: WARN",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=100.0, step=0.0)]))
        P("error_nrmse", 0.5, ParameterDescriptor(
            description="NRMSE above which: ERROR",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=100.0, step=0.0)]))
        P("window_cycles", 10, startup("cycles ~/close_loop analyses", 2, 1000))
        P("augmented_config_path", "", ParameterDescriptor(
            description="file for the augmented machine ('' = publish only)"))
        g = self.get_parameter
        self.machine = machine_parameter(self)
        self.n = int(g("points_per_cycle").value)
        self.twins = TwinCache(self.machine)
        self.stream = CycleStream()
        self.received_accel = 0
        self.received_tacho = 0
        self.bad_messages = 0
        self.results: deque = deque(maxlen=100)  # the latest comparisons (17 kB each), bounded
        self.cycles_compared = 0
        qos = msgs.sensor_qos()
        self._accel_sub = self.create_subscription(Imu, "/rocker/accel", self._on_accel, qos,
                                                   raw=True)
        self.create_subscription(TimeReference, "/camshaft/tacho", self._on_tacho, qos, raw=True)
        self.pub_err = self.create_publisher(Float64MultiArray, "/comparator/cycle_error", 10)
        self.pub_res = self.create_publisher(Float64MultiArray, "/comparator/residual", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_report = self.create_publisher(String, "/comparator/close_loop", latched)
        self.pub_machine = self.create_publisher(String, "/comparator/augmented_machine", latched)
        self.window: deque = deque(maxlen=int(g("window_cycles").value))
        self._analysing = threading.Lock()
        self.last_report: dict | None = None
        self.create_service(Trigger, "~/close_loop", self._on_close_loop)
        # cutting is cheap and stays on the executor; the twin (shooting: ~0.1-0.5 s at a new
        # speed) runs in a worker so the subscriptions keep draining the DDS queues meanwhile
        self._work: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._compare_loop, daemon=True)
        self._worker.start()
        self.create_timer(0.05, self._cut)

    def _on_accel(self, raw: bytes) -> None:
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
        try:
            t = msgs.TimeReferenceCdr.parse(raw)
        except Exception:
            self.bad_messages += 1
            return
        self.stream.add_pulse(t)

    def _cut(self) -> None:
        for cycle in self.stream.ready():
            self._work.put(cycle)
            self.window.append(cycle)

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
        threading.Thread(target=self._close_loop, args=(cycles,), daemon=True).start()
        resp.success = True
        resp.message = (f"analysing the last {len(cycles)} cycles; the report follows on "
                        f"/comparator/close_loop")
        return resp

    def _close_loop(self, cycles) -> None:
        import json

        import yaml

        from ..close_loop import InputError, analyse_recording
        from ..model.effects import machine_with_effect

        try:
            t = np.concatenate([c[2] for c in cycles])
            a = np.concatenate([c[3] for c in cycles]) * self.machine.R_a
            t, idx = np.unique(t, return_index=True)
            tacho = np.array([c[0] for c in cycles] + [cycles[-1][1]])
            rec = make_recording(t, a[idx], tacho, "live window")
            ident, report, line = analyse_recording(rec, self.machine, "live window",
                                                    progress=lambda _s: None)
            self.last_report = report
            self.pub_report.publish(String(data=json.dumps(report)))
            aug = machine_with_effect(self.machine,
                                      ident.chosen.effect if ident.chosen else None)
            text = yaml.safe_dump(aug.to_dict(), sort_keys=False)
            self.pub_machine.publish(String(data=text))
            path = self.get_parameter("augmented_config_path").value
            if path:
                with open(path, "w") as f:
                    f.write(text)
            eff = report["effect"]
            self.pub_diag.publish(msgs.diagnostic(
                "ked_comparator/close_loop", DiagnosticStatus.OK if eff is None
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

    def _compare_loop(self) -> None:
        while not self._stop.is_set():
            try:
                t0, t1, t, a = self._work.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                self._compare(t0, t1, t, a)
            except Exception as e:  # never let one bad cycle end the comparator
                self.get_logger().error(f"cycle at {t0:.3f} s not compared: {e}")

    def _compare(self, t0: float, t1: float, t: np.ndarray, a: np.ndarray) -> None:
        twin = self.twins(60.0 / (t1 - t0))
        c = compare_cycle(t, a, t0, t1, twin, self.n)
        self.results.append(c)
        self.cycles_compared += 1
        self.pub_err.publish(msgs.labelled_array({
            "t_start": [c.t_start], "rpm": [c.rpm], "nrmse": [c.nrmse],
            "rms_error": [c.rms_error], "peak_error": [c.peak_error]}))
        self.pub_res.publish(msgs.labelled_array({
            "phase": np.arange(self.n) / self.n, "measured": c.measured, "twin": c.twin,
            "residual": c.residual}))
        self._diagnose(c)
        self.get_logger().info(f"cycle {self.cycles_compared}: {c.rpm:.1f} rpm, nrmse "
                               f"{c.nrmse:.3f}, rms error {c.rms_error:.0f}, peak error "
                               f"{c.peak_error:.0f} rad/s^2")

    def destroy_node(self) -> None:
        self._stop.set()
        self._worker.join(timeout=2.0)
        super().destroy_node()

    def _diagnose(self, c) -> None:
        warn, err = self.get_parameter("warn_nrmse").value, self.get_parameter("error_nrmse").value
        if c.nrmse > err:
            level, text = DiagnosticStatus.ERROR, "twin and machine disagree"
        elif c.nrmse > warn:
            level, text = DiagnosticStatus.WARN, "twin and machine drift apart"
        else:
            level, text = DiagnosticStatus.OK, "twin follows the machine"
        self.pub_diag.publish(msgs.diagnostic("ked_comparator", level, text, {
            "nrmse": c.nrmse, "rms_error_rad_s2": c.rms_error, "peak_error_rad_s2": c.peak_error,
            "camshaft_speed_rpm": c.rpm, "cycles_compared": self.cycles_compared,
            "accel_received": self.received_accel, "tacho_received": self.received_tacho,
            "bad_messages": self.bad_messages, "rejected_samples": self.stream.rejected},
            self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> None:
    parser = parser_for("comparator_node", "ked_comparator: measured cycles against the twin.")
    sys.exit(run_node(lambda _ns: ComparatorNode(), parser, args))


if __name__ == "__main__":
    main()
