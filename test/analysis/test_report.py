"""The report's JSON: strict, whatever the analysis could not compute."""

import json
import math

from hypothesis import given
from hypothesis import strategies as st

from ked_twin.analysis.report import finite, round_rows, to_json, write_json
from ked_twin.analysis.selection import UNFITTED, Candidate
from ked_twin.model.effects import Effect


def _strict(text: str):
    """json.loads that refuses NaN and Infinity, as JSON.parse, jq or Go do."""
    def refuse(name: str):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_a_report_with_an_unfitted_candidate_is_strict_json(tmp_path):
    report = {"candidates": [{"name": "process_load", "nrmse": math.inf, "error": "boom"},
                             {"name": "cam_backlash", "nrmse": 0.07}],
              "effects": [{"uncertainty": {"torque": math.nan, "phase": 0.1}}],
              "rounds": [[{"nrmse": -math.inf, "on_top_of": ()}]], "effect": None,
              "nominal_twin_repeats": True, "cycles": {"fitted": 5}}
    out = tmp_path / "r.json"
    write_json(out, report)
    back = _strict(out.read_text())
    assert back["candidates"][0]["nrmse"] is None
    assert back["candidates"][1]["nrmse"] == 0.07
    assert back["effects"][0]["uncertainty"] == {"torque": None, "phase": 0.1}
    assert back["rounds"] == [[{"nrmse": None, "on_top_of": []}]]
    assert back["nominal_twin_repeats"] is True and back["cycles"] == {"fitted": 5}
    assert report["candidates"][0]["nrmse"] == math.inf  # the caller's dict is left as it was


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                max_size=4),
    max_leaves=20)


@given(json_values)
def test_to_json_is_strict_and_keeps_every_finite_value(obj):
    back = _strict(to_json(obj))

    def same(a, b) -> bool:
        if isinstance(a, float) and not math.isfinite(a):
            return b is None
        if isinstance(a, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
        return a == b and type(a) is type(b)
    assert same(obj, back)
    assert finite(obj) == back


def test_rounds_list_the_unfitted_and_the_failed_with_their_reason():
    first = (Effect("cam_backlash", {"g3": 1e-3}),)
    rounds = [[Candidate("cam_backlash", {"g3": 1e-3}, (), select_nrmse=0.3)],
              [Candidate("rocker_unbalance", {"torque": 0.5, "phase": 1.0}, first,
                         select_nrmse=0.01),
               Candidate("belt_meshing", {}, first, error="ValueError: boom"),
               Candidate("process_load", {}, first, error=UNFITTED)]]
    rows = _strict(to_json({"rounds": round_rows(rounds)}))["rounds"]
    assert rows[0] == [{"name": "cam_backlash", "on_top_of": [], "nrmse": 0.3}]
    assert rows[1][0] == {"name": "rocker_unbalance", "on_top_of": ["cam_backlash"],
                          "nrmse": 0.01}
    assert rows[1][1] == {"name": "belt_meshing", "on_top_of": ["cam_backlash"], "nrmse": None,
                          "error": "ValueError: boom"}
    assert rows[1][2]["error"] == UNFITTED and rows[1][2]["nrmse"] is None
