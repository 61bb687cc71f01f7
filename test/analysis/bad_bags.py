"""A corpus of broken recordings, made by code from seeds (nothing large is committed)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from ked_twin.analysis.recording import Recording
from ked_twin.model.machine import nominal
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate

_CACHE: dict[int, Recording] = {}


def good(seed: int = 1) -> Recording:
    if seed not in _CACHE:
        _CACHE[seed] = simulate(nominal(), PlantConfig(rpm=300.0, cycles=5, fs=2500.0,
                                                       seed=seed))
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
    if case == "random_bytes":
        bag.mkdir()
        (bag / "metadata.yaml").write_bytes(rng.bytes(300))
        (bag / "x_0.mcap").write_bytes(rng.bytes(5000))
        return bag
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
        later = simulate(nominal(), PlantConfig(rpm=330.0, cycles=5, fs=2500.0, seed=seed + 1))
        shift = rec.t[-1] + 1.0 / 2500.0 - later.t[0]
        rec = Recording(np.concatenate([rec.t, later.t + shift]),
                        np.concatenate([rec.a_t, later.a_t]),
                        np.concatenate([rec.tacho, later.tacho + shift]), rec.source)
    elif case == "too_short":
        keep = rec.t < rec.tacho[1] + 0.01
        rec.t, rec.a_t = rec.t[keep], rec.a_t[keep]
        rec.tacho = rec.tacho[:2]
    else:
        raise ValueError(case)
    write_bag(rec, bag, storage, keep_order=case == "stamps_backwards")
    return bag


def clear(where: Path) -> None:
    shutil.rmtree(where, ignore_errors=True)
