"""The fleet's outputs: the table (Parquet, CSV), a trend plot per machine, index.html, and a
headless Chromium screenshot of the page (to know that it renders)."""

from __future__ import annotations

import hashlib
import html
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

FIXED = ("machine", "date", "recording", "path", "key", "status", "speed_rpm", "effect_names",
         "effects", "effects_json", "error_before", "error_after", "seconds", "error",
         "from_cache", "report", "figures")
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def write_table(out: Path, rows: list[dict[str, Any]]) -> tuple[Path, Path]:
    """fleet.parquet and fleet.csv: one row per recording; the fixed columns, then
    `<effect>.<parameter>` and `<effect>.<parameter>.u` for every parameter found."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    extra = sorted({k for r in rows for k in r if k not in FIXED})
    cols = list(FIXED) + extra
    types = {"speed_rpm": pa.float64(), "error_before": pa.float64(),
             "error_after": pa.float64(), "seconds": pa.float64(), "from_cache": pa.bool_()}
    arrays = [pa.array([r.get(c) for r in rows],
                       type=types.get(c, pa.float64() if c in extra else pa.string()))
              for c in cols]
    table = pa.Table.from_arrays(arrays, names=cols)
    pq.write_table(table, out / "fleet.parquet")
    pcsv.write_csv(table, out / "fleet.csv")
    return out / "fleet.parquet", out / "fleet.csv"


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_-]+", "_", name)[:40]
    return f"{s}_{hashlib.sha1(name.encode()).hexdigest()[:8]}"


def main_parameter(effect: str, params: dict[str, float]) -> str:
    """The parameter a trend shows: the effect's first magnitude (not an integer, not a
    phase) in model.effects.SPECS, else its first parameter."""
    from ..model.effects import SPECS

    spec = SPECS.get(effect)
    if spec is not None:
        for p in spec.params:
            if not p.integer and not p.angle and p.name in params:
                return p.name
    return next(iter(params))


def _unit(effect: str, param: str) -> str:
    from ..model.effects import SPECS

    spec = SPECS.get(effect)
    return next((p.unit for p in spec.params if p.name == param), "") if spec else ""


def trends(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[tuple[str, float, float]]]:
    """(effect, main parameter) -> [(date, value, uncertainty)] over one machine's rows."""
    out: dict[tuple[str, str], list[tuple[str, float, float]]] = {}
    for r in sorted(rows, key=lambda r: (r["date"], r["recording"])):
        for e in json.loads(r["effects_json"]) if r["effects_json"] else []:
            p = main_parameter(e["name"], e["parameters"])
            u = (e.get("uncertainty") or {}).get(p)
            out.setdefault((e["name"], p), []).append(
                (r["date"], float(e["parameters"][p]), float(u) if u is not None else 0.0))
    return out


def plot_machine(path: Path, machine: str, rows: list[dict[str, Any]]) -> Path:
    """A small PNG: each effect's main parameter over the dates (+- its uncertainty), and the
    error before / after; one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dates = sorted({r["date"] for r in rows})
    x = {d: i for i, d in enumerate(dates)}
    tr = trends(rows)
    panels = list(tr)[:3]
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(4.6, 1.35 * (len(panels) + 1) + 0.4),
                             sharex=True, squeeze=False)
    for ax, (name, p) in zip(axes[:, 0], panels, strict=False):
        pts = tr[(name, p)]
        ax.errorbar([x[d] for d, _, _ in pts], [v for _, v, _ in pts],
                    yerr=[u for _, _, u in pts], fmt="o-", ms=4, lw=1, capsize=2, color="C0")
        ax.set_ylabel(f"{p} [{_unit(name, p)}]", fontsize=7)
        ax.set_title(name, fontsize=8, loc="left")
    ax = axes[-1, 0]
    ok = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: r["date"])
    for col, c, lab in (("error_before", "C3", "before"), ("error_after", "C2", "after")):
        ax.plot([x[r["date"]] for r in ok], [r[col] for r in ok], "o-", ms=3, lw=1, color=c,
                label=lab)
    bad = [r for r in rows if r["status"] != "ok"]
    for r in bad:
        ax.axvline(x[r["date"]], color="0.6", ls=":", lw=1)
    ax.set_ylabel("NRMSE", fontsize=7)
    ax.set_title("error before / after" + (" (dotted: failed)" if bad else ""), fontsize=8,
                 loc="left")
    if ok:
        if all((r["error_before"] or 0) > 0 and (r["error_after"] or 0) > 0 for r in ok):
            ax.set_yscale("log")
        ax.legend(fontsize=6, loc="best")
    ax.set_xticks(range(len(dates)))
    ax.set_xticklabels(dates, fontsize=6, rotation=30 if len(dates) > 4 else 0)
    for a in axes[:, 0]:
        a.tick_params(labelsize=6)
        a.grid(alpha=0.3)
    fig.suptitle(machine, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


_CSS = """body{font-family:sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;width:100%}td,th{border:1px solid #ccc;padding:4px 6px;
vertical-align:top;font-size:13px}th{background:#eee;text-align:left}
.failed{color:#b00}.none{color:#777}ul{margin:0;padding-left:1.1em}img{display:block}
.small{font-size:11px;color:#555}"""


def _rec_item(r: dict[str, Any]) -> str:
    e = html.escape
    name = e(f"{r['date']}/{r['recording']}" if r["date"] else r["recording"])
    link = f'<a href="{e(r["report"])}">{name}</a>' if r["report"] else name
    figs = " ".join(f'<a class="small" href="{e(f)}">{e(Path(f).stem.split("_", 1)[-1])}</a>'
                    for f in r["figures"].split(";") if f)
    if r["status"] != "ok":
        return f'<li>{link}: <span class="failed">{e(r["error"])}</span></li>'
    what = e(r["effects"]) if r["effects"] != "none" else '<span class="none">no effect</span>'
    err = f'NRMSE {r["error_before"]:.3f} &rarr; {r["error_after"]:.3f}' \
        if r["error_before"] is not None and r["error_after"] is not None else ""
    speed = f'{r["speed_rpm"]:.0f} rpm, ' if r["speed_rpm"] is not None else ""
    return f'<li>{link}: {what} <span class="small">({speed}{err}) {figs}</span></li>'


def write_page(out: Path, rows: list[dict[str, Any]], archive: str, summary: str) -> Path:
    """index.html: one row per machine, the effects found, the trend plot, each recording
    linked to its report JSON and figures (all links relative to out)."""
    e = html.escape
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    machines: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        machines.setdefault(r["machine"], []).append(r)
    body = []
    for mname in sorted(machines):
        rs = sorted(machines[mname], key=lambda r: (r["date"], r["recording"]))
        png = plot_machine(plots / f"{_slug(mname)}.png", mname or "(no machine folder)", rs)
        found = sorted({n for r in rs for n in r["effect_names"].split(";") if n})
        nfail = sum(r["status"] != "ok" for r in rs)
        latest = next((r for r in reversed(rs) if r["status"] == "ok"), None)
        body.append(
            "<tr>"
            f"<td><b>{e(mname or '(none)')}</b><br><span class='small'>{len(rs)} recordings"
            + (f", <span class='failed'>{nfail} failed</span>" if nfail else "") + "</span></td>"
            f"<td>{e(', '.join(found)) if found else '<span class=none>none</span>'}"
            + (f"<br><span class='small'>latest ({e(latest['date'])}): "
               f"{e(latest['effects'])}</span>" if latest else "") + "</td>"
            f"<td><img src='plots/{e(png.name)}' alt='trend of {e(mname)}' width='414'></td>"
            f"<td><ul>{''.join(_rec_item(r) for r in rs)}</ul></td></tr>")
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>ked_twin fleet</title>
<style>{_CSS}</style></head><body>
<h1>ked_twin fleet analysis</h1>
<p>{e(archive)}<br>{e(summary)}<br><span class="small">generated {e(stamp)};
table: <a href="fleet.csv">fleet.csv</a>, <a href="fleet.parquet">fleet.parquet</a></span></p>
<table><tr><th>machine</th><th>effects found</th><th>trend over the dates</th>
<th>recordings (report JSON, figures)</th></tr>
{chr(10).join(body)}
</table></body></html>
"""
    p = out / "index.html"
    p.write_text(doc)
    return p


def write_outputs(out: Path, rows: list[dict[str, Any]], archive: str, fr: Any) -> dict[str, Path]:
    """Table, plots and page of a fleet run."""
    pq, csv = write_table(out, rows)
    summary = (f"{len(rows)} recordings, {sum(r['status'] == 'ok' for r in rows)} analysed "
               f"without error, {fr.failed} failed; this run analysed {fr.analysed}, "
               f"skipped {fr.skipped} already analysed")
    return {"parquet": pq, "csv": csv, "html": write_page(out, rows, archive, summary)}


def find_browser() -> str | None:
    """A Chromium on PATH (KED_TWIN_BROWSER overrides), or None."""
    if os.environ.get("KED_TWIN_BROWSER"):
        return os.environ["KED_TWIN_BROWSER"]
    return next((b for b in map(shutil.which, BROWSERS) if b), None)


def screenshot(page: Path, png: Path, browser: str | None = None, width: int = 1400,
               height: int = 1000, timeout: float = 90.0) -> Path:
    """A headless Chromium screenshot of page (a local HTML file) into png."""
    exe = browser or find_browser()
    if exe is None:
        raise FileNotFoundError("no chromium on PATH (Debian: apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="ked_fleet_chromium_") as prof:
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu",
               "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--no-first-run", "--hide-scrollbars",
               f"--user-data-dir={prof}", f"--window-size={width},{height}",
               f"--screenshot={Path(png).resolve()}", Path(page).resolve().as_uri()]
        subprocess.run(cmd, check=True, timeout=timeout, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE)
    if not Path(png).is_file():
        raise RuntimeError(f"{exe} wrote no screenshot")
    return Path(png)
