"""The fitters' searches on synthetic views (no model run): what each does with a cost the
shooting's jitter makes rough."""

import numpy as np
import pytest

from ked_twin.analysis.fitters import fit_scalar
from ked_twin.model.effects import Effect


class _JitteryView:
    """A response linear in the effect's one parameter, plus a jitter that changes with every
    parameter value (as a solve's repeat does), seeded from the value itself."""

    def __init__(self, pname: str, n: int = 240, jitter: float = 0.2, seed: int = 0):
        self.pname, self.jitter, self.seed = pname, jitter, seed
        self.shape = np.sin(np.linspace(0.0, 6.0 * np.pi, n, endpoint=False)) * np.sqrt(2.0)
        self.nominal = np.zeros(n)

    def predict(self, effect: Effect) -> np.ndarray:
        v = effect.parameters[self.pname]
        rng = np.random.default_rng([self.seed, round(v * 1e9) % 2**32])
        return v * self.shape + self.jitter * rng.standard_normal(self.shape.size)


@pytest.mark.parametrize("seed", range(6))
def test_a_drift_is_fitted_to_the_valley_not_to_a_jitter_dip(seed):
    """At 334.5 rpm a friction's sse jumped by half between Mf2 steps of 0.05 N m (each solve
    repeats to ~0.1 %, as large as what is left near the optimum), and a bounded search took a
    dip at 2.77 for the valley of the truth's 2.18: the fit smooths the fine grid's responses."""
    view = _JitteryView("Mf2", seed=seed)
    truth = 2.18
    target = truth * view.shape
    got = fit_scalar(view, target, "friction_increase", log=False)["Mf2"]
    assert abs(got - truth) < 0.03, got


def test_a_cams_wide_centre_scan_starts_each_sign_even_where_the_ranked_starts_hold_one(
        monkeypatch):
    """The full model ranked only bumps among its starts (top), and the truth is a dent a few
    degrees from the linear screen's best dent: the wide scan starts the dent from the screen
    and finds it (a synthetic cost with a narrow hole at the dent; no model run)."""
    import ked_twin.analysis.fitters as fitters

    dent = {"height": -1e-3, "center_deg": 103.0, "width_deg": 22.0}

    def cost(_ev, _target, _name, q):
        if q["height"] > 0.0:  # every bump fits as badly, wherever it is
            return 0.5
        return 0.01 + 0.01 * (abs(q["center_deg"] - dent["center_deg"]) > 2.5)

    refined: list[dict] = []
    monkeypatch.setattr(fitters, "sse", cost)
    monkeypatch.setattr(fitters, "_worth_another", lambda *a, **k: True)
    monkeypatch.setattr(fitters, "_refine_profile",
                        lambda _ev, _t, q: refined.append(q) or {**q, "width_deg": 22.0})
    bumps = [{"height": 1e-3, "center_deg": float(c), "width_deg": 13.0} for c in (90, 120)]
    screened = [*bumps, {"height": -1e-3, "center_deg": 87.8, "width_deg": 19.0}]
    got = fitters._wide_centre(None, None, dict(bumps[0]), bumps, screened)
    assert got["height"] < 0.0 and abs(got["center_deg"] - dent["center_deg"]) <= 2.5, got
    # each sign's screened start, then the fitted bump's own place and width as a dent
    assert [q["height"] > 0.0 for q in refined] == [True, False, False]


def test_a_cams_wide_centre_scan_tries_the_fitted_bumps_place_as_a_dent(monkeypatch):
    """A deep dent does not answer as its linear response does: the screen's best dent lies
    far off (clipped to the bound, 30 deg early at 283.3 rpm), and a bump a few degrees on was
    fitted. The fitted bump's own size and width with the other sign, scanned about its place,
    reaches the dent's narrow hole (a synthetic cost; no model run)."""
    import ked_twin.analysis.fitters as fitters

    dent_at = 51.0

    def cost(_ev, _target, _name, q):
        if q["height"] > 0.0:
            return 0.05
        return 0.01 + 0.04 * (abs(q["center_deg"] - dent_at) > 1.5)

    monkeypatch.setattr(fitters, "sse", cost)
    monkeypatch.setattr(fitters, "_worth_another", lambda *a, **k: True)
    monkeypatch.setattr(fitters, "_refine_profile", lambda _ev, _t, q: dict(q))
    bump = {"height": 1.4e-3, "center_deg": 60.2, "width_deg": 22.4}
    far_dent = {"height": -5e-3, "center_deg": 20.0, "width_deg": 28.0}
    got = fitters._wide_centre(None, None, dict(bump), [bump], [bump, far_dent])
    assert got["height"] == -bump["height"] and got["width_deg"] == bump["width_deg"], got
    assert abs(got["center_deg"] - dent_at) <= 1.5, got


class _RippleView:
    """A ripple's response linear in (amplitude cos phase, amplitude sin phase) on two orders'
    shapes (order 3 the target's), with a switch for whether every model repeats."""

    def __init__(self, repeats: bool, n: int = 360):
        from ked_twin.model.machine import nominal

        self.m, self.rpms, self._repeats = nominal(), (300.0,), repeats
        x = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        self.x, self.nominal = x, np.zeros(n)

    def predict(self, effect: Effect) -> np.ndarray:
        p = effect.parameters
        return 100.0 * p["amplitude"] * np.sin(p["order"] * self.x + p["phase"])

    def repeats(self, _effect: Effect) -> bool:
        return self._repeats

    def near(self, _effect: Effect) -> "_RippleView":
        return self


@pytest.mark.parametrize("repeats", [True, False])
def test_a_race_first_pass_refines_a_ripple_only_where_its_model_repeats(monkeypatch, repeats):
    """A point whose model does not repeat is one sample of a response that changes from cycle
    to cycle: the first pass leaves its refinement to the full fit, noted as skipped; where it
    repeats, the first pass refines it, and the full fit refines in either case."""
    import ked_twin.analysis.fitters as fitters

    view = _RippleView(repeats)
    target = view.predict(Effect("input_speed_ripple",
                                 {"amplitude": 2e-3, "order": 3, "phase": 1.0}))
    refined: list[dict] = []
    real = fitters.refine
    monkeypatch.setattr(fitters, "refine",
                        lambda *a, **k: refined.append(a[4]) or real(*a, **k))
    with fitters.first_pass() as skipped:
        got = fitters.fit_ripple(view, target)
    assert got["order"] == 3
    assert bool(refined) == repeats
    assert ("refining a ripple that does not repeat" in skipped) == (not repeats)
    refined.clear()
    fitters.fit_ripple(view, target)
    assert refined
