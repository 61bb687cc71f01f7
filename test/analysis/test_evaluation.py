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


def test_predict_orbit_reaches_the_orbit_from_either_start_and_leaves_the_fits_answer_cached():
    """The step floor's solves (predict_orbit) go on to the orbit itself: from the branch's
    state and from a neighbouring model's settled state they reach one cycle, within a quarter
    of what the fit's solves from those two starts differ by (each stops at a cycle change
    of 0.1 %, the near-undamped modes still ringing differently), which is not where the
    solve from the branch stopped; the fit's cached answer stays what it was."""
    from ked_twin.analysis.evaluation import View
    from ked_twin.model.integrate import cycle_change

    ev = Evaluator(nominal(), 251.3, 512)
    unb = Effect("rocker_unbalance", {"torque": 0.9, "phase": 2.1})
    near = Effect("rocker_unbalance", {"torque": 1.6, "phase": 2.6})
    fitted = View(ev).near(near).predict(unb).copy()  # solved from the neighbour's state
    fresh = Evaluator(nominal(), 251.3, 512).predict(unb)  # from the branch
    loose = cycle_change(fitted, fresh)
    assert loose > 1e-3  # the case this test is about
    from_branch = ev.predict_orbit((unb,), ev.x0)
    from_near = ev.predict_orbit((unb,), ev.rows_state((near,)))
    assert cycle_change(from_branch, from_near) < 0.25 * loose
    assert cycle_change(from_branch, fresh) > 0.5 * loose  # not where the fit's solve stopped
    assert np.array_equal(ev.predict(unb), fitted)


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


# at 396.33 rpm the machine with this unbalance and meshing error has two steady responses:
# solves from the nominal branch reach one, the plant's run-up settles on the other
RPM_TWO = 396.33
TWO = (Effect("belt_meshing", {"amplitude": 9.287e-4, "teeth": 24, "element": 4}),
       Effect("rocker_unbalance", {"torque": 1.9978, "phase": 6.1709}))


def _nrmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def test_a_rebranched_model_is_solved_from_the_other_response():
    """After rebranch, the model with the effects (and any model holding their kinds) is
    solved from the other response's state and stays on it; a model without them is not."""
    from ked_twin.model import effects as fx
    from ked_twin.model.branches import flank_branches
    from ked_twin.plant.plant import steady_cycle

    ev = Evaluator(nominal(), RPM_TWO, 720)
    before = ev.predict(TWO)
    lone = ev.predict(TWO[1:])
    m2, p, nodes = fx.apply(ev.m, RPM_TWO, TWO)
    bs = flank_branches(m2, RPM_TWO, ev.rows_state(TWO), p, nodes, spp=evaluation.STEPS,
                        workers=2)
    other = [b for b in bs if b.periodic and _nrmse(ev.measured(TWO, b.steady.cycle), before)
             > 0.02]
    assert other, [(b.origin, b.change) for b in bs]
    ev.rebranch(TWO, other[0].x0, other[0].origin)
    after = ev.predict(TWO)
    assert _nrmse(after, ev.measured(TWO, other[0].steady.cycle)) < 0.005
    assert _nrmse(after, before) > 0.02
    assert np.array_equal(ev.predict(TWO[1:]), lone)
    moved = ev.predict((TWO[0], Effect("rocker_unbalance", {"torque": 2.01, "phase": 6.1709})))
    assert _nrmse(moved, after) < 0.25 * _nrmse(moved, before)  # continued along the other
    plant = steady_cycle(RPM_TWO, [e.to_dict() for e in TWO], n=720).a_t / ev.m.R_a
    assert _nrmse(after, plant) < 0.01 < 0.03 < _nrmse(before, plant)
    assert _nrmse(ev.finer().predict(TWO), after) < 0.01  # the finer twin follows


def test_the_twin_starts_on_the_response_its_machine_file_carries():
    """A machine file with these two effects and the plant's response (a belt on its other
    flanks) at 396.36 rpm: the comparator's twin (twin_cycle) and the sim's start
    (steadiest_start) run on that response, within 1 % of the plant's steady cycle, where
    without it they take the steadiest, 4 % off; a file's response more than 3 % away is not
    a start."""
    from ked_twin.analysis.compare import twin_cycle
    from ked_twin.model import effects as fx
    from ked_twin.model.branches import CARRIED, carried_start, first_origin, flank_branches
    from ked_twin.model.integrate import steady_state
    from ked_twin.model.machine import Response, machine_from_dict
    from ked_twin.nodes.branch_watch import steadiest_start
    from ked_twin.plant.plant import steady_cycle

    m = fx.machine_with_effects(nominal(), TWO)
    m2, p, nodes = fx.apply(m, RPM_TWO, TWO)
    rigid = steady_state(m2, RPM_TWO, p=p, tab=nodes).x0
    plant = steady_cycle(RPM_TWO, [e.to_dict() for e in TWO], n=720).a_t / m.R_a
    tau = np.arange(720) / 720 * 60.0 / RPM_TWO
    bs = flank_branches(m2, RPM_TWO, rigid, p, nodes, workers=2)
    other = min(bs, key=lambda b: _nrmse(twin_cycle(m2, RPM_TWO, p, nodes, b.x0).at(tau),
                                         plant))
    carrying = machine_from_dict(m.with_(responses=(Response(396.36, tuple(other.x0),
                                                             other.origin),)).to_dict())
    assert _nrmse(twin_cycle(carrying, RPM_TWO).at(tau), plant) < 0.01
    assert _nrmse(twin_cycle(m, RPM_TWO).at(tau), plant) > 0.03
    sim = twin_cycle(m2, RPM_TWO, p, nodes, steadiest_start(carrying, RPM_TWO))
    assert _nrmse(sim.at(tau), plant) < 0.01
    origin, _ = carried_start(carrying, RPM_TWO)
    assert origin.startswith(CARRIED) and other.origin in origin
    assert first_origin(origin) == other.origin  # written back as first reached, not nested
    again = carrying.with_(responses=(Response(396.36, tuple(other.x0), origin),))
    assert first_origin(carried_start(again, RPM_TWO)[0]) == other.origin
    assert carried_start(carrying, 0.96 * 396.36) is None
    assert carried_start(carrying, 0.0) is None


def test_a_model_that_does_not_repeat_is_said_so():
    """repeats(): the nominal branch and a small unbalance repeat; an order-3 ripple on the
    6 Hz mode at 124.7 rpm does not, even after its rescue (a fit's first pass leaves such a
    point unrefined). Asked after predict, it costs no solve."""
    from ked_twin.model.effects import Effect

    ev = Evaluator(nominal(), 124.7, 512)
    ripple = (Effect("input_speed_ripple", {"amplitude": 0.00129, "order": 3, "phase": 4.067}),)
    unb = (Effect("rocker_unbalance", {"torque": 0.05, "phase": 1.0}),)
    assert ev.repeats(())
    ev.predict(unb)
    runs = ev.evals
    assert ev.repeats(unb)
    assert ev.evals == runs
    assert not ev.repeats(ripple)
    assert ev.evals == runs + 1
