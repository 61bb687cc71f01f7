"""The evaluator's solves: where they start, and the finer twin beside it."""

import numpy as np

from ked_twin.analysis import evaluation
from ked_twin.analysis.evaluation import Evaluator
from ked_twin.model.effects import Effect
from ked_twin.model.machine import nominal


def test_the_finer_twin_starts_where_the_coarse_one_settled(monkeypatch):
    """The twin at twice its steps solves each model from the state the twin itself settled on
    with the same effects, not from the branch's: from there a play's impacts can carry it to
    another steady response, and its move is then no step sensitivity."""
    starts, settled = [], []
    real = evaluation.steady_state

    def spy(*a, **k):
        ss = real(*a, **k)
        starts.append(np.array(k["x0"]))
        settled.append(ss.x0.copy())
        return ss

    monkeypatch.setattr(evaluation, "steady_state", spy)
    ev = Evaluator(nominal(), 251.3, 512)
    model = (Effect("rocker_unbalance", {"torque": 1.0, "phase": 2.0}),)
    ev.predict(model)
    assert np.allclose(starts[-1], ev.x0)  # the twin itself: from its branch
    coarse_end = settled[-1]
    assert np.abs(coarse_end - ev.x0).max() > 1e-6  # the unbalance moves the orbit
    ev.finer().predict(model)
    assert np.allclose(starts[-1], coarse_end)
    assert ev.finer().steps == 2 * ev.steps
