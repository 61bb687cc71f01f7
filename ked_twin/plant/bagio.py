"""Writing a recording as a rosbag2 directory in INTERFACE.md's format (rosbags, Jazzy types).

A recording is anything with `t` (s), `a_t` (m/s^2) and `tacho` (s) arrays: a PlantRecording,
or any other recording object of the same shape.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from rosbags.interfaces import Qos
    from rosbags.typesys.store import Typestore

from .plant import ACCEL_TOPIC, ACCEL_TYPE, TACHO_TOPIC, TACHO_TYPE


class Samples(Protocol):
    """What write_bag needs of a recording: sample instants, samples, pulse instants."""

    t: np.ndarray
    a_t: np.ndarray
    tacho: np.ndarray


def _split(t: float) -> tuple[int, int]:
    sec = int(np.floor(t))
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def imu_template(typestore: Typestore,
                 frame_id: str = "rocker_accel") -> tuple[bytearray, int]:
    """(cdr bytes of a template Imu, offset of linear_acceleration.x) for fast patching."""
    from rosbags.typesys.stores.ros2_jazzy import (
        builtin_interfaces__msg__Time as Time,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        geometry_msgs__msg__Quaternion as Quaternion,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        geometry_msgs__msg__Vector3 as Vector3,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        sensor_msgs__msg__Imu as Imu,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        std_msgs__msg__Header as Header,
    )

    unknown = np.zeros(9)
    unknown[0] = -1.0

    def make(x: float) -> bytes:
        return typestore.serialize_cdr(Imu(
            header=Header(stamp=Time(sec=0, nanosec=0), frame_id=frame_id),
            orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=unknown,
            angular_velocity=Vector3(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=unknown,
            linear_acceleration=Vector3(x=x, y=0.0, z=0.0),
            linear_acceleration_covariance=np.zeros(9)), ACCEL_TYPE)

    a, b = bytes(make(1.0)), bytes(make(2.0))
    off = next(i for i in range(len(a)) if a[i] != b[i])
    off -= off % 8 if (off - 4) % 8 else 0
    off = 4 + ((off - 4) // 8) * 8
    return bytearray(a), off


def tacho_cdr(typestore: Typestore, t: float, stamp: float) -> bytes:
    """CDR bytes of a TimeReference: time_ref t, header stamp `stamp` (s), source tacho."""
    from rosbags.typesys.stores.ros2_jazzy import (
        builtin_interfaces__msg__Time as Time,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        sensor_msgs__msg__TimeReference as TimeReference,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        std_msgs__msg__Header as Header,
    )

    s, ns = _split(stamp)
    rs, rns = _split(t)
    return bytes(typestore.serialize_cdr(TimeReference(
        header=Header(stamp=Time(sec=s, nanosec=ns), frame_id="camshaft"),
        time_ref=Time(sec=rs, nanosec=rns), source="tacho"), TACHO_TYPE))


def write_bag(rec: Samples, path: str | Path, storage: str = "mcap",
              keep_order: bool = False) -> Path:
    """Write rec as a new rosbag2 directory at path (mcap or sqlite3 storage).

    keep_order: samples are logged in array order (log times increasing) whatever their header
    stamps say, as a recorder does when a DAQ's stamps go backwards.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    path = Path(path)
    tpl, off = imu_template(ts)
    qos = [sensor_qos()]
    with Writer(path, version=9, storage_plugin=plugin) as w:
        ca = w.add_connection(ACCEL_TOPIC, ACCEL_TYPE, typestore=ts, offered_qos_profiles=qos)
        ct = w.add_connection(TACHO_TOPIC, TACHO_TYPE, typestore=ts, offered_qos_profiles=qos)
        log_t = np.sort(rec.t) if keep_order else rec.t
        events = [(lt, 0, i) for i, lt in enumerate(log_t)] + [(t, 1, i) for i, t in
                                                               enumerate(rec.tacho)]
        events.sort()
        for lt, kind, i in events:
            t = float(rec.t[i]) if kind == 0 else lt
            ns = round(lt * 1e9)
            if kind == 0:
                sec, nsec = _split(t)
                struct.pack_into("<iI", tpl, 4, sec, nsec)
                struct.pack_into("<d", tpl, off, float(rec.a_t[i]))
                w.write(ca, ns, bytes(tpl))
            else:
                w.write(ct, ns, tacho_cdr(ts, t, t))
    stamp_distro(path)
    return path


def sensor_qos() -> Qos:
    """What a DAQ driver offers (rclpy's qos_profile_sensor_data): best effort, keep last 5,
    volatile; recorded so that `ros2 bag play` offers the same, not its defaults."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)  # rmw's "infinite", as ros2 bag writes it
    return Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
               never, never, QosLiveliness.AUTOMATIC, never, False)


def stamp_distro(path: Path, distro: str = "jazzy") -> None:
    """Say in metadata.yaml which ROS distribution the messages are (rosbags writes its own
    name there): the definitions written are Jazzy's (Stores.ROS2_JAZZY)."""
    meta = Path(path) / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(text.replace("ros_distro: rosbags", f"ros_distro: {distro}", 1))
