"""effects: the parameters' declared kinds, which the analysis reads (no model run)."""

from ked_twin.model.effects import SPECS


def test_on_cam_is_a_place_or_a_width_and_nothing_else():
    """The uncertainty's jitter is taken for every size and phase and left to the spans for a
    place or a width on the cam: exactly the parameters in degrees of cam angle."""
    on_cam = {(s.name, p.name) for s in SPECS.values() for p in s.params if p.on_cam}
    assert on_cam == {("process_load", "from_deg"), ("process_load", "to_deg"),
                      ("cam_profile_error", "center_deg"), ("cam_profile_error", "width_deg"),
                      ("tacho_offset", "deg")}
    phases = [p for s in SPECS.values() for p in s.params if p.name == "phase"]
    assert len(phases) == 3 and not any(p.on_cam for p in phases)  # ripple, unbalance, gravity
