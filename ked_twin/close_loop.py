"""close_loop: from recordings to the effects the model lacks, fitted, error before and after.

    close_loop BAG [BAG ...] --json REPORT.json [--machine YAML] [--accel-topic T]
               [--tacho-topic T] [--no-figures]

Reads the recordings (speeds and cycles from the tachometer only), fits one machine to all of
them (analysis.pipeline) and writes the JSON report of INTERFACE.md (schema 2). Beside
REPORT.json it writes REPORT.machine.yaml (the machine plus the effects found: the sim loads it
with `-p machine_config:=...`, and `--machine` starts the next analysis from it) and REPORT_*.png
figures. Progress goes to stderr, a summary to stdout. Unusable input: one line, exit 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .analysis.recording import ACCEL_TOPIC, TACHO_TOPIC, InputError, RecordingError, read_recording
from .model.machine import ConfigError, Machine, load_machine


def run(bags: list[str], m: Machine, out: Path, figures: bool = True,
        accel_topic: str = ACCEL_TOPIC, tacho_topic: str = TACHO_TOPIC) -> dict:
    """close_loop on bags: report JSON, augmented machine and figures beside `out`."""
    def say(line: str) -> None:  # progress of a long read, on stderr as the analysis's
        print(line, file=sys.stderr, flush=True)

    recs = [(read_recording(b, accel_topic, tacho_topic, progress=say), b) for b in bags]
    from .analysis import report as rep  # scipy and the kernels: after the input is read (2 s)

    a, report, line = rep.analyse_recordings(recs, m)
    rep.write_json(out, report)
    rep.write_augmented(out.with_name(out.stem + ".machine.yaml"), m, a)
    if figures:
        rep.write_figures(out.with_name(out.stem), a)
    print(rep.summary(report, line))
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="close_loop", description=__doc__.splitlines()[0])
    ap.add_argument("bags", nargs="+", metavar="BAG",
                    help="rosbag2 directory (mcap or sqlite3), or one .mcap or .db3 file")
    ap.add_argument("--json", required=True, help="where to write the report")
    ap.add_argument("--machine", help="machine YAML (default: the nominal machine; a "
                    "REPORT.machine.yaml continues from what an earlier run found)")
    ap.add_argument("--accel-topic", default=ACCEL_TOPIC, help=f"default {ACCEL_TOPIC}")
    ap.add_argument("--tacho-topic", default=TACHO_TOPIC, help=f"default {TACHO_TOPIC}")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    a = ap.parse_args(argv)
    out = Path(a.json)
    try:
        if not out.parent.is_dir():
            raise InputError(f"{out.parent}: no such directory for the report")
        m = load_machine(a.machine)
        run(a.bags, m, out, figures=not a.no_figures, accel_topic=a.accel_topic,
            tacho_topic=a.tacho_topic)
    except (RecordingError, InputError, ConfigError) as e:
        print(f"close_loop: {e}", file=sys.stderr)
        return 2
    return 0


def _entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    _entry()
