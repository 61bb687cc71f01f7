"""_cli.fast_discovery, without ROS: a FIFO planted at the profile's predictable name does not
block a node's start, a name taken by what is not ours leaves no file per start behind, and
KED_TWIN_FAST_DISCOVERY=0 leaves Fast DDS alone."""

from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path

import pytest

from ked_twin.nodes import _cli

PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


@pytest.fixture
def tmpdir_env(tmp_path, monkeypatch) -> Path:
    """The temp directory is tmp_path, no profile named, Fast DDS the RMW; every variable
    fast_discovery sets is restored afterwards."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    monkeypatch.delenv("XDG_RUNTIME_DIR", raising=False)
    monkeypatch.delenv("KED_TWIN_FAST_DISCOVERY", raising=False)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    for v in PROFILE_VARS:
        monkeypatch.setenv(v, "")  # recorded, so what fast_discovery sets is undone
    return tmp_path


def call_promptly(timeout: float = 5.0):
    """fast_discovery() in a thread: its result, or fail if it is still blocked after timeout."""
    out: list = []
    th = threading.Thread(target=lambda: out.append(_cli.fast_discovery()), daemon=True)
    th.start()
    th.join(timeout)
    if th.is_alive():
        path = _cli.profile_path()
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)  # a writer: the blocked open returns
        os.close(fd)
        th.join(timeout)
        pytest.fail(f"fast_discovery blocked on the FIFO {path}")
    return out[0]


def test_a_fifo_at_the_profile_name_does_not_block(tmpdir_env):
    path = Path(_cli.profile_path())
    assert path.parent == tmpdir_env
    os.mkfifo(path)
    got = call_promptly()
    if got is not None:  # ours to replace (tmp_path is not sticky): now a plain profile file
        assert got == str(path) and path.is_file()
        assert path.read_text() == _cli.FAST_DDS_PROFILE
        assert os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] == got
    leftovers = [p.name for p in tmpdir_env.iterdir() if p != path]
    assert leftovers == []


def test_a_name_taken_leaves_no_file_behind(tmpdir_env):
    """The name held by what cannot be replaced (a directory here; another user's file in a
    sticky /tmp): Fast DDS's defaults, and no new file at each start."""
    path = Path(_cli.profile_path())
    path.mkdir()
    for _ in range(3):
        assert call_promptly() is None
    assert [p.name for p in tmpdir_env.iterdir()] == [path.name]
    assert not any(os.environ.get(v) for v in PROFILE_VARS)


def test_a_profile_under_xdg_runtime_dir(tmpdir_env, monkeypatch):
    run = tmpdir_env / "run"
    run.mkdir(mode=0o700)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(run))
    got = call_promptly()
    assert got is not None and Path(got).parent == run
    assert Path(got).read_text() == _cli.FAST_DDS_PROFILE
    for v in PROFILE_VARS:  # another process starting: the file is reused as it is
        monkeypatch.setenv(v, "")
    assert call_promptly() == got
    assert [p.name for p in run.iterdir()] == [Path(got).name]


def test_opt_out_leaves_fast_dds_alone(tmpdir_env, monkeypatch):
    monkeypatch.setenv("KED_TWIN_FAST_DISCOVERY", "0")
    assert call_promptly() is None
    assert not any(os.environ.get(v) for v in PROFILE_VARS)
    assert list(tmpdir_env.iterdir()) == []
