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


def clear(where: Path) -> None:
    shutil.rmtree(where, ignore_errors=True)
