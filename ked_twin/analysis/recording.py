"""Recording: accelerometer samples and tachometer instants, read once from a rosbag2 directory.

Topics and types are those of INTERFACE.md. Times in s (from the stamps, never from metadata),
tangential acceleration a_t in m/s^2. Anything unusable raises RecordingError with a one-line
message; what can be repaired (stamps going backwards or repeating, non-finite samples) is
repaired and said in `notes`: malformed messages are skipped; samples whose stamps go backwards
or repeat are dropped (never re-sorted: their values would be paired with wrong instants).
"""

from __future__ import annotations

import itertools
import math
import struct
import time
from array import array
from collections.abc import Callable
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


class InputError(ValueError):
    """Input the analysis cannot work on; one line (here, so that a CLI can refuse input
    before it imports the analysis)."""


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


PROGRESS_S = 2.0  # s of reading before the first progress line, and between lines
MAX_RPM = 600.0   # the machine's top speed (param_node's range): beyond it, no camshaft runs
OVERSPEED = 1.05  # a drive at its top speed reads a little above it; twice it is no overspeed
STORAGE_SUFFIXES = (".mcap", ".db3")


def _stamp(h) -> float:
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def _imu_fast(raw: bytes | memoryview) -> tuple[float, float, float, float] | None:
    """(stamp s, x, y, z of linear_acceleration) straight from little-endian CDR, or None when
    the bytes are not exactly one Imu (then the typestore's deserializer judges them)."""
    if len(raw) < 20 or bytes(raw[:4]) != b"\x00\x01\x00\x00":
        return None
    sec, nsec, n = struct.unpack_from("<iII", raw, 4)
    base = 16 + n
    base += (-(base - 4)) % 8  # the doubles are aligned to 8 after the encapsulation header
    if len(raw) != base + 296 or n == 0 or raw[16 + n - 1] != 0:
        return None
    x, y, z = struct.unpack_from("<ddd", raw, base + 200)
    return sec + 1e-9 * nsec, x, y, z


_TOLERANT = [False]


def _tolerate_unknown_schemas() -> None:
    """rosbags maps each mcap schema's encoding to a definition format and raises KeyError
    ("cannot read bag ('unknown')") on any other, as on the 'unknown' rosbag2 writes for a type
    whose definition it did not find: one foreign topic would block the whole bag. Such a
    schema reads as having no definition; only our two types are deserialized anyway."""
    if _TOLERANT[0]:
        return
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
    from rosbags.rosbag2 import storage_mcap

    strict = storage_mcap.get_msgdef

    def get_msgdef(schema: Any) -> MessageDefinition:
        try:
            return strict(schema)
        except KeyError:
            return MessageDefinition(MessageDefinitionFormat.NONE, "")

    storage_mcap.get_msgdef = get_msgdef
    _TOLERANT[0] = True


def _open(p: Path):
    """A rosbags Reader for a rosbag2 directory or one bare storage file; RecordingError when
    the path is neither (a directory without metadata.yaml names the file to pass instead)."""
    from rosbags.rosbag2 import Reader

    if p.is_dir() and not (p / "metadata.yaml").exists():
        files = sorted(str(f) for f in p.iterdir() if f.suffix in STORAGE_SUFFIXES)
        if files:
            raise RecordingError(f"{p}: no metadata.yaml (the recorder was stopped before it "
                                 f"wrote it?): pass the storage file itself instead, "
                                 f"{' '.join(files)}")
        raise RecordingError(f"{p}: cannot read bag (no metadata.yaml, no .mcap or .db3 file)")
    if p.is_file() and p.suffix not in STORAGE_SUFFIXES:
        raise RecordingError(f"{p}: cannot read bag (neither a rosbag2 directory nor an .mcap "
                             "or .db3 file)")
    _tolerate_unknown_schemas()
    return Reader(p)


def read_recording(path: str | Path, accel_topic: str = ACCEL_TOPIC,
                   tacho_topic: str = TACHO_TOPIC,
                   progress: Callable[[str], None] | None = None) -> Recording:
    """Read a rosbag2 recording into a Recording: a directory (sqlite3 or mcap) or one bare
    .mcap / .db3 file (no metadata.yaml needed).

    The topics default to INTERFACE.md's; a field recording has them under a namespace. Only
    these two are read: other topics, of any type (known, or a vendor's with or without its
    definition), are left aside with a note; every connection (channel) of a topic is read.
    Stamps that do not advance (a driver that does not stamp) are replaced by the bag's log
    times, a tachometer on another clock than the samples by its log times, two tachometer
    pulses per revolution by every second one: each said in `notes`. A read that lasts more
    than PROGRESS_S says how far it got through `progress`."""
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such bag")
    ts = get_typestore(Stores.ROS2_JAZZY)
    stamps, logs, xs = array("d"), array("d"), array("d")
    sq_yz = [0.0, 0.0]
    refs, tlogs = [], []
    malformed = 0
    notes: list[str] = []
    try:
        with _open(p) as reader:
            wanted = _connections(p, reader.connections, accel_topic, tacho_topic, notes)
            accel_ids = {c.id for c in wanted if c.topic == accel_topic}
            total = sum(c.msgcount for c in wanted)
            t_read = time.monotonic()
            t_said = t_read
            for k, (conn, log_ns, raw) in enumerate(reader.messages(connections=wanted)):
                if progress is not None and not k & 1023 and k:
                    now = time.monotonic()
                    if now - t_said >= PROGRESS_S:
                        t_said = now
                        progress(_progress_line(p, k, total, now - t_read))
                if conn.id in accel_ids:
                    fast = _imu_fast(raw)
                    if fast is None:
                        try:
                            m: Any = ts.deserialize_cdr(raw, ACCEL_TYPE)
                        except Exception:  # one malformed message: skipped and said
                            malformed += 1
                            continue
                        la = m.linear_acceleration
                        fast = (_stamp(m.header), la.x, la.y, la.z)
                    stamps.append(fast[0])
                    xs.append(fast[1])
                    sq_yz[0] += fast[2] * fast[2]
                    sq_yz[1] += fast[3] * fast[3]
                    logs.append(1e-9 * log_ns)
                else:
                    try:
                        m = ts.deserialize_cdr(raw, TACHO_TYPE)
                    except Exception:
                        malformed += 1
                        continue
                    refs.append(m.time_ref.sec + 1e-9 * m.time_ref.nanosec)
                    tlogs.append(1e-9 * log_ns)
    except RecordingError:
        raise
    except Exception as e:  # rosbags raises many kinds for broken files
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise RecordingError(f"{p}: cannot read bag ({msg})") from None
    t, a = np.frombuffer(stamps), np.frombuffer(xs)
    _check_axis(p, accel_topic, a, sq_yz)
    t = _stamps_or_log_times(t, np.frombuffer(logs), accel_topic, notes)
    tacho = _tacho_clock(p, t, np.array(refs), np.array(tlogs), notes)
    rec = make_recording(t, a, tacho, str(p))
    if malformed:
        notes.insert(0, f"skipped {malformed} messages that could not be deserialized")
    rec.notes[:0] = notes
    _one_pulse_per_rev(rec)
    return rec


def _progress_line(p: Path, k: int, total: int, elapsed: float) -> str:
    if total <= k:
        return f"reading {p}: {k} messages so far, {elapsed:.0f} s"
    left = elapsed * (total - k) / k
    return (f"reading {p}: {100 * k / total:.0f} % of {total} messages, {elapsed:.0f} s "
            f"(about {left:.0f} s left)")


def _connections(p: Path, conns: list, accel_topic: str, tacho_topic: str,
                 notes: list[str]) -> list:
    """The connections of the two topics (all of each), checked; the others said in notes."""
    by: dict[str, list] = {}
    for c in conns:
        by.setdefault(c.topic, []).append(c)
    wanted = []
    for topic, typ in ((accel_topic, ACCEL_TYPE), (tacho_topic, TACHO_TYPE)):
        if topic not in by:
            what = "tachometer" if topic == tacho_topic else "accelerometer"
            has = ", ".join(f"{t} ({cs[0].msgtype})" for t, cs in by.items())
            opt = "--tacho-topic" if topic == tacho_topic else "--accel-topic"
            raise RecordingError(f"{p}: no {what} topic {topic} (the bag has: "
                                 f"{has or 'no topics'}; name another with {opt})")
        right = [c for c in by[topic] if c.msgtype == typ]
        if not right:
            raise RecordingError(f"{p}: {topic} has type {by[topic][0].msgtype}, expected {typ}")
        if len(right) < len(by[topic]):
            odd = ", ".join(c.msgtype for c in by[topic] if c not in right)
            notes.append(f"{topic}: left aside {len(by[topic]) - len(right)} connection(s) of "
                         f"another type ({odd})")
        if len(right) > 1:
            counts = " + ".join(str(c.msgcount) for c in right)
            notes.append(f"{topic} is recorded on {len(right)} connections (channels, as `mcap "
                         f"merge` writes them): all are read ({counts} messages)")
        wanted += right
    others = [f"{t} ({cs[0].msgtype})" for t, cs in by.items() if t not in (accel_topic,
                                                                         tacho_topic)]
    if others:
        notes.append(f"read {accel_topic} and {tacho_topic} only; left aside {len(others)} "
                     f"other topic(s): {', '.join(others)}")
    return wanted


def _check_axis(p: Path, topic: str, x: np.ndarray, sq_yz: list[float]) -> None:
    """An .x that is exactly zero throughout is no measurement: say where the signal is."""
    if x.size == 0 or np.any(x != 0.0):
        return
    rms = [math.sqrt(s / x.size) for s in sq_yz]
    carry = [f".{ax} (rms {r:.3g} m/s^2)" for ax, r in zip("yz", rms, strict=True) if r > 0]
    where = (f"the signal is on {' and '.join(carry)}" if carry else
             "and so are .y and .z: a dead channel or a DAQ channel not mapped")
    raise RecordingError(f"{p}: {topic} linear_acceleration.x is 0 in every message; {where}. "
                         "INTERFACE.md puts the tangential acceleration on .x: map the DAQ "
                         "channel to .x")


def _stamps_or_log_times(t: np.ndarray, logs: np.ndarray, topic: str,
                         notes: list[str]) -> np.ndarray:
    """The samples' header stamps, or the bag's log times where the stamps do not advance."""
    if t.size < 16:
        return t
    adv = float(np.mean(np.diff(t) > 0))
    if adv >= 0.5 or float(np.mean(np.diff(logs) > 0)) < 0.9:
        return t
    zero = int(np.sum(t == 0.0))
    how = (f"0 in {zero} of {t.size} messages" if zero > t.size // 2 else
           f"advances in only {100 * adv:.0f} % of {t.size} messages")
    notes.append(f"{topic} header.stamp {how} (a driver that does not stamp): the bag's log "
                 "times are used instead (the recorder's receive instants: their jitter adds "
                 "noise)")
    return logs


def _span(x: np.ndarray) -> str:
    return f"{x.min():.3f}-{x.max():.3f} s" if x.size else "none"


def _tacho_clock(p: Path, t: np.ndarray, refs: np.ndarray, logs: np.ndarray,
                 notes: list[str]) -> np.ndarray:
    """The pulses' time_ref, or their log times when time_ref is on a clock that does not
    overlap the samples' (0, or a counter since boot) and the log times do; neither: one line."""
    if refs.size == 0 or t.size == 0:
        return refs
    ok = np.isfinite(t)
    if not ok.any():
        return refs
    t0, t1 = float(t[ok].min()), float(t[ok].max())

    def apart(x: np.ndarray) -> bool:  # by more than a second and a cycle: another clock
        d = max(float(x.min()) - t1, t0 - float(x.max()), 0.0)
        return d > max(1.0, float(np.median(np.diff(x))) if x.size > 1 else 0.0)

    if not apart(refs):
        return refs
    clocks = (f"the tachometer's time_ref ({_span(refs)}) and the accelerometer's stamps "
              f"({t0:.3f}-{t1:.3f} s) do not overlap: two clocks (a time_ref of 0, or one "
              "counted since a controller booted)")
    if logs.size and not apart(logs):
        notes.append(f"{clocks}; the tachometer messages' log times are used instead, which "
                     "do (the recorder's receive instants: their latency shifts the cycle "
                     "starts, their jitter adds noise)")
        return logs
    raise RecordingError(f"{p}: {clocks}, and neither do the tachometer messages' log times "
                         f"({_span(logs)}): stamp both on one clock")


def _one_pulse_per_rev(rec: Recording) -> None:
    """A tachometer with two marks per revolution, made one (every second pulse), with a note.

    Recognised when the cycle lengths alternate (marks not 180 deg apart), when the speed would
    be above MAX_RPM and half of it is not, or when consecutive 'cycles' are different motions
    while every second one repeats."""
    tp = rec.tacho[(rec.tacho >= rec.t[0]) & (rec.tacho <= rec.t[-1])]
    if tp.size < 5:
        return
    L = np.diff(tp)
    even, odd = float(np.median(L[0::2])), float(np.median(L[1::2]))
    alternate = (abs(even / odd - 1.0) > 0.2
                 and float(np.mean(np.abs(L[0::2] / even - 1.0) < 0.1)) >= 0.8
                 and float(np.mean(np.abs(L[1::2] / odd - 1.0) < 0.1)) >= 0.8)
    rpm = 60.0 / float(np.median(L))
    fast = rpm > OVERSPEED * MAX_RPM >= rpm / 2
    shapes = _every_other_repeats(rec.t, rec.a_t, tp)
    if not (alternate or fast or shapes):
        return
    why = ", ".join(w for w, yes in (("their intervals alternate "
                                      f"({even * 1e3:.1f} / {odd * 1e3:.1f} ms)", alternate),
                                     (f"{rpm:.0f} rpm would be above the machine's "
                                      f"{MAX_RPM:.0f}", fast),
                                     ("every second interval repeats the same motion, the "
                                      "ones between do not", shapes)) if yes)
    first = int(np.searchsorted(rec.tacho, tp[0]))
    rec.tacho = rec.tacho[first::2]
    rec.notes.append(f"two tachometer pulses per revolution ({why}): every second pulse is "
                     f"used, {60.0 / (even + odd):.1f} rpm; the tachometer offset is "
                     "estimated from there")


def _every_other_repeats(t: np.ndarray, a: np.ndarray, tp: np.ndarray) -> bool:
    """Whether cycle k matches cycle k+2 and not cycle k+1 (each resampled to 128 points)."""
    grid = np.linspace(0.0, 1.0, 128, endpoint=False)
    cyc = np.array([np.interp(t0 + grid * (t1 - t0), t, a) for t0, t1 in itertools.pairwise(tp)])
    scale = float(np.sqrt(np.mean(cyc**2)))
    if cyc.shape[0] < 4 or scale == 0.0:
        return False

    def d(k: int) -> float:
        return float(np.sqrt(np.mean((cyc[k:] - cyc[:-k]) ** 2))) / scale

    return d(1) > 0.5 and d(2) < 0.25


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
