"""numpy <-> ROS message conversion, in one place. SI units, REP 103 signs."""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState, TimeReference
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

if TYPE_CHECKING:  # imported where it is used: only the sim's /tf_static needs it
    from geometry_msgs.msg import TransformStamped
    from rclpy.node import Node

UNKNOWN_COV = [-1.0] + [0.0] * 8


def sensor_qos(depth: int = 10000) -> QoSProfile:
    """SENSOR_DATA (best effort, volatile) with a queue deep enough for a 20 kHz burst."""
    q = QoSProfile(depth=depth)
    q.reliability = qos_profile_sensor_data.reliability
    q.durability = qos_profile_sensor_data.durability
    q.history = qos_profile_sensor_data.history
    return q


def to_time(t: float) -> Time:
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


def from_time(t: Time) -> float:
    return t.sec + 1e-9 * t.nanosec


def imu(t: float, a_t: float, frame_id: str = "rocker_accel") -> Imu:
    """The accelerometer convention of INTERFACE.md: tangential a_t in linear_acceleration.x."""
    m = Imu()
    m.header.stamp = to_time(t)
    m.header.frame_id = frame_id
    m.orientation_covariance = UNKNOWN_COV
    m.angular_velocity_covariance = UNKNOWN_COV
    m.linear_acceleration.x = float(a_t)
    return m


def time_reference(t: float, stamp: float | None = None) -> TimeReference:
    m = TimeReference()
    m.header.stamp = to_time(t if stamp is None else stamp)
    m.header.frame_id = "camshaft"
    m.time_ref = to_time(t)
    m.source = "tacho"
    return m


def joint_state(t: float, pos: tuple[float, float], vel: tuple[float, float]) -> JointState:
    """camshaft (alpha2) and rocker (gamma5) position (rad) and velocity (rad/s)."""
    m = JointState()
    m.header.stamp = to_time(t)
    m.name = ["camshaft", "rocker"]
    m.position = [float(pos[0]), float(pos[1])]
    m.velocity = [float(vel[0]), float(vel[1])]
    return m


TF_PARENT = "machine"  # the frame the twin's static frames hang from


def static_frames(R_a: float, stamp: Time) -> list[TransformStamped]:
    """The frames the twin's messages name, for /tf_static: `camshaft` at the machine frame's
    origin, `rocker_accel` R_a along x (the accelerometer's radius, rocker at gamma5 = 0).
    MODEL.md gives no layout of the machine, so these place the rocker axis at the origin
    too: enough for rviz to show the messages, not a drawing of the machine."""
    from geometry_msgs.msg import TransformStamped

    out = []
    for child, x in (("camshaft", 0.0), ("rocker_accel", float(R_a))):
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id = TF_PARENT
        t.child_frame_id = child
        t.transform.translation.x = x
        t.transform.rotation.w = 1.0
        out.append(t)
    return out


def labelled_array(columns: dict[str, np.ndarray]) -> Float64MultiArray:
    """Columns of equal length as a 2-D Float64MultiArray: dim[0] labels, dim[1] samples."""
    names = list(columns)
    n = len(next(iter(columns.values()))) if names else 0
    m = Float64MultiArray()
    m.layout.dim = [
        MultiArrayDimension(label=",".join(names), size=len(names), stride=len(names) * n),
        MultiArrayDimension(label="sample", size=n, stride=n)]
    m.data = np.concatenate([np.asarray(columns[k], dtype=float) for k in names]).tolist() \
        if names else []
    return m


def read_labelled_array(m: Float64MultiArray) -> dict[str, np.ndarray]:
    names = m.layout.dim[0].label.split(",")
    n = m.layout.dim[1].size
    data = np.asarray(m.data, dtype=float)
    return {k: data[i * n:(i + 1) * n] for i, k in enumerate(names)}


def status_name(node: Node, task: str = "") -> str:
    """A diagnostic status name: the node's fully-qualified name without the leading slash,
    then the task (`ked_comparator/input`; `line2/m7/ked_comparator/input` under a namespace),
    so that two twins' nodes never share a status name on the global /diagnostics."""
    base = node.get_fully_qualified_name().lstrip("/")
    return f"{base}/{task}" if task else base


def diagnostic(node_name: str, level: bytes, message: str, values: dict[str, object],
               stamp: Time) -> DiagnosticArray:
    """A one-status DiagnosticArray (level: DiagnosticStatus.OK / WARN / ERROR, a bytes)."""
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    st = DiagnosticStatus(level=level, name=node_name, message=message,
                          hardware_id="ked_twin")
    st.values = [KeyValue(key=k, value=f"{v:.6g}" if isinstance(v, float) else str(v))
                 for k, v in values.items()]
    arr.status = [st]
    return arr


def _split(t: float) -> tuple[int, int]:
    """(sec, nanosec) of t (s), exactly as to_time."""
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


class CdrTemplate:
    """A message serialized once; per sample only its stamp and doubles are patched in (the
    bytes rclpy would serialize, at a fraction of the cost of building the message object).

    The doubles' offsets are found by serializing distinct sentinel values, so the layout is
    the middleware's own, not a hand-computed one."""

    def __init__(self, make, n_doubles: int) -> None:
        from rclpy.serialization import serialize_message

        sentinels = [1.0 + k * 2.0 ** -40 + 3.0 ** -30 for k in range(n_doubles)]
        raw = bytes(serialize_message(make(*sentinels)))
        if raw[1] != 0x01:
            raise ValueError("not little-endian CDR")
        self.offsets = [raw.index(struct.pack("<d", v)) for v in sentinels]
        self.buf = bytearray(raw)

    def pack(self, t: float, *values: float) -> bytes:
        """The message with header.stamp t (s) and the doubles, as bytes to publish."""
        buf = self.buf
        struct.pack_into("<iI", buf, 4, *_split(t))
        for off, v in zip(self.offsets, values, strict=True):
            struct.pack_into("<d", buf, off, v)
        return bytes(buf)


def imu_template(frame_id: str = "rocker_accel") -> CdrTemplate:
    """imu(t, a_t) as a template: pack(t, a_t)."""
    return CdrTemplate(lambda a: imu(0.0, a, frame_id), 1)


def joint_state_template() -> CdrTemplate:
    """joint_state as a template: pack(t, alpha2, gamma5, dalpha2, dgamma5)."""
    return CdrTemplate(lambda p0, p1, v0, v1: joint_state(0.0, (p0, p1), (v0, v1)), 4)


class ImuCdr:
    """Reads stamp and linear_acceleration.x straight from an Imu's CDR bytes (no deserialize).

    Layout (XCDR1, little endian): 4-byte encapsulation, stamp (int32, uint32), frame_id
    (uint32 length + bytes), then doubles aligned to 8 from the end of the encapsulation.
    """

    DOUBLES_BEFORE_ACCEL = 4 + 9 + 3 + 9  # orientation, its covariance, angular velocity, its cov

    @staticmethod
    def parse(raw: bytes) -> tuple[float, float]:
        if len(raw) < 16 or raw[1] not in (0x01, 0x03):
            raise ValueError("not little-endian CDR")
        sec, nsec, slen = struct.unpack_from("<iII", raw, 4)
        pos = 16 + slen
        pos = 4 + ((pos - 4 + 7) // 8) * 8
        off = pos + 8 * ImuCdr.DOUBLES_BEFORE_ACCEL
        (x,) = struct.unpack_from("<d", raw, off)
        return sec + 1e-9 * nsec, x


class TimeReferenceCdr:
    """Reads time_ref from a TimeReference's CDR bytes."""

    @staticmethod
    def parse(raw: bytes) -> float:
        if len(raw) < 16 or raw[1] not in (0x01, 0x03):
            raise ValueError("not little-endian CDR")
        (slen,) = struct.unpack_from("<I", raw, 12)
        pos = 16 + slen
        pos = 4 + ((pos - 4 + 3) // 4) * 4
        sec, nsec = struct.unpack_from("<iI", raw, pos)
        return sec + 1e-9 * nsec
