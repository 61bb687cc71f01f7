"""Recording: accelerometer samples and tachometer instants, read once from a rosbag2 directory.

Topics and types are those of INTERFACE.md. Times in s (from the stamps, never from metadata),
tangential acceleration a_t in m/s^2. Anything unusable raises RecordingError with a one-line
message; what can be repaired (stamps going backwards or repeating, non-finite samples) is
repaired and said in `notes`: malformed messages are skipped; samples whose stamps go backwards
or repeat are dropped (never re-sorted: their values would be paired with wrong instants).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ACCEL_TOPIC = "/rocker/accel"
TACHO_TOPIC = "/camshaft/tacho"
ACCEL_TYPE = "sensor_msgs/msg/Imu"
TACHO_TYPE = "sensor_msgs/msg/TimeReference"
ABSURD_ACCEL = 1e6  # m/s^2: beyond any accelerometer on this machine (peaks are ~3000)


class RecordingError(ValueError):
    """A recording that cannot be analysed; str(e) is one line saying why."""


@dataclass
class Recording:
    """What a recording holds: samples of a_t and the tachometer's cycle-start instants."""

    t: np.ndarray       # s, sample instants (increasing)
    a_t: np.ndarray     # m/s^2, tangential acceleration at radius R_a
    tacho: np.ndarray   # s, instants of alpha2 = 0 mod 2*pi (increasing)
    source: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def fs(self) -> float:
        """Sample rate (Hz) from the stamps: the median interval."""
        return float(1.0 / np.median(np.diff(self.t)))

    def cycle_speeds_rpm(self) -> np.ndarray:
        """Camshaft speed of each whole cycle between consecutive pulses (rpm)."""
        return 60.0 / np.diff(self.tacho)


def _stamp(h) -> float:
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def read_recording(path: str | Path, accel_topic: str = ACCEL_TOPIC,
                   tacho_topic: str = TACHO_TOPIC) -> Recording:
    """Read a rosbag2 directory (sqlite3 or mcap) into a Recording.

    The topics default to INTERFACE.md's; a field recording has them under a namespace."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such bag")
    ts = get_typestore(Stores.ROS2_JAZZY)
    t, a, tacho = [], [], []
    malformed = 0
    try:
        with AnyReader([p], default_typestore=ts) as reader:
            conns = {c.topic: c for c in reader.connections}
            for topic, typ in ((accel_topic, ACCEL_TYPE), (tacho_topic, TACHO_TYPE)):
                if topic not in conns:
                    what = "tachometer" if topic == tacho_topic else "accelerometer"
                    has = ", ".join(f"{c.topic} ({c.msgtype})" for c in conns.values())
                    opt = "--tacho-topic" if topic == tacho_topic else "--accel-topic"
                    raise RecordingError(f"{p}: no {what} topic {topic} (the bag has: "
                                         f"{has or 'no topics'}; name another with {opt})")
                if conns[topic].msgtype != typ:
                    raise RecordingError(f"{p}: {topic} has type {conns[topic].msgtype}, "
                                         f"expected {typ}")
            for conn, _, raw in reader.messages(connections=[conns[accel_topic],
                                                             conns[tacho_topic]]):
                try:
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                except Exception:  # one malformed message: skipped and said, not fatal
                    malformed += 1
                    continue
                if conn.topic == accel_topic:
                    t.append(_stamp(msg.header))
                    a.append(msg.linear_acceleration.x)
                else:
                    tacho.append(msg.time_ref.sec + 1e-9 * msg.time_ref.nanosec)
    except RecordingError:
        raise
    except Exception as e:  # rosbags raises many kinds for broken files
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise RecordingError(f"{p}: cannot read bag ({msg})") from None
    rec = make_recording(np.array(t), np.array(a), np.array(tacho), str(p))
    if malformed:
        rec.notes.insert(0, f"skipped {malformed} messages that could not be deserialized")
    return rec


def make_recording(t: np.ndarray, a: np.ndarray, tacho: np.ndarray, source: str = "") -> Recording:
    """Validate and tidy raw arrays into a Recording (shared by bags and live buffers)."""
    notes: list[str] = []
    t, a, tacho = (np.asarray(x, dtype=float) for x in (t, a, tacho))
    if t.size == 0:
        raise RecordingError(f"{source}: no accelerometer samples")
    ok = np.isfinite(t) & np.isfinite(a) & (np.abs(a) < ABSURD_ACCEL)
    if not ok.all():
        notes.append(f"dropped {int((~ok).sum())} non-finite or absurd samples")
        t, a = t[ok], a[ok]
    # a sample whose stamp does not advance past every earlier one cannot be placed: a DAQ
    # clock that jumped back, or a duplicate. Re-sorting would pair values with wrong instants.
    prev = np.concatenate([[-np.inf], np.maximum.accumulate(t)[:-1]])
    back = t < prev
    dup = t == prev
    if back.any():
        notes.append(f"dropped {int(back.sum())} samples whose stamps went backwards")
    if dup.any():
        notes.append(f"dropped {int(dup.sum())} samples with duplicated stamps")
    keep = ~(back | dup)
    t, a = t[keep], a[keep]
    if t.size > 32:
        dts = np.diff(t)
        n = dts.size // 2
        a_dt, b_dt = float(np.median(dts[:n])), float(np.median(dts[n:]))
        if abs(a_dt / b_dt - 1) > 0.2:
            notes.append(f"the sample rate changes during the recording ({1 / a_dt:.0f} -> "
                         f"{1 / b_dt:.0f} Hz): samples are used at their own stamps")
    tacho = np.unique(tacho[np.isfinite(tacho)])
    if tacho.size == 0:
        raise RecordingError(f"{source}: no tachometer pulses")
    if t.size < 16:
        raise RecordingError(f"{source}: only {t.size} accelerometer samples")
    return Recording(t=t, a_t=a, tacho=tacho, source=source, notes=notes)
