"""Input health from arrival times and fault counts: STALE, ERROR, WARN and OK when they are due."""

from ked_twin.analysis.health import ERROR, OK, STALE, WARN, InputHealth


def feed(h, t0, t1, accel=True, tacho=True, dt=0.1):
    t = t0
    while t < t1:
        if accel:
            h.accel(t)
        if tacho and round(t / dt) % 2 == 0:
            h.tacho(t)
        t += dt


def test_waiting_then_clean():
    h = InputHealth()
    assert h.status(0.0, {}).level == STALE
    feed(h, 0.0, 3.0)
    s = h.status(3.0, {"absurd samples": 0})
    assert s.level == OK and s.recent == {}


def test_one_sensor_silent_is_an_error_naming_it():
    h = InputHealth(tacho_stale_s=5.0)
    feed(h, 0.0, 8.0, tacho=False)
    s = h.status(8.0, {})
    assert s.level == ERROR and "tachometer silent" in s.message
    h = InputHealth()
    feed(h, 0.0, 8.0, accel=False)
    s = h.status(8.0, {})
    assert s.level == ERROR and "accelerometer silent" in s.message


def test_both_stopping_together_is_stale_never_an_error():
    """The end of a replay: samples and pulses stop at once; at 30 rpm pulses come every 2 s."""
    h = InputHealth()
    feed(h, 0.0, 10.0, dt=1.0)
    for now in (10.5, 12.5, 14.0, 16.0, 30.0):
        assert h.status(now, {}).level in (STALE, "OK"), now
    assert h.status(30.0, {}).level == STALE


def test_faults_warn_while_recent_then_clear():
    h = InputHealth(recent_s=10.0)
    faults = {"non-finite samples": 0}
    for k in range(30):
        feed(h, k, k + 1.0)
        if k == 5:
            faults = {"non-finite samples": 20}
        s = h.status(k + 1.0, faults)
        if 6 <= k + 1 < 16:
            assert s.level == WARN and s.recent == {"non-finite samples": 20}, (k, s)
            assert "20 non-finite samples" in s.message
        elif k + 1 >= 17:
            assert s.level == OK, (k, s)


def test_faults_before_the_first_status_count_as_recent():
    h = InputHealth()
    feed(h, 0.0, 1.0)
    assert h.status(1.0, {"tachometer glitch": 1}).level == WARN
