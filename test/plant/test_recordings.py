"""The plant against labelled recordings made by a third, independent implementation.

../shared/recordings beside the repository (never copied into it) holds rosbag2 recordings
and key.json, what each holds: speed, effects, sensor noise. For each recording (each part of
S07, two speeds with a pause between them) the measured cycles, cut at the tachometer pulses,
are averaged and compared with the plant's noise-free steady cycle at the key's speed and
effects. The measured samples sit at a different phase in every cycle, so the average is taken
of the residual: each sample minus the plant at that sample's phase of its cycle (phase from
the two pulses around it; the plant is evaluated at that very instant, no interpolation),
averaged over the cycles in bins of one sample interval; the mean
measured cycle is the plant plus that mean residual, and
NRMSE = rms(mean residual) / rms(mean measured cycle). Sensor noise alone leaves about
noise_std / sqrt(cycles) / rms of it.
"""

from __future__ import annotations

import functools
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from ked_twin.plant import plant

RECORDINGS = Path(__file__).resolve().parents[2].parent / "shared" / "recordings"
ACCEL, TACHO = "/rocker/accel", "/camshaft/tacho"
MODEL_TOL = 0.003   # NRMSE the plant may differ by beyond the noise (two integrators, tanh)


def _key() -> dict:
    return json.loads((RECORDINGS / "key.json").read_text())["cases"]


def _parts() -> list[tuple[str, int]]:
    if not (RECORDINGS / "key.json").is_file():
        return [("none", 0)]
    return [(name, i) for name, c in sorted(_key().items())
            for i in range(2 if "second_speed_rpm" in c else 1)]


pytestmark = pytest.mark.skipif(
    not (RECORDINGS / "key.json").is_file(),
    reason=f"no labelled recordings at {RECORDINGS} (../shared/recordings beside the repo)")


@functools.cache
def read(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sample stamps s, linear_acceleration.x m/s^2, pulse time_ref s) of one recording."""
    return read_bag(RECORDINGS / name)


def read_bag(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sample stamps s, linear_acceleration.x m/s^2, pulse time_ref s) of a rosbag2 dir."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    t, a, tacho = [], [], []
    with AnyReader([Path(path)], default_typestore=ts) as r:
        conns = [c for c in r.connections if c.topic in (ACCEL, TACHO)]
        for c, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, c.msgtype)
            if c.topic == ACCEL:
                t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
                a.append(msg.linear_acceleration.x)
            else:
                tacho.append(msg.time_ref.sec + 1e-9 * msg.time_ref.nanosec)
    t, a = np.array(t), np.array(a)
    o = np.argsort(t, kind="stable")
    return t[o], a[o], np.sort(np.array(tacho))


def split(t: np.ndarray, tacho: np.ndarray, gap_s: float = 0.2
          ) -> list[tuple[slice, np.ndarray]]:
    """The parts of a recording between pauses (no samples for > gap_s): samples, pulses."""
    cut = np.flatnonzero(np.diff(t) > gap_s) + 1
    edges = [0, *cut.tolist(), t.size]
    return [(slice(lo, hi), tacho[(tacho >= t[lo]) & (tacho <= t[hi - 1])])
            for lo, hi in itertools.pairwise(edges)]


def mean_cycle_error(t: np.ndarray, a: np.ndarray, tacho: np.ndarray, rpm: float,
                     effects: list, fs: float) -> tuple[float, float, int, plant.SteadyCycle]:
    """(NRMSE of the mean measured cycle against the plant's, its rms m/s^2, cycles, plant)."""
    T = 60.0 / rpm
    k = np.searchsorted(tacho, t, side="right") - 1
    ok = (k >= 0) & (k < tacho.size - 1)
    phase = (t[ok] - tacho[k[ok]]) / (tacho[k[ok] + 1] - tacho[k[ok]])
    sc = plant.steady_cycle(rpm, effects, t=phase * T)  # the plant at each sample's phase
    m = sc.a_t
    nb = round(T * fs)
    b = np.minimum((phase * nb).astype(int), nb - 1)
    cnt = np.maximum(np.bincount(b, minlength=nb), 1)
    res = np.bincount(b, a[ok] - m, minlength=nb) / cnt
    mean = np.bincount(b, m, minlength=nb) / cnt + res
    rms = float(np.sqrt(np.mean(mean**2)))
    return float(np.sqrt(np.mean(res**2))) / rms, rms, tacho.size - 1, sc


@pytest.mark.parametrize(("name", "part"), _parts(), ids=lambda x: str(x))
def test_plant_matches_the_recording(name, part):
    case = _key()[name]
    rpm = case["speed_rpm"] if part == 0 else case["second_speed_rpm"]
    t, a, tacho = read(name)
    pieces = split(t, tacho)
    assert len(pieces) == (2 if "second_speed_rpm" in case else 1)
    sl, pulses = pieces[part]
    nrmse, rms, cycles, sc = mean_cycle_error(t[sl], a[sl], pulses, rpm, case["effects"],
                                              case["fs_hz"])
    assert sc.converged, f"{name}: the plant found no steady cycle at {rpm} rpm"
    speed = 60.0 * cycles / (pulses[-1] - pulses[0])
    assert speed == pytest.approx(rpm, rel=1e-3)
    floor = case["noise_std"] / np.sqrt(cycles) / rms
    print(f"{name} part {part} {rpm:.0f} rpm: NRMSE {nrmse:.5f} (noise floor {floor:.5f}, "
          f"{cycles} cycles, plant warm-up {sc.warmup_cycles} cycles)")
    assert nrmse <= 2.0 * floor + MODEL_TOL, (
        f"{name} at {rpm} rpm: the plant's cycle is {nrmse:.4f} (NRMSE) from the recording's "
        f"mean, noise explains {floor:.4f}")
