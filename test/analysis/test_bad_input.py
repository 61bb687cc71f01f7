"""close_loop on broken recordings: one line and exit 2, or correct handling said in notes."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ked_twin.analysis import recording
from ked_twin.analysis.recording import RecordingError, read_recording

from .bad_bags import good, make, write_field

FATAL = {"missing": "no such bag", "empty_dir": "cannot read", "random_bytes": "cannot read",
         "random_bytes_sqlite": "cannot read", "no_storage": "cannot read",
         "no_storage_sqlite": "cannot read", "truncated_10": "cannot read",
         "truncated_50": "cannot read", "truncated_90": "cannot read",
         "truncated_50_sqlite": "cannot read", "no_tacho": "tachometer",
         "no_accel": "no accelerometer topic", "wrong_type": "has type std_msgs/msg/Float64",
         "too_short": "whole cycle", "only_dwell": "whole cycle",
         "dead_sensor": "not a cam motion", "wrong_units": "not a cam motion"}
REPAIRED = {"nan_samples": "non-finite or absurd", "stamps_backwards": "went backwards",
            "duplicated_stamps": "duplicated stamps", "missing_pulse": "tachometer glitch",
            "extra_pulse": "tachometer glitch", "gap": "gap of dropped samples",
            "malformed_messages": "could not be deserialized",
            "daq_rate_change": "sample rate changes",
            "speed_change": "speed changed", "tacho_jitter": None}


def close_loop(bag, out):
    return subprocess.run([sys.executable, "-m", "ked_twin.close_loop", str(bag), "--json",
                           str(out), "--no-figures"], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("case", FATAL)
def test_unusable_recording_is_one_line_exit_2(tmp_path, case):
    bag = make(case, tmp_path)
    p = close_loop(bag, tmp_path / "r.json")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("close_loop: "), p.stderr
    assert FATAL[case] in lines[0], lines[0]
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("case", ["truncated_90", "random_bytes", "no_tacho"])
def test_reader_raises_recording_error(tmp_path, case):
    with pytest.raises(RecordingError):
        read_recording(make(case, tmp_path))


@pytest.mark.parametrize("case", list(REPAIRED))
def test_repairable_recording_is_repaired_and_said(tmp_path, case):
    bag = make(case, tmp_path)
    p = close_loop(bag, tmp_path / "r.json")
    assert p.returncode == 0, p.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    if REPAIRED[case]:
        assert any(REPAIRED[case] in n for n in r["notes"]), r["notes"]
    assert r["effect"] is None  # a nominal machine, glitches and all: nothing to blame
    # half the DAQ rate (1250 Hz) loses the 100-200 Hz ringing to interpolation, and 0.2 ms of
    # tachometer jitter moves each cycle's start: the error grows, nothing is blamed for it
    bound = 0.1 if case in ("daq_rate_change", "tacho_jitter") else 0.05
    assert r["error_before"]["nrmse"] < bound


# --- field recordings (issue 13): what `ros2 bag record -a`, real DAQs and `mcap merge` give ---

FIELD_REPAIRED = {
    "vendor_no_definition": "left aside 2 other topic(s): /acme/spindle_status",
    "bare_mcap_two_channels": "recorded on 2 connections",
    "zero_stamps": "log times are used",
    "tacho_zero": "do not overlap",
    "inverted": "reversed sensor",
    "two_pulses_half": "two tachometer pulses per revolution",
}


@pytest.mark.parametrize("case", list(FIELD_REPAIRED))
def test_field_recording_is_analysed_and_said(tmp_path, case):
    bag = make(case, tmp_path)
    p = close_loop(bag, tmp_path / "r.json")
    assert p.returncode == 0, p.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    assert any(FIELD_REPAIRED[case] in n for n in r["notes"]), r["notes"]
    assert r["effect"] is None
    assert r["error_before"]["nrmse"] < 0.05
    assert abs(r["speed_rpm"] - (400.0 if case.startswith("two_pulses") else 300.0)) < 1.0


@pytest.mark.parametrize("case", ["vendor_no_definition", "vendor_with_definition", "record_all"])
def test_foreign_topics_left_aside_every_sample_read(tmp_path, case):
    rec = read_recording(make(case, tmp_path))
    sound = good()
    assert rec.t.size == sound.t.size and rec.tacho.size == sound.tacho.size
    np.testing.assert_allclose(rec.a_t, sound.a_t)
    assert any("left aside" in n for n in rec.notes), rec.notes
    assert not any("/rocker/accel" in n.split("left aside")[-1] for n in rec.notes)


def test_every_channel_of_a_topic_is_read(tmp_path):
    f = make("bare_mcap_two_channels", tmp_path)
    assert f.is_file() and f.suffix == ".mcap"
    rec, sound = read_recording(f), good()
    np.testing.assert_allclose(rec.t, sound.t, atol=1e-8)
    np.testing.assert_allclose(rec.a_t, sound.a_t)
    assert any("2 connections" in n for n in rec.notes), rec.notes


def test_stamps_that_never_advance_give_way_to_log_times(tmp_path):
    rec, sound = read_recording(make("zero_stamps", tmp_path)), good()
    np.testing.assert_allclose(rec.t, sound.t, atol=1e-8)
    assert any("header.stamp 0 in" in n for n in rec.notes), rec.notes


def test_sound_stamps_are_kept_over_log_times(tmp_path):
    # a DAQ's stamps lag the recorder's log times (as in every real bag): the stamps are used
    rec = good()
    bag = write_field(rec, tmp_path / "lagged", accel_stamps=rec.t - 0.0123)
    got = read_recording(bag)
    np.testing.assert_allclose(got.t, rec.t - 0.0123, atol=1e-8)
    assert got.notes == []


@pytest.mark.parametrize("case", ["tacho_zero", "tacho_boot_clock"])
def test_tacho_on_another_clock_uses_its_log_times(tmp_path, case):
    rec, sound = read_recording(make(case, tmp_path)), good()
    np.testing.assert_allclose(rec.tacho, sound.tacho, atol=1e-8)
    assert any("do not overlap" in n and "log times are used" in n for n in rec.notes)


FIELD_FATAL = {
    "accel_boot_clock": "do not overlap",
    "signal_on_y": "linear_acceleration.x is 0 in every message; the signal is on .y",
    "no_metadata": "pass the storage file itself instead",
    "no_metadata_sqlite": "pass the storage file itself instead",
}


@pytest.mark.parametrize("case", list(FIELD_FATAL))
def test_field_recording_unusable_is_one_clear_line(tmp_path, case):
    bag = make(case, tmp_path)
    p = close_loop(bag, tmp_path / "r.json")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("close_loop: "), p.stderr
    assert FIELD_FATAL[case] in lines[0], lines[0]
    assert "Warning" not in p.stderr and "Traceback" not in p.stderr
    if case.startswith("no_metadata"):  # the line names the file, and passing it works
        f = next(x for x in bag.iterdir() if x.suffix in (".mcap", ".db3"))
        assert str(f) in lines[0]
        rec = read_recording(f)
        assert rec.t.size == good().t.size and rec.notes == []


def test_clocks_that_do_not_overlap_say_both_spans(tmp_path):
    with pytest.raises(RecordingError, match=r"stamps \(41\.500-4\d\.\d+ s\) do not overlap"):
        read_recording(make("accel_boot_clock", tmp_path))


@pytest.mark.parametrize("case,rpm", [("two_pulses_half", 400.0), ("two_pulses_uneven", 300.0)])
def test_two_pulses_per_revolution_every_second_used(tmp_path, case, rpm):
    rec = read_recording(make(case, tmp_path))
    assert np.allclose(rec.cycle_speeds_rpm(), rpm, rtol=0.01), rec.cycle_speeds_rpm()
    assert any("two tachometer pulses per revolution" in n for n in rec.notes), rec.notes


def test_two_pulses_the_second_mark_first_is_placed_by_the_offset(tmp_path):
    # every second pulse is then the second mark's, 0.37 of a revolution (in time) on: the
    # tachometer offset estimate finds it, and the nominal machine still explains the recording
    bag = make("two_pulses_second_first", tmp_path)
    p = close_loop(bag, tmp_path / "r.json")
    assert p.returncode == 0, p.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    assert any("two tachometer pulses per revolution" in n for n in r["notes"]), r["notes"]
    assert 110.0 < r["tacho_offset_deg"]["value"] < 150.0, r["tacho_offset_deg"]
    assert r["effect"] is None and r["error_before"]["nrmse"] < 0.05
    assert abs(r["speed_rpm"] - 300.0) < 1.0


@pytest.mark.parametrize("case", ["extra_pulse", "missing_pulse", "tacho_jitter", "speed_change"])
def test_one_pulse_per_revolution_is_left_alone(tmp_path, case):
    rec = read_recording(make(case, tmp_path))
    assert not any("two tachometer pulses" in n for n in rec.notes), rec.notes


def test_progress_while_a_long_bag_is_read(tmp_path, monkeypatch):
    rec = good()
    bag = write_field(rec, tmp_path / "long")
    lines: list[str] = []
    read_recording(bag, progress=lines.append)
    assert lines == []  # a short read says nothing (close_loop's errors stay one line)
    monkeypatch.setattr(recording, "PROGRESS_S", 0.0)
    read_recording(bag, progress=lines.append)
    total = rec.t.size + rec.tacho.size
    assert lines and all(f"of {total} messages" in x for x in lines), lines
    pct = [int(x.split(": ")[1].split(" %")[0]) for x in lines]
    assert pct == sorted(pct) and 0 < pct[0] < 100


def test_close_loop_prints_progress_while_reading(tmp_path):
    # the first line comes while the bag is still being read (a read patched slow, 1 ms a
    # message, so the test needs no 1.5 M-sample bag to last seconds)
    bag = make("record_all", tmp_path)
    code = ("import sys, time; from ked_twin.analysis import recording as r; "
            "f = r._imu_fast; r.PROGRESS_S = 0.5; "
            "r._imu_fast = lambda raw: (time.sleep(1e-3), f(raw))[1]; "
            "from ked_twin import close_loop; "
            f"sys.exit(close_loop.main([{str(bag)!r}, '--json', {str(tmp_path / 'r.json')!r}, "
            "'--no-figures']))")
    p = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True,
                         stdout=subprocess.DEVNULL)
    assert p.stderr is not None
    try:
        first = p.stderr.readline()
        reading = p.poll() is None and not (tmp_path / "r.json").exists()
    finally:
        p.kill()
        p.wait()
    assert first.startswith(f"reading {bag}: ") and " % of " in first, first
    assert reading
