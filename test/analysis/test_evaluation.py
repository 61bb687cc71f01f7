"""The evaluator's solves: where they start."""

import numpy as np

from ked_twin.analysis import evaluation
from ked_twin.analysis.evaluation import Evaluator
from ked_twin.model.effects import Effect
from ked_twin.model.machine import nominal


def test_a_view_near_a_model_solves_from_its_settled_state(monkeypatch):
    """A fit's local search (View.near) solves each point from the settled state of the model
    it searches around, and reaches the cycle a solve from the branch reaches; a plain view
    solves from the branch."""
    from ked_twin.analysis.evaluation import View
    from ked_twin.model.integrate import cycle_change

    starts, settled = [], []
    real = evaluation.steady_state

    def spy(*a, **k):
        ss = real(*a, **k)
        starts.append(np.array(k["x0"]))
        settled.append(ss.x0.copy())
        return ss

    monkeypatch.setattr(evaluation, "steady_state", spy)
    ev = Evaluator(nominal(), 251.3, 512)
    load = {"torque": 1.0, "from_deg": 200.0, "to_deg": 250.0}
    view = View(ev).near(Effect("process_load", load))
    centre = settled[-1]
    moved = Effect("process_load", {**load, "to_deg": 252.0})
    a = view.predict(moved)
    assert np.allclose(starts[-1], centre)
    b = Evaluator(nominal(), 251.3, 512).predict(moved)  # from the branch, in a fresh twin
    assert np.allclose(starts[-1], ev.x0)
    assert cycle_change(a, b) < 3e-3


def test_model_runs_are_counted_per_thread_and_never_for_a_sensor_change():
    """A fit's model runs are its own thread's (fits run side by side on one evaluator, whose
    `evals` holds them all: the pair search's cheap or dear choice read the others' too), and
    a tachometer correction, which only realigns a solved cycle, is no model run."""
    import threading

    from ked_twin.analysis.evaluation import runs_here

    ev = Evaluator(nominal(), 251.3, 512)
    loads = [Effect("process_load", {"torque": t, "from_deg": 200.0, "to_deg": 250.0})
             for t in (0.2, 0.4, 0.6)]
    mine = runs_here()
    counted = []

    def other():
        r0 = runs_here()
        for e in loads:
            ev.predict(e)
        counted.append(runs_here() - r0)

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert counted == [3] and ev.evals == 3
    assert runs_here() == mine
    ev.predict((Effect("tacho_offset", {"deg": 0.7}), loads[0]))
    assert ev.evals == 3 and runs_here() == mine
    ev.predict(Effect("process_load", {"torque": 0.8, "from_deg": 200.0, "to_deg": 250.0}))
    assert ev.evals == 4 and runs_here() == mine + 1
