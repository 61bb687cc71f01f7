"""close_loop on the labelled recordings of an independent implementation (../shared/recordings).

The external oracle this repo's own plant cannot be: each recording's key says what it holds;
the analysis must name exactly those effects, each parameter within 10 % (angles 10 degrees,
drifts as their change from nominal), with error_after <= 0.02 on evaluated cycles, and its
reported uncertainties must cover the key (each parameter within COVER of them).
"""

import json
from pathlib import Path

import pytest

from ked_twin.analysis.recording import read_recording
from ked_twin.analysis.report import analyse_recordings
from ked_twin.analysis.scoring import score
from ked_twin.model.machine import nominal

COVER = 3.0  # standard uncertainties a parameter may be off the key (0.9 at most measured; S06's
#              unbalance phase was 7 with the solves' jitter taken for drifts only)
ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "recordings"
KEY = json.loads((ROOT / "key.json").read_text())["cases"] if (ROOT / "key.json").is_file() \
    else {}


def _case(name: str):
    """A recording of several effects at once is a pair search (minutes): a release test;
    CI keeps the single-effect and nominal ones."""
    several = len(KEY[name].get("effects") or []) >= 2
    return pytest.param(name, marks=pytest.mark.release) if several else name


@pytest.mark.slow
@pytest.mark.parametrize("name", [_case(n) for n in sorted(KEY)] or ["(none)"])
def test_labelled_recording(name):
    if not KEY:
        pytest.skip(f"no labelled recordings at {ROOT}: ../shared/recordings is absent")
    m = nominal()
    _, r, _ = analyse_recordings([(read_recording(ROOT / name), name)], m,
                                 progress=lambda _s: None)
    v = score(r, KEY[name], m)
    assert v["named"], (v["found"], v["expected"], r["reason"])
    assert v["parameters"], v["details"]
    assert v["error"], (v["error_before"], v["error_after"])
    assert not any("error" in c for c in r["candidates"]), r["candidates"]
    assert r["schema"] == "ked_twin.close_loop/2"
    assert len(r["effects"]) == len({e["name"] for e in r["effects"]})
    for e in r["effects"]:  # one standard uncertainty per parameter
        assert set(e["uncertainty"]) == set(e["parameters"])
    assert not v["worst_off_in_u"] > COVER, (v["worst_off_in_u"], r["effects"])
