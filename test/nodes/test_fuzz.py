"""Message handling and the configuration loader under random input: nothing escapes."""

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from ked_twin.model.machine import DEFAULT_CONFIG, ConfigError, machine_from_dict
from ked_twin.nodes.comparator_node import ComparatorNode
from ked_twin.nodes.messages import ImuCdr, TimeReferenceCdr, imu, time_reference

from .rosutil import ros_context

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def comparator():
    with ros_context():
        node = ComparatorNode()
        yield node
        node.destroy_node()


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400))
def test_comparator_survives_any_bytes(comparator, raw):
    """Random bytes: each message that does not parse is counted as malformed, exactly once;
    none raises into the executor."""
    from ked_twin.nodes import messages as msgs

    bad0 = comparator.bad_messages
    comparator._accel(raw)
    comparator._on_tacho(raw)
    comparator._cut()
    expect_bad = 0
    for parse in (msgs.ImuCdr.parse, msgs.TimeReferenceCdr.parse):
        try:
            parse(raw)
        except Exception:
            expect_bad += 1
    assert comparator.bad_messages - bad0 == expect_bad


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 2e9), st.floats(-1e5, 1e5), st.text(max_size=40))
def test_cdr_readers_match_rclpy(t, a, frame):
    ts, x = ImuCdr.parse(serialize_message(imu(t, a, frame)))
    assert x == a and abs(ts - t) < 1e-6
    assert abs(TimeReferenceCdr.parse(serialize_message(time_reference(t))) - t) < 1e-6


RAW = yaml.safe_load(DEFAULT_CONFIG.read_text())
leaf = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True),
                 st.text(max_size=5))


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(RAW)), st.data())
def test_config_loader_says_config_error_or_works(section, data):
    d = yaml.safe_load(DEFAULT_CONFIG.read_text())
    value = d[section]
    if isinstance(value, dict) and value:
        key = data.draw(st.sampled_from(sorted(value)))
        value[key] = data.draw(leaf)
    elif isinstance(value, list) and value:
        i = data.draw(st.integers(0, len(value) - 1))
        value[i] = data.draw(st.one_of(leaf, st.dictionaries(st.text(max_size=8), leaf)))
    else:
        d[section] = data.draw(leaf)
    try:
        machine_from_dict(d)
    except ConfigError as e:
        assert str(e) and "\n" not in str(e)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60))
def test_player_message_class_refuses_or_resolves(msgtype):
    from ked_twin.nodes.bag_player import BagError, message_class

    try:
        cls = message_class(msgtype)
    except BagError as e:
        assert "\n" not in str(e)
    else:
        assert cls.__module__.split(".")[0] == msgtype.split("/")[0]


@pytest.fixture(scope="module")
def sound_bag(tmp_path_factory):
    from ked_twin.plant.bagio import write_bag
    from ked_twin.plant.plant import PlantConfig, simulate

    path = tmp_path_factory.mktemp("fuzz") / "sound"
    rec = simulate(PlantConfig(rpm=300.0, cycles=1, fs=2500.0, seed=4))
    return write_bag(rec, path)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_player_survives_corrupted_storage(comparator, sound_bag, tmp_path_factory, data):
    """Bytes of the storage file overwritten at random: the player opens and plays what it can,
    or says why not (BagError at open, exit code 2 mid-way); nothing escapes its thread."""
    import shutil

    bag = tmp_path_factory.mktemp("corrupt") / "bag"
    shutil.copytree(sound_bag, bag)
    f = next(bag.glob("*.mcap"))
    raw = bytearray(f.read_bytes())
    for _ in range(data.draw(st.integers(1, 20))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] = data.draw(st.integers(0, 255))
    f.write_bytes(bytes(raw))
    _plays_or_refuses(bag)


def _plays_or_refuses(bag) -> None:
    """The player on bag refuses it at open (a one-line BagError) or plays it to the end
    (exit code 0, or 2 where it met damage), in the ROS context the comparator fixture holds."""
    from ked_twin.nodes.bag_player import BagError, PlayerNode

    try:
        node = PlayerNode(str(bag), rate=1000.0, exit_when_done=False)
    except BagError as e:
        assert "\n" not in str(e)
        return
    try:
        assert node.done.wait(30), "the player hung"
        assert node.exit_code in (0, 2)
    finally:
        node.destroy_node()


def test_player_survives_a_damaged_first_chunk(comparator, sound_bag, tmp_path):
    """The case the fuzz above found: one byte of the first chunk's length changed, so that
    reading a topic's first message (its size sets the publisher's depth) raised rosbags'
    ReaderError out of the player's constructor."""
    import shutil

    bag = tmp_path / "bag"
    shutil.copytree(sound_bag, bag)
    f = next(bag.glob("*.mcap"))
    raw = bytearray(f.read_bytes())
    raw[2532] = 1
    f.write_bytes(bytes(raw))
    _plays_or_refuses(bag)
