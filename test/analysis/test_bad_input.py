"""close_loop on broken recordings: one line and exit 2, or correct handling said in notes."""

import json
import subprocess
import sys

import pytest

from ked_twin.analysis.recording import RecordingError, read_recording

from .bad_bags import make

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
