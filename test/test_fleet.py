"""Fleet analysis on dask: an archive made by the plant from a seed, analysed on a local
cluster; a corrupt recording is a row with its error; a re-run analyses nothing again; the
page's links resolve and it renders in headless Chromium (skipped without one)."""

from __future__ import annotations

import csv
import html.parser
import os
import shutil
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from ked_twin import fleet
from ked_twin.fleet.page import find_browser, screenshot
from ked_twin.fleet.synth import Planned, write_archive

SEED = int(os.environ.get("KED_TWIN_SEED", "2"))
BELT = "belt_stiffness_loss"


def _belt(k4: float) -> tuple[dict, ...]:
    return ({"name": BELT, "parameters": {"k4": k4}},)


PLAN = [
    Planned("line1_m01", "2026-03-01", "shift1", 250.0, _belt(2500.0)),
    Planned("line1_m01", "2026-03-02", "shift1", 250.0, _belt(2200.0)),   # the belt drifts
    Planned("line1_m02", "2026-03-01", "shift1", 250.0),                  # nominal
    Planned("line1_m02", "2026-03-02", "shift1", corrupt=True),
]


@pytest.fixture(scope="module")
def fleet_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    archive, out = root / "archive", root / "out"
    write_archive(archive, PLAN, SEED)
    lines: list[str] = []
    first = fleet.run(archive, out, workers=2, progress=lines.append)
    return archive, out, first, lines


def _rows(out: Path) -> dict[str, dict]:
    with (out / "fleet.csv").open() as f:
        return {r["path"]: r for r in csv.DictReader(f)}


def test_discover_layout(fleet_run):
    archive, *_ = fleet_run
    es = fleet.discover(archive)
    assert [(e.machine, e.date, e.recording) for e in es] == [
        (p.machine, p.date, p.name + (".mcap" if p.corrupt else "")) for p in PLAN]


def test_content_hash_follows_bytes(tmp_path):
    a = tmp_path / "a.mcap"
    a.write_bytes(b"x" * 100)
    h = fleet.content_hash(a)
    shutil.copy(a, tmp_path / "b.mcap")
    assert fleet.content_hash(tmp_path / "b.mcap") == h
    a.write_bytes(b"x" * 99 + b"y")
    assert fleet.content_hash(a) != h


def test_table_has_a_row_per_recording_with_effects(fleet_run):
    _, out, first, lines = fleet_run
    assert first.analysed == len(PLAN) and first.skipped == 0
    rows = _rows(out)
    assert len(rows) == len(PLAN)
    for p in PLAN:
        r = rows[f"{p.machine}/{p.date}/{p.name}" + (".mcap" if p.corrupt else "")]
        assert (r["machine"], r["date"]) == (p.machine, p.date)
        if p.corrupt:
            assert r["status"] == "failed" and "RecordingError" in r["error"], r
            continue
        assert r["status"] == "ok", r
        assert r["effect_names"] == ";".join(e["name"] for e in p.effects), r
        assert abs(float(r["speed_rpm"]) - p.rpm) < 1.0
        assert float(r["error_after"]) < 0.02
        for e in p.effects:
            k4 = float(r[f"{BELT}.k4"])
            assert abs(k4 - e["parameters"]["k4"]) < 0.03 * e["parameters"]["k4"], k4
            assert float(r[f"{BELT}.k4.u"]) > 0
    # progress: one line per recording as it finishes, k/N
    done = [ln for ln in lines if "] " in ln and "[" in ln]
    assert len(done) == len(PLAN) and all(f"/{len(PLAN)}]" in ln for ln in done)


def test_parquet_matches_csv(fleet_run):
    import pyarrow.parquet as pq

    _, out, *_ = fleet_run
    t = pq.read_table(out / "fleet.parquet").to_pylist()
    assert sorted(r["path"] for r in t) == sorted(_rows(out))
    assert {"machine", "date", "speed_rpm", "error_before", "error_after", "error",
            f"{BELT}.k4", f"{BELT}.k4.u"} <= set(t[0])


def test_rerun_analyses_nothing(fleet_run):
    archive, out, first, _ = fleet_run
    lines: list[str] = []
    again = fleet.run(archive, out, workers=1, progress=lines.append)
    assert again.analysed == 0 and again.skipped == len(PLAN), lines
    assert [r["from_cache"] for r in again.rows] == [True] * len(PLAN)
    assert [r["effect_names"] for r in again.rows] == [r["effect_names"] for r in first.rows]


class _Links(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if (tag, k) in (("a", "href"), ("img", "src")):
                self.links.append(v)


def test_page_links_resolve(fleet_run):
    _, out, *_ = fleet_run
    page = (out / "index.html").read_text()
    p = _Links()
    p.feed(page)
    assert p.links
    for link in p.links:
        assert (out / link).is_file(), link
    imgs = [ln for ln in p.links if ln.startswith("plots/")]
    assert len(imgs) == len({pl.machine for pl in PLAN})
    reports = [ln for ln in p.links if ln.startswith("results/") and ln.endswith(".json")]
    assert len(reports) == len(PLAN)     # the corrupt one's error is cached too
    assert any(ln.endswith("_cycle.png") for ln in p.links)
    assert "RecordingError" in page


def test_page_renders_in_chromium(fleet_run):
    browser = find_browser()
    if browser is None:
        pytest.skip("no chromium on PATH (scripts/setup.sh installs Debian's chromium when "
                    "run as root with apt-get)")
    import matplotlib.image as mpimg

    _, out, *_ = fleet_run
    png = screenshot(out / "index.html", out / "index.png", browser)
    img = mpimg.imread(png)
    assert img.shape[0] >= 500 and img.shape[1] >= 1000
    rgb = img[..., :3]
    dark = (rgb.mean(axis=2) < 0.5).mean()
    assert 0.002 < dark < 0.5, dark          # text and plots drawn, not a blank page


def test_cli_on_an_existing_scheduler(tmp_path, capsys):
    """--scheduler: the command on a cluster it did not start (a nominal recording, a bare
    file of random bytes, and a copy of the nominal one: analysed once, two rows)."""
    from distributed import LocalCluster

    from ked_twin.fleet.__main__ import main

    archive, out = tmp_path / "archive", tmp_path / "out"
    plan = [Planned("m9", "d1", "a", 250.0), Planned("m9", "d2", "x", corrupt=True)]
    write_archive(archive, plan, SEED + 1)
    shutil.copytree(archive / "m9" / "d1" / "a", archive / "m9" / "d3" / "a")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        assert main([str(archive), "--out", str(out), "--scheduler",
                     cluster.scheduler_address, "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "3 recordings" in err and "[2/2]" in err and "[3/" not in err, err
    rows = _rows(out)
    assert [rows[k]["status"] for k in sorted(rows)] == ["ok", "failed", "ok"]
    assert rows["m9/d1/a"]["key"] == rows["m9/d3/a"]["key"]
    assert rows["m9/d1/a"]["effect_names"] == "" and rows["m9/d1/a"]["figures"] == ""
