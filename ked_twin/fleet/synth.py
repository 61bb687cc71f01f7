"""Archives made by the plant (ked_twin.plant), for the fleet's tests and benchmark."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Planned:
    """One recording to make: where, at which speed, with which plant effects; corrupt: random
    bytes as a bare .mcap file instead."""

    machine: str
    date: str
    name: str
    rpm: float = 250.0
    effects: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    corrupt: bool = False


def write_archive(root: Path, plan: list[Planned], seed: int, cycles: int = 6,
                  noise_rel: float = 0.003) -> list[Path]:
    """Write every planned recording under root/<machine>/<date>/ (rosbag2 mcap directories;
    the corrupt ones bare files of random bytes), each from its own seed drawn from `seed`."""
    from ..plant.bagio import write_bag
    from ..plant.plant import PlantConfig, simulate

    rng = np.random.default_rng(seed)
    out = []
    for p in plan:
        d = Path(root) / p.machine / p.date
        d.mkdir(parents=True, exist_ok=True)
        s = int(rng.integers(0, 2**31))
        if p.corrupt:
            f = d / f"{p.name}.mcap"
            f.write_bytes(np.random.default_rng(s).bytes(4096))
            out.append(f)
            continue
        rec = simulate(PlantConfig(rpm=p.rpm, cycles=cycles, noise_rel=noise_rel, seed=s),
                       list(p.effects))
        out.append(write_bag(rec, d / p.name))
    return out
