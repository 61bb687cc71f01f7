"""A corpus of broken recordings, made by code from seeds (nothing large is committed)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from ked_twin.analysis.recording import Recording
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate

_CACHE: dict[int, Recording] = {}


def good(seed: int = 1) -> Recording:
    if seed not in _CACHE:
        _CACHE[seed] = simulate(PlantConfig(rpm=300.0, cycles=6, fs=2500.0, seed=seed))
    r = _CACHE[seed]
    return Recording(r.t.copy(), r.a_t.copy(), r.tacho.copy(), r.source)


def good_at(rpm: float, cycles: int, seed: int = 1, fs: float = 2500.0) -> Recording:
    """A sound recording of the nominal plant at another speed (cached like good)."""
    key = hash((rpm, cycles, seed, fs))
    if key not in _CACHE:
        _CACHE[key] = simulate(PlantConfig(rpm=rpm, cycles=cycles, fs=fs, seed=seed))
    r = _CACHE[key]
    return Recording(r.t.copy(), r.a_t.copy(), r.tacho.copy(), r.source)


def _storage_file(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))


def make(case: str, where: Path, seed: int = 1) -> Path:
    """Write the broken recording `case` at where/case; return its path."""
    bag = where / case
    rng = np.random.default_rng(seed)
    rec = good(seed)
    storage = "sqlite3" if case.endswith("_sqlite") else "mcap"
    if case == "missing":
        return bag
    if case == "empty_dir":
        bag.mkdir()
        return bag
    if case.startswith("random_bytes"):
        bag.mkdir()
        (bag / "metadata.yaml").write_bytes(rng.bytes(300))
        (bag / ("x_0.db3" if storage == "sqlite3" else "x_0.mcap")).write_bytes(rng.bytes(5000))
        return bag
    if case == "malformed_messages":
        return _malformed(rec, bag, rng)
    if case in FIELD:
        return FIELD[case](bag, rng, seed)
    if case in ("no_accel", "wrong_type"):
        return _odd_topics(rec, bag, accel_as_float64=case == "wrong_type")
    if case.startswith("no_storage"):
        write_bag(rec, bag, storage)
        _storage_file(bag).unlink()
        return bag
    if case.startswith("truncated"):
        write_bag(rec, bag, storage)
        f = _storage_file(bag)
        data = f.read_bytes()
        frac = {"truncated_10": 0.1, "truncated_50": 0.5, "truncated_90": 0.9}
        f.write_bytes(data[: int(len(data) * frac[case.replace("_sqlite", "")])])
        return bag
    if case == "no_tacho":
        rec.tacho = rec.tacho[:0]
    elif case == "nan_samples":
        idx = rng.choice(rec.t.size, 40, replace=False)
        rec.a_t[idx[:20]] = np.nan
        rec.a_t[idx[20:]] = 1e9
    elif case == "stamps_backwards":
        i = rec.t.size // 2
        rec.t[i:i + 50] = rec.t[i:i + 50][::-1]
    elif case == "duplicated_stamps":
        rec.t[100:200] = rec.t[100]
    elif case == "missing_pulse":
        rec.tacho = np.delete(rec.tacho, 2)
    elif case == "extra_pulse":
        rec.tacho = np.sort(np.append(rec.tacho, 0.5 * (rec.tacho[1] + rec.tacho[2])))
    elif case == "tacho_jitter":
        rec.tacho = rec.tacho + rng.normal(0.0, 2e-4, rec.tacho.size)
    elif case == "daq_rate_change":
        half = rec.t.size // 2
        keep = np.concatenate([np.ones(half, bool), np.arange(rec.t.size - half) % 2 == 0])
        rec.t, rec.a_t = rec.t[keep], rec.a_t[keep]
    elif case == "speed_change":
        # the machine steps to 330 rpm at a tachometer pulse: each part is a steady state
        later = simulate(PlantConfig(rpm=330.0, cycles=5, fs=2500.0, seed=seed + 1))
        a_end, b_start = rec.tacho[-1], later.tacho[0]
        keep_a, keep_b = rec.t < a_end, later.t >= b_start
        shift = a_end - b_start
        rec = Recording(np.concatenate([rec.t[keep_a], later.t[keep_b] + shift]),
                        np.concatenate([rec.a_t[keep_a], later.a_t[keep_b]]),
                        np.concatenate([rec.tacho, later.tacho[1:] + shift]), rec.source)
    elif case == "gap":
        drop = (rec.t > rec.tacho[2] + 0.05) & (rec.t < rec.tacho[2] + 0.08)  # 30 ms lost
        rec.t, rec.a_t = rec.t[~drop], rec.a_t[~drop]
    elif case == "dead_sensor":
        rec.a_t = rng.normal(0.0, 0.5, rec.t.size)  # noise only: a cable off, or a dead sensor
    elif case == "wrong_units":
        rec.a_t = rec.a_t / 9.81  # a DAQ set up in g, not m/s^2
    elif case == "only_dwell":
        # 16 ms of the dwell before a cycle start (a_t ~ 0 at 300 rpm), one pulse: no cycle
        t0 = rec.tacho[1] - 0.018
        keep = (rec.t > t0) & (rec.t < t0 + 0.016)
        rec.t, rec.a_t = rec.t[keep], rec.a_t[keep]
        rec.tacho = rec.tacho[1:2]
    elif case == "too_short":
        keep = rec.t < rec.tacho[1] + 0.01
        rec.t, rec.a_t = rec.t[keep], rec.a_t[keep]
        rec.tacho = rec.tacho[:2]
    else:
        raise ValueError(case)
    write_bag(rec, bag, storage, keep_order=case == "stamps_backwards")
    return bag


def _odd_topics(rec: Recording, bag: Path, accel_as_float64: bool) -> Path:
    """The tachometer as it should be, and /rocker/accel absent or a std_msgs/msg/Float64."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Float64 as Float64

    from ked_twin.plant.bagio import tacho_cdr

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ct = w.add_connection("/camshaft/tacho", "sensor_msgs/msg/TimeReference", typestore=ts)
        ca = (w.add_connection("/rocker/accel", "std_msgs/msg/Float64", typestore=ts)
              if accel_as_float64 else None)
        events = sorted([(t, 1, 0.0) for t in rec.tacho]
                        + ([(t, 0, a) for t, a in zip(rec.t, rec.a_t, strict=True)]
                           if ca is not None else []))
        for t, kind, a in events:
            if kind == 1:
                w.write(ct, round(t * 1e9), tacho_cdr(ts, t, t))
            else:
                w.write(ca, round(t * 1e9), bytes(ts.serialize_cdr(Float64(data=float(a)),
                                                                  "std_msgs/msg/Float64")))
    return bag


def _malformed(rec: Recording, bag: Path, rng: np.random.Generator) -> Path:
    """A sound bag with about one /rocker/accel message in 50 random bytes (a bad DAQ driver)."""
    from rosbags.rosbag2 import Reader, Writer

    sound = bag.with_name(bag.name + "_sound")
    write_bag(rec, sound)
    with Reader(sound) as r, Writer(bag, version=9) as w:
        out = {c.id: w.add_connection(c.topic, c.msgtype, typestore=None, msgdef=c.msgdef.data,
                                      rihs01=c.digest) for c in r.connections}
        for k, (c, ts, raw) in enumerate(r.messages()):
            if c.topic == "/rocker/accel" and k % 50 == 7:
                raw = rng.bytes(int(rng.integers(0, 200)))
            w.write(out[c.id], ts, raw)
    shutil.rmtree(sound)
    return bag


def write_field(rec: Recording, bag: Path, storage: str = "mcap", *,
                accel_stamps: np.ndarray | None = None, tacho_refs: np.ndarray | None = None,
                axis: int = 0, channels: int = 1,
                extra: tuple[tuple[str, str, str | None, bytes], ...] = ()) -> Path:
    """rec as a field recorder writes it: log time = the true instant of each message, while
    the messages' own stamps may say otherwise (accel_stamps: each Imu's header.stamp;
    tacho_refs: each TimeReference's time_ref and stamp). axis: the component of
    linear_acceleration that carries a_t (0 x, 1 y). channels: /rocker/accel split over this
    many connections (consecutive blocks of samples). extra: (topic, type, msgdef or None for
    the Jazzy typestore's, raw message) written once a second beside them (a vendor's topic)."""
    import struct

    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ked_twin.plant.bagio import _split, imu_template, tacho_cdr

    ts = get_typestore(Stores.ROS2_JAZZY)
    stamps = rec.t if accel_stamps is None else accel_stamps
    refs = rec.tacho if tacho_refs is None else tacho_refs
    tpl, off = imu_template(ts)
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]

    def qos(depth: int) -> Qos:  # connections on one topic differ only in their QoS
        z = QosTime(sec=0, nsec=0)
        return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE,
                          QosDurability.VOLATILE, z, z, QosLiveliness.AUTOMATIC, z, False)

    with Writer(bag, version=9, storage_plugin=plugin) as w:
        cas = [w.add_connection("/rocker/accel", "sensor_msgs/msg/Imu", typestore=ts,
                                offered_qos_profiles=[qos(10 + k)]) for k in range(channels)]
        ct = w.add_connection("/camshaft/tacho", "sensor_msgs/msg/TimeReference", typestore=ts)
        cx = [(w.add_connection(topic, typ, typestore=ts) if d is None else
               w.add_connection(topic, typ, msgdef=d, rihs01="RIHS01_" + "ab" * 32), raw)
              for topic, typ, d, raw in extra]
        block = -(-rec.t.size // channels)
        events = sorted([(t, 0, i) for i, t in enumerate(rec.t)]
                        + [(t, 1, i) for i, t in enumerate(rec.tacho)]
                        + [(t, 2, k) for t in np.arange(rec.t[0], rec.t[-1], 1.0)
                           for k in range(len(cx))])
        for lt, kind, i in events:
            ns = round(lt * 1e9)
            if kind == 0:
                struct.pack_into("<iI", tpl, 4, *_split(float(stamps[i])))
                struct.pack_into("<ddd", tpl, off, 0.0, 0.0, 0.0)
                struct.pack_into("<d", tpl, off + 8 * axis, float(rec.a_t[i]))
                w.write(cas[i // block], ns, bytes(tpl))
            elif kind == 1:
                w.write(ct, ns, tacho_cdr(ts, float(refs[i]), float(refs[i])))
            else:
                w.write(cx[i][0], ns, cx[i][1])
    return bag


VENDOR_DEF = "float64 temperature\nstring label\n"


def _vendor(defined: bool):
    """Two vendor topics beside ours: one's definition in the bag, or, as rosbag2 records a
    type it has no definition for, an mcap schema of encoding 'unknown' and no data."""
    def make(bag: Path, rng: np.random.Generator, seed: int) -> Path:
        import struct

        raw = rng.bytes(24)  # whatever it holds, nothing here can tell
        write_field(good(seed), bag, extra=(
            ("/acme/spindle_status", "acme_msgs/msg/SpindleStatus",
             VENDOR_DEF if defined else "", raw),
            ("/rosout_agg", "acme_msgs/msg/Log", "", raw)))
        if not defined:  # rosbags writes 'ros2msg': the same 7 bytes, so no length changes
            f = _storage_file(bag)
            data = f.read_bytes()
            for name in (b"acme_msgs/msg/SpindleStatus", b"acme_msgs/msg/Log"):
                head = struct.pack("<I", len(name)) + name + struct.pack("<I", 7)
                assert head + b"ros2msg" in data
                data = data.replace(head + b"ros2msg", head + b"unknown")
            f.write_bytes(data)
        return bag
    return make


def _record_all(bag: Path, rng: np.random.Generator, seed: int) -> Path:
    """What `ros2 bag record -a` adds: the ROS graph's own topics, all of known types."""
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.stores.ros2_jazzy import (
        builtin_interfaces__msg__Time as Time,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        diagnostic_msgs__msg__DiagnosticArray as DiagnosticArray,
    )
    from rosbags.typesys.stores.ros2_jazzy import (
        std_msgs__msg__Header as Header,
    )

    ts = get_typestore(Stores.ROS2_JAZZY)
    diag = bytes(ts.serialize_cdr(DiagnosticArray(
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""), status=[]),
        "diagnostic_msgs/msg/DiagnosticArray"))
    return write_field(good(seed), bag, extra=(
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", None, diag),))


def _bare_mcap_two_channels(bag: Path, rng: np.random.Generator, seed: int) -> Path:
    """`mcap merge` of two recordings: one .mcap file, no metadata.yaml, two channels on
    /rocker/accel (the samples' first half on one, the second half on the other)."""
    d = write_field(good(seed), bag.with_name(bag.name + "_dir"), channels=2)
    f = bag.with_suffix(".mcap")
    _storage_file(d).rename(f)
    shutil.rmtree(d)
    return f


def _zero_stamps(bag: Path, rng: np.random.Generator, seed: int) -> Path:
    rec = good(seed)
    return write_field(rec, bag, accel_stamps=np.zeros(rec.t.size))


def _tacho_clock(kind: str):
    def make(bag: Path, rng: np.random.Generator, seed: int) -> Path:
        rec = good(seed)
        if kind == "zero":
            return write_field(rec, bag, tacho_refs=np.zeros(rec.tacho.size))
        if kind == "boot":  # a counter since the tachometer's controller booted
            return write_field(rec, bag, tacho_refs=rec.tacho - rec.t[0] + 73.25)
        # the DAQ stamps its samples since its own boot, the tachometer on the wall clock:
        # log time would overlap the tachometer, but not the samples' stamps
        return write_field(rec, bag, accel_stamps=rec.t - rec.t[0] + 41.5)
    return make


def _inverted(bag: Path, rng: np.random.Generator, seed: int) -> Path:
    rec = good(seed)
    rec.a_t = -rec.a_t
    return write_field(rec, bag)


def _signal_on_y(bag: Path, rng: np.random.Generator, seed: int) -> Path:
    return write_field(good(seed), bag, axis=1)


def _two_pulses(second_at: float, rpm: float, second_first: bool = False):
    """A tachometer with two marks on its disc: the second at `second_at` of a revolution
    (second_first: the recording's first pulse is that second mark's)."""
    def make(bag: Path, rng: np.random.Generator, seed: int) -> Path:
        rec = good_at(rpm, 6, seed)
        mid = rec.tacho[:-1] + second_at * np.diff(rec.tacho)
        rec.tacho = np.sort(np.concatenate([rec.tacho[int(second_first):], mid]))
        return write_field(rec, bag)
    return make


def _no_metadata(storage: str):
    def make(bag: Path, rng: np.random.Generator, seed: int) -> Path:
        write_bag(good(seed), bag, storage)  # a recorder killed before it wrote metadata.yaml
        (bag / "metadata.yaml").unlink()
        return bag
    return make


FIELD = {"vendor_no_definition": _vendor(False), "vendor_with_definition": _vendor(True),
         "record_all": _record_all, "bare_mcap_two_channels": _bare_mcap_two_channels,
         "zero_stamps": _zero_stamps, "tacho_zero": _tacho_clock("zero"),
         "tacho_boot_clock": _tacho_clock("boot"), "accel_boot_clock": _tacho_clock("accel"),
         "inverted": _inverted, "signal_on_y": _signal_on_y,
         "two_pulses_half": _two_pulses(0.5, 400.0), "two_pulses_uneven": _two_pulses(0.37, 300.0),
         "two_pulses_second_first": _two_pulses(0.37, 300.0, second_first=True),
         "no_metadata": _no_metadata("mcap"), "no_metadata_sqlite": _no_metadata("sqlite3")}


def clear(where: Path) -> None:
    shutil.rmtree(where, ignore_errors=True)
