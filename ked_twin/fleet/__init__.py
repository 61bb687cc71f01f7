"""Fleet analysis: close_loop's analysis on every recording of an archive, on dask.distributed.

    python -m ked_twin.fleet ARCHIVE --out DIR [--scheduler tcp://host:8786] [--workers N]

ARCHIVE/<machine>/<date>/<recording>: a recording is a rosbag2 directory (metadata.yaml) or a
bare .mcap / .db3 file. Each is analysed as close_loop does (`read_recording` +
`report.analyse_recordings` on the nominal machine), one dask task each; results are cached as
JSON under DIR/results, keyed by a content hash of the recording's files, so a re-run analyses
only what is new. A recording that fails is a row with its error. DIR gets fleet.parquet,
fleet.csv and index.html (page.py).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SCHEMA = "ked_twin.fleet/1"
STORAGE_SUFFIXES = (".mcap", ".db3")
#: errors that say the recording itself cannot be analysed: the same bytes fail the same way,
#: so they are cached; anything else (a bug, a worker that died) is tried again next run
INPUT_ERRORS = ("RecordingError", "InputError", "ConfigError")


@dataclass(frozen=True)
class Entry:
    """One recording of the archive: where it is and what the layout says it is."""

    path: Path          # absolute
    rel: str            # relative to the archive, posix
    machine: str
    date: str
    recording: str


@dataclass
class FleetRun:
    """What one fleet run did: every row, and how many were analysed, skipped, failed."""

    rows: list[dict[str, Any]]
    analysed: int
    skipped: int
    failed: int
    wall_s: float
    task_s: float                  # sum of the analysed tasks' own seconds
    outputs: dict[str, Path] = field(default_factory=dict)


def discover(archive: Path) -> list[Entry]:
    """Every recording under archive, sorted: a directory holding metadata.yaml (not entered),
    or a file ending .mcap / .db3 outside such a directory. Symlinks are not followed."""
    archive = Path(archive).resolve()
    if not archive.is_dir():
        raise FileNotFoundError(f"{archive}: no such archive directory")
    found: list[Path] = []

    def walk(d: Path) -> None:
        for p in sorted(d.iterdir()):
            if p.is_symlink():
                continue
            if p.is_dir():
                if (p / "metadata.yaml").is_file():
                    found.append(p)
                else:
                    walk(p)
            elif p.is_file() and p.suffix in STORAGE_SUFFIXES:
                found.append(p)

    walk(archive)
    out = []
    for p in found:
        parts = p.relative_to(archive).parts
        machine = parts[0] if len(parts) > 1 else ""
        date = parts[1] if len(parts) > 2 else ""
        out.append(Entry(p, "/".join(parts), machine, date, "/".join(parts[2:] or parts[-1:])))
    return out


def _files(path: Path) -> Iterator[Path]:
    if path.is_file():
        yield path
    else:
        yield from sorted(q for q in path.rglob("*") if q.is_file() and not q.is_symlink())


def content_hash(path: Path) -> str:
    """sha256 of a recording's bytes (a directory: each file's relative name, size and bytes,
    in sorted order): the cache key, the same wherever the recording is moved or copied."""
    h = hashlib.sha256()
    for f in _files(path):
        if path.is_dir():
            h.update(f.relative_to(path).as_posix().encode() + b"\0")
        h.update(str(f.stat().st_size).encode() + b"\0")
        with f.open("rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
    return h.hexdigest()[:32]


def analyse_path(path: str, figures: bool = True) -> dict[str, Any]:
    """The dask task: close_loop's analysis of one recording on the nominal machine.

    Never raises: a failure is {"ok": False, "error": ...}. Figures come back as PNG bytes
    (the worker need not share the client's filesystem for its outputs)."""
    t0 = time.perf_counter()
    log: list[str] = []
    out: dict[str, Any] = {"schema": SCHEMA, "source": path, "ok": False, "error": None,
                           "error_kind": None, "report": None, "figures": {},
                           "worker_pid": os.getpid()}
    try:
        from ..analysis import report as rep
        from ..analysis.recording import read_recording
        from ..model.machine import nominal

        rec = read_recording(path, progress=log.append)
        a, report, line = rep.analyse_recordings([(rec, path)], nominal(), log.append)
        report["summary"] = rep.summary(report, line)
        out["report"] = report
        if figures:
            with tempfile.TemporaryDirectory(prefix="ked_fleet_") as tmp:
                for f in rep.write_figures(Path(tmp) / "fig", a):
                    out["figures"][f.name.removeprefix("fig_")] = f.read_bytes()
        out["ok"] = True
    except Exception as e:  # every failure is a row, never the end of the run
        out["error"] = f"{type(e).__name__}: {e}".splitlines()[0][:500]
        out["error_kind"] = type(e).__name__
        if type(e).__name__ not in INPUT_ERRORS:
            out["traceback"] = traceback.format_exc()[-4000:]
    out["log"] = log[-20:]
    out["seconds"] = round(time.perf_counter() - t0, 3)
    return out


def _cache_path(out: Path, key: str) -> Path:
    return out / "results" / f"{key}.json"


def load_cached(out: Path, key: str) -> dict[str, Any] | None:
    """The cached result of key under out, or None (absent, unreadable or of another schema)."""
    p = _cache_path(out, key)
    try:
        r = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    return r if isinstance(r, dict) and r.get("schema") == SCHEMA else None


def _store(out: Path, key: str, r: dict[str, Any]) -> dict[str, Any]:
    """Write figures and, when the result is worth keeping, its JSON; returns it without the
    figure bytes (their file names instead)."""
    res = out / "results"
    res.mkdir(parents=True, exist_ok=True)
    figs = []
    for name, data in sorted((r.pop("figures", None) or {}).items()):
        f = res / f"{key}_{name}"
        f.write_bytes(data)
        figs.append(f.name)
    r["figures"] = figs
    r["key"] = key
    r["cached"] = r["ok"] or r.get("error_kind") in INPUT_ERRORS
    if r["cached"]:
        tmp = _cache_path(out, key).with_suffix(".tmp")
        from ..analysis.report import to_json

        tmp.write_text(to_json(r, indent=1) + "\n")  # linked from the page: strict JSON
        tmp.replace(_cache_path(out, key))
    return r


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _local_client(workers: int):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def default_workers() -> int:
    """Local workers by default: one per two cores (each analysis runs two threads)."""
    return max(1, (os.cpu_count() or 1) // 2)


def run(archive: Path, out: Path, scheduler: str | None = None, workers: int | None = None,
        figures: bool = True, force: bool = False, client: Any = None,
        progress: Callable[[str], None] | None = _say, write: bool = True) -> FleetRun:
    """Analyse every recording under archive not yet cached under out; write the table and
    page. client: an existing dask Client (else one to `scheduler`, else a LocalCluster of
    `workers` processes, one thread each)."""
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    out = Path(out)
    (out / "results").mkdir(parents=True, exist_ok=True)
    entries = discover(Path(archive))
    keys = {e.rel: content_hash(e.path) for e in entries}
    results: dict[str, dict[str, Any]] = {}
    if not force:
        for k in set(keys.values()):
            if (c := load_cached(out, k)) is not None:
                results[k] = c
    cached_keys = set(results)
    todo: dict[str, Entry] = {}
    for e in entries:
        if keys[e.rel] not in results:
            todo.setdefault(keys[e.rel], e)
    skipped = sum(keys[e.rel] in cached_keys for e in entries)
    say(f"fleet: {len(entries)} recordings under {archive}: {skipped} already analysed "
        f"(skipped), {len(todo)} to analyse")
    task_s = 0.0
    if todo:
        own = None
        if client is None:
            from distributed import Client

            if scheduler:
                client = Client(scheduler)
            else:
                client, own = _local_client(workers or default_workers())
            owned_client = client
        else:
            owned_client = None
        try:
            task_s = _submit_all(client, todo, out, figures, results, say)
        finally:
            if owned_client is not None:
                owned_client.close()
            if own is not None:
                own.close()
    rows = [_row(e, keys[e.rel], results[keys[e.rel]], keys[e.rel] in cached_keys)
            for e in entries]
    failed = sum(r["status"] != "ok" for r in rows)
    fr = FleetRun(rows, analysed=len(todo), skipped=skipped, failed=failed,
                  wall_s=time.perf_counter() - t0, task_s=task_s)
    if write:
        from .page import write_outputs

        fr.outputs = write_outputs(out, rows, str(archive), fr)
    say(f"fleet: done in {fr.wall_s:.1f} s: {fr.analysed} analysed, {fr.skipped} skipped, "
        f"{fr.failed} failed; {out / 'index.html'}")
    return fr


def _submit_all(client: Any, todo: dict[str, Entry], out: Path, figures: bool,
                results: dict[str, dict[str, Any]], say: Callable[[str], None]) -> float:
    from distributed import as_completed

    futs = {client.submit(analyse_path, str(e.path), figures, pure=False,
                          key=f"ked_fleet-{k}-{time.time_ns()}"): k for k, e in todo.items()}
    n, total = len(futs), 0.0
    for i, fut in enumerate(as_completed(futs), 1):
        k = futs[fut]
        try:
            r = fut.result()
        except Exception as e:  # the worker died, or the task could not run
            r = {"schema": SCHEMA, "source": str(todo[k].path), "ok": False,
                 "error": f"{type(e).__name__}: {e}".splitlines()[0][:500],
                 "error_kind": type(e).__name__, "report": None, "seconds": None}
        r = _store(out, k, r)
        results[k] = r
        total += r.get("seconds") or 0.0
        what = _effects_text(r["report"]) if r["ok"] else r["error"]
        secs = f"{r['seconds']:.1f} s" if r.get("seconds") is not None else "-"
        say(f"fleet: [{i}/{n}] {todo[k].rel}  {secs}  {what}")
    return total


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _effects_text(report: dict[str, Any] | None) -> str:
    if not report:
        return ""
    effs = report.get("effects") or []
    if not effs:
        return "none"
    parts = []
    for e in effs:
        u = e.get("uncertainty") or {}
        ps = ", ".join(f"{p}={_fmt(v)}" + (f"±{_fmt(u[p])}" if u.get(p) is not None else "")
                       for p, v in e["parameters"].items())
        parts.append(f"{e['name']}({ps})")
    return "; ".join(parts)


def _nrmse(err: Any) -> float | None:
    return float(err["nrmse"]) if isinstance(err, dict) and err.get("nrmse") is not None \
        else None


def _row(e: Entry, key: str, r: dict[str, Any], cached: bool) -> dict[str, Any]:
    rep = r.get("report") or {}
    effs = rep.get("effects") or []
    row: dict[str, Any] = {
        "machine": e.machine, "date": e.date, "recording": e.recording, "path": e.rel,
        "key": key, "status": "ok" if r.get("ok") else "failed",
        "speed_rpm": rep.get("speed_rpm"),
        "effect_names": ";".join(x["name"] for x in effs),
        "effects": _effects_text(rep) if r.get("ok") else "",
        "effects_json": json.dumps(effs) if r.get("ok") else "",
        "error_before": _nrmse(rep.get("error_before")),
        "error_after": _nrmse(rep.get("error_after")),
        "seconds": r.get("seconds"), "error": r.get("error") or "",
        "from_cache": cached, "report": f"results/{key}.json" if r.get("cached") else "",
        "figures": ";".join(f"results/{f}" for f in r.get("figures") or []),
    }
    for x in effs:
        u = x.get("uncertainty") or {}
        for p, v in x["parameters"].items():
            row[f"{x['name']}.{p}"] = float(v)
            row[f"{x['name']}.{p}.u"] = None if u.get(p) is None else float(u[p])
    return row
