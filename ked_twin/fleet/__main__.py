"""python -m ked_twin.fleet ARCHIVE --out DIR [--scheduler tcp://host:8786] [--workers N]"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __doc__ as DOC  # noqa: N812
from . import default_workers, run


def main(argv: list[str] | None = None) -> int:
    """The fleet command line; exit 0 once every recording has its row (a failed recording is
    a row with its error), 2 when the archive or the output directory cannot be used."""
    ap = argparse.ArgumentParser(prog="python -m ked_twin.fleet",
                                 description=(DOC or "").splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join((DOC or "").splitlines()[3:]))
    ap.add_argument("archive", type=Path, help="ARCHIVE/<machine>/<date>/<recording>")
    ap.add_argument("--out", type=Path, required=True,
                    help="output directory: results/ (the cache), fleet.parquet, fleet.csv, "
                    "index.html")
    ap.add_argument("--scheduler", help="address of an existing dask scheduler "
                    "(tcp://host:8786); its workers must import ked_twin and read ARCHIVE at "
                    "the same path. Default: a local cluster")
    ap.add_argument("--workers", type=int, default=None,
                    help=f"local worker processes, one thread each (default "
                    f"{default_workers()}: one per two cores)")
    ap.add_argument("--no-figures", action="store_true", help="skip each recording's figures")
    ap.add_argument("--force", action="store_true",
                    help="analyse every recording again (ignore the cache)")
    ap.add_argument("--screenshot", action="store_true",
                    help="also take a headless Chromium screenshot of the page: DIR/index.png")
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        ap.error("--workers must be >= 1")
    if a.scheduler and a.workers is not None:
        print("fleet: --workers is ignored with --scheduler", file=sys.stderr)
    if not a.archive.is_dir():
        print(f"fleet: {a.archive}: no such archive directory", file=sys.stderr)
        return 2
    try:
        a.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"fleet: cannot create {a.out}: {e}", file=sys.stderr)
        return 2
    fr = run(a.archive, a.out, scheduler=a.scheduler, workers=a.workers,
             figures=not a.no_figures, force=a.force)
    if a.screenshot:
        from .page import screenshot

        print(f"fleet: screenshot {screenshot(fr.outputs['html'], a.out / 'index.png')}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
