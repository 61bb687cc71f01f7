"""close_loop on every labelled recording of ../shared/recordings, scored against its key.

    .venv/bin/python scripts/shared_recordings.py [--recordings DIR] [--only S01,S02]

Prints a markdown table (the README's) and exits 1 when a recording fails. "off the key,
uncertainties": the parameter furthest off the key, in its reported standard uncertainties
(how well they cover the truth; not part of the pass).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ked_twin.analysis.recording import read_recording
from ked_twin.analysis.report import analyse_recordings
from ked_twin.analysis.scoring import score
from ked_twin.model.machine import nominal

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "recordings"


def _fmt_effects(effs: list[dict]) -> str:
    if not effs:
        return "none"
    return "; ".join(e["name"] + " (" + ", ".join(f"{k} {v:.4g}" for k, v in
                                                  e["parameters"].items()) + ")" for e in effs)


def _fmt_off(z: float) -> str:
    return "-" if math.isnan(z) else f"{z:.1f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", default=str(DEFAULT))
    ap.add_argument("--only", default="")
    a = ap.parse_args()
    root = Path(a.recordings)
    if not (root / "key.json").is_file():
        print(f"no labelled recordings at {root} (key.json missing)", file=sys.stderr)
        return 2
    key = json.loads((root / "key.json").read_text())["cases"]
    only = set(filter(None, a.only.split(",")))
    m = nominal()
    print("| recording | speed rpm | recorded | found | NRMSE before -> after | "
          "named | parameters | error | off the key, uncertainties | seconds |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    fails = 0
    for name in sorted(key):
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        _, r, _ = analyse_recordings([(read_recording(root / name), name)], m,
                                     progress=lambda _s: None)
        v = score(r, key[name], m)
        fails += not v["pass"]
        speeds = ", ".join(f"{s:.0f}" for s in r["speeds_rpm"])
        mark = {True: "yes", False: "**no**"}
        print(f"| {name} | {speeds} | {_fmt_effects(key[name]['effects'])} | "
              f"{_fmt_effects(r['effects'])} | {v['error_before']:.3f} -> {v['error_after']:.3f}"
              f" | {mark[v['named']]} | {mark[v['parameters']]}"
              f"{' (' + ', '.join(v['details']) + ')' if v['details'] else ''} | "
              f"{mark[v['error']]} | {_fmt_off(v['worst_off_in_u'])} | "
              f"{time.perf_counter() - t0:.1f} |", flush=True)
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
