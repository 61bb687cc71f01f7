"""The one main() every node shares: --help, rclpy init, spin, clean shutdown (as ros2/demos)."""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import hashlib
import math
import os
import re
import signal
import stat
import sys
import tempfile
import textwrap
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidNamespaceException,
    InvalidNodeNameException,
    InvalidTopicNameException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

try:
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - another rclpy layout
    RCLError = RuntimeError  # type: ignore[misc,assignment]

from ..model.machine import ConfigError, Machine, load_machine

SPIN_WAIT_S = 0.25  # s, the longest a node waits before it rechecks for shutdown
CLEANUP_S = 10.0    # s, the longest the middleware's clean-up may take once a node stops
ANNOUNCE_PERIOD_NS = 250_000_000  # a participant's announcement period (Fast DDS's is 3 s)
FAST_DDS_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- ked_twin: announce the participant every 0.25 s (Fast DDS: 3 s); see _cli.fast_discovery -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="ked_twin_participant" is_default_profile="true">
      <rtps><builtin><discovery_config>
        <leaseAnnouncement><sec>0</sec><nanosec>{ANNOUNCE_PERIOD_NS}</nanosec></leaseAnnouncement>
      </discovery_config></builtin></rtps>
    </participant>
  </profiles>
</dds>
"""


@dataclass(frozen=True)
class Decl:
    """One parameter as a node declares it (declare_table) and --help shows it: one table per
    node, so the help cannot leave out or misstate what the node declares."""

    name: str
    default: object
    descriptor: ParameterDescriptor
    check: Callable[[str, object], str | None] | None = None
    default_text: str = ""  # --help's word for a default the node finds out (the machine's)


# what rclpy declares on every node by itself (shown by --help too)
ROS_OWN = (
    Decl("use_sim_time", False, ParameterDescriptor(
        description="rclpy's: run on /clock (a bag_player --clock) instead of the wall clock")),
    Decl("start_type_description_service", True, ParameterDescriptor(
        description="rclpy's: offer ~/get_type_description", read_only=True)),
)
MACHINE_CONFIG = Decl("machine_config", "", ParameterDescriptor(
    description="machine YAML ('' = the nominal machine)", read_only=True))


class _Stop:
    """SIGINT and SIGTERM, however many arrive: the first asks the spin loop to stop, the rest
    are noted and ignored. A terminal's Ctrl-C under `ros2 launch` sends SIGINT twice (the
    terminal's to the process group, launch's forwarded one); rclpy's own handler turns the
    second into a KeyboardInterrupt inside destroy_node(), a traceback and exit -2."""

    def __init__(self) -> None:
        self.signals = 0
        self.executor = None

    def __call__(self, _signum: int, _frame: object) -> None:
        self.signals += 1
        if self.executor is not None:
            self.executor.wake()  # out of the wait at once, not at the next SPIN_WAIT_S

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self)


def profile_path() -> str:
    """Where fast_discovery writes its profile: $XDG_RUNTIME_DIR when it is this user's
    directory (no one else can plant a file there), else the temp directory, under a name of
    this user's and this profile text's."""
    digest = hashlib.sha1(FAST_DDS_PROFILE.encode()).hexdigest()[:12]
    base = os.environ.get("XDG_RUNTIME_DIR", "")
    try:
        st = os.stat(base) if base else None
    except OSError:
        st = None
    if st is None or not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
        base = tempfile.gettempdir()
    return os.path.join(base, f"ked_twin_fastdds_{os.getuid()}_{digest}.xml")


def _is_our_profile(path: str) -> bool:
    """path is a regular file of ours holding FAST_DDS_PROFILE; checked by lstat before it is
    opened, and opened without following a link or waiting (a FIFO planted at the name must
    not block the node's start)."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid():
            return False
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fst = os.fstat(fd)
        if not stat.S_ISREG(fst.st_mode) or (fst.st_dev, fst.st_ino) != (st.st_dev, st.st_ino):
            return False
        want = FAST_DDS_PROFILE.encode()
        return os.read(fd, len(want) + 1) == want
    except OSError:
        return False
    finally:
        os.close(fd)


def fast_discovery() -> str | None:
    """Have Fast DDS announce this process's participant every 0.25 s, not every 3 s; the
    profile file used, or None: another RMW, a profile of the user's own, the opt-out
    KED_TWIN_FAST_DISCOVERY=0, or the profile's name taken by a file that is not ours (then
    Fast DDS's defaults, said in one line on stderr).

    A participant that joins later (a recorder, `ros2 topic echo`) is, about one time in four,
    not answered at once on loopback: it learns of the twin's participant only at that one's
    next periodic announcement, so it saw nothing for up to 3 s (the recorder's lost first
    ~2.4 s). Every node of the twin announcing every 0.25 s bounds that wait; loopback traffic
    stays a few hundred bytes per participant per announcement."""
    if os.environ.get("KED_TWIN_FAST_DISCOVERY", "").strip() == "0":
        return None
    rmw = os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if not rmw.startswith("rmw_fastrtps") or any(
            os.environ.get(v) for v in ("FASTDDS_DEFAULT_PROFILES_FILE",
                                        "FASTRTPS_DEFAULT_PROFILES_FILE")):
        return None
    path = profile_path()
    if not _is_our_profile(path):  # written again, whole or not at all (nodes start together)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix="ked_twin_fastdds_",
                                       suffix=".xml")
            with os.fdopen(fd, "w") as f:
                f.write(FAST_DDS_PROFILE)
            os.replace(tmp, path)  # refused over another user's file in a sticky /tmp
        except OSError as e:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)  # no file left behind per start
            print(f"ked_twin: Fast DDS discovery profile not used ({path}: {e.strerror or e}); "
                  f"participants announce every 3 s", file=sys.stderr)
            return None
    for v in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):  # 2.x, 3.x
        os.environ[v] = path
    return path


def run_node(make: Callable[[argparse.Namespace], Node], parser: argparse.ArgumentParser,
             args: list[str] | None = None) -> int:
    """Parse the non-ROS arguments, then spin the node make() returns until SIGINT/SIGTERM.

    Exit status 0 on any number of signals (no traceback), 2 for a bad start-up value, or the
    node's `exit_code`.
    """
    argv = sys.argv if args is None else args
    try:
        ns = parser.parse_args(remove_ros_args(argv)[1:])
    except RCLError as e:  # a missing or broken --params-file, a trailing -p: one line
        print(f"{parser.prog}: {ros_args_error(e)}", file=sys.stderr)
        return 2
    profile = fast_discovery()  # before rclpy.init: Fast DDS reads its profile there
    stop = _Stop()
    stop.install()
    # our handlers, not rclpy's: those re-raise SIGINT as KeyboardInterrupt wherever the main
    # thread happens to be (a second Ctrl-C in the middle of destroy_node)
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as e:
        print(f"{parser.prog}: {ros_args_error(e)}", file=sys.stderr)
        return 2
    node = None
    executor = None
    code = 0
    try:
        node = make(ns)
        if profile is not None:  # once: the participant's settings are not Fast DDS's own
            node.get_logger().info(f"Fast DDS profile {profile}: participant announced every "
                                   f"{ANNOUNCE_PERIOD_NS / 1e9:g} s (KED_TWIN_FAST_DISCOVERY=0: "
                                   f"Fast DDS's defaults)")
        warn_unknown_parameters(node, argv)
        executor = rclpy.get_global_executor()
        executor.add_node(node)
        stop.executor = executor
        while executor.context.ok() and not stop.signals:
            # a bounded wait: a node without timers (ked_params) still rechecks for a stop
            executor.spin_once(timeout_sec=SPIN_WAIT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 0 if e.code is None else 2
        if e.code is not None and not isinstance(e.code, int):
            print(e.code, file=sys.stderr)
    except (ParameterException, StartupError, InvalidTopicNameException,
            InvalidNamespaceException, InvalidNodeNameException) as e:
        # a bad start-up value or name: one line, exit 2
        print(f"{parser.prog}: {str(e).splitlines()[0]}", file=sys.stderr)
        code = 2
    except Exception:
        if rclpy.ok() and not stop.signals:
            raise
        # the context went down while a callback was publishing: that callback's error is the
        # shutdown's, not a failure
    finally:
        stop.executor = None
        if node is not None:
            if executor is not None:  # as rclpy.spin ends: its wait set no longer holds the node
                executor.remove_node(node)
            code = getattr(node, "exit_code", code) or code
            finish = getattr(node, "finish", None)
            if callable(finish):  # the node's own data first, however long that takes
                finish()
        with bounded_cleanup(parser.prog, code):
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        # a late signal must not kill the interpreter while it exits (it would restore SIG_DFL)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    return code


@contextlib.contextmanager
def bounded_cleanup(prog: str, code: int, seconds: float = CLEANUP_S) -> Iterator[None]:
    """Within: the middleware's clean-up (destroy_node, shutdown), given `seconds`. A DDS
    participant's teardown can deadlock while other processes start and stop beside it
    (eProsima/Fast-DDS#6193; here a param_node once sat in rclpy's destroy_node 20 s after
    SIGTERM): then the process says so and exits with `code`, as nothing of the node's is left
    to lose. Where the hang holds the GIL, faulthandler's own thread dumps the stacks and
    exits with status 1 a little later."""
    def give_up() -> None:
        print(f"{prog}: the middleware's clean-up did not end within {seconds:g} s of the "
              "stop (a DDS teardown deadlock); exiting without it", file=sys.stderr,
              flush=True)
        os._exit(code)

    timer = threading.Timer(seconds, give_up)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(seconds + 5.0, exit=True)
    try:
        yield
    finally:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()


def ros_args_error(e: Exception) -> str:
    """rcl's argument error as one line, without its source locations."""
    text = " ".join(str(e).split())
    return re.sub(r",? at /\S+:\d+", "", text).rstrip(" ,")


def _params_files(argv: list[str]) -> list[str]:
    """The --params-file paths in argv's --ros-args sections."""
    out, ros = [], False
    for i, a in enumerate(argv):
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def _node_key_matches(key: str, fqn: str) -> bool:
    """A params file's node key (`ked_sim`, `/line2/ked_sim`, `/**`, `/**/ked_sim`, `ns/*`)
    against a fully-qualified node name, as rcl matches them."""
    k = key if key.startswith("/") else "/" + key
    rx = re.escape(k).replace(r"/\*\*", "(/.*)?").replace(r"\*", "[^/]*")
    return re.fullmatch(rx, fqn) is not None


QOS_OVERRIDES = "qos_overrides."  # rclpy's prefix of the QoS override parameters (not ours)


def warn_unknown_parameters(node: Node, argv: list[str]) -> None:
    """One warning for values given to this node that it does not have (`-p warn_nmrse:=..`,
    a misspelled name in a params file: silently unused otherwise), and one for a params file
    with no section for this node (a wrong node key)."""
    import yaml

    known = sorted(n for n in node._parameters if not n.startswith(QOS_OVERRIDES))
    unknown = sorted(n for n in node._parameter_overrides
                     if n not in node._parameters and not n.startswith(QOS_OVERRIDES))
    log = node.get_logger()
    if unknown:
        log.warning(f"unknown parameter(s) {', '.join(unknown)} ignored; "
                    f"{node.get_name()} has: {', '.join(known)}")
    fqn = node.get_fully_qualified_name()
    for path in _params_files(argv):
        try:
            with open(path) as f:
                doc = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue  # rcl has read it; what it cannot read stopped the start
        keys = [str(k) for k in doc] if isinstance(doc, dict) else []
        if not any(_node_key_matches(k, fqn) for k in keys):
            log.warning(f"{path} has no section for {fqn} (it has: {', '.join(keys) or 'none'}); "
                        f"nothing in it is used: its top-level key is the node's name, or /**")


class StartupError(Exception):
    """A start-up value (-p, --params-file) that cannot be taken: one line, exit status 2."""


def declare(node: Node, name: str, default: object, descriptor: ParameterDescriptor,
            check: Callable[[str, object], str | None] | None = None) -> Parameter:
    """Declare a parameter as the runtime set takes values: an integer given for a double
    (`-p camshaft_speed_rpm:=300`, a params file) is that double, and a start-up value out of
    the descriptor's range or refused by check(name, value) (a reason, or None) is a
    StartupError naming the parameter and the range."""
    overrides = node._parameter_overrides  # rclpy keeps -p and --params-file values here
    given = overrides.get(name)
    if given is not None:
        v = given.value
        if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
            v = float(v)
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, v)
        why = check(name, v) if check is not None else None
        if why is None and descriptor.floating_point_range and isinstance(default, float):
            r = descriptor.floating_point_range[0]
            why = why_not_in(name, v, r.from_value, r.to_value, "")
        if why is None and descriptor.integer_range and isinstance(default, int) \
                and isinstance(v, int):
            r = descriptor.integer_range[0]
            why = why_not_in(name, v, r.from_value, r.to_value, "")
        if why:
            raise StartupError(f"{why} (start-up value)")
    return node.declare_parameter(name, default, descriptor)


def set_own(node: Node, name: str, value: object) -> None:
    """Set a parameter whose value the node itself owns: a read-only one that reports what
    the node runs (model.J2 after flywheel_inertia), or a mirror that refuses outside sets
    (the on-set callback sees `node.setting_own` True)."""
    node.setting_own = True  # type: ignore[attr-defined]
    try:
        r = node._set_parameters_atomically_common(
            [Parameter(name, value=value)], descriptors={name: node.describe_parameter(name)})
    finally:
        node.setting_own = False  # type: ignore[attr-defined]
    if not r.successful:
        raise RuntimeError(f"{name}: {r.reason}")


def owned_by(node: Node, owner: str,
             names: Iterable[str]) -> Callable[[list[Parameter]], SetParametersResult]:
    """An on-set callback for node: outside sets of names are refused with the node that owns
    them (`ros2 param set /ked_sim camshaft_speed_rpm 400` says to set it on /ked_params)."""
    mine = frozenset(names)

    def refuse(params: list[Parameter]) -> SetParametersResult:
        if getattr(node, "setting_own", False):
            return SetParametersResult(successful=True)
        for p in params:
            if p.name in mine:
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} is owned by {owner}; this node only shows the value it runs: "
                    f"ros2 param set {owner} {p.name} {p.value}"))
        return SetParametersResult(successful=True)
    return refuse


def declare_table(node: Node, table: Iterable[Decl], skip: Iterable[str] = ()) -> None:
    """Declare the table's parameters in its order (see declare), but those in skip: the node
    declares them itself, with the same Decl (declare_one), once their default is known."""
    left_out = set(skip)
    for p in table:
        if p.name not in left_out:
            declare(node, p.name, p.default, p.descriptor, p.check)


def declare_one(node: Node, table: Iterable[Decl], name: str,
                default: object | None = None) -> Parameter:
    """Declare parameter name of the table, with another default if given (the machine's J2)."""
    p = next(p for p in table if p.name == name)
    return declare(node, name, p.default if default is None else default, p.descriptor, p.check)


_TYPES = {bool: "bool", int: "integer", float: "double", str: "string"}


def describe(p: Decl) -> str:
    """One parameter for --help: name (type, default, range, start-up/runtime): description."""
    d = p.descriptor
    facts = [_TYPES.get(type(p.default), type(p.default).__name__),
             f"default {p.default_text or repr(p.default)}"]
    if d.floating_point_range:
        r = d.floating_point_range[0]
        # a bound the check refuses is open: flywheel_inertia is (0, 10], as check_runtime says
        lo = "(" if p.check is not None and p.check(p.name, r.from_value) else "["
        hi = ")" if p.check is not None and p.check(p.name, r.to_value) else "]"
        facts.append(f"range {lo}{r.from_value:g}, {r.to_value:g}{hi}")
    elif d.integer_range:
        r = d.integer_range[0]
        facts.append(f"range [{r.from_value}, {r.to_value}]")
    facts.append("read-only" if d.read_only else "settable while it runs")
    text = f"{p.name} ({', '.join(facts)}): {d.description}"
    if d.additional_constraints:
        text += f"; {d.additional_constraints}"
    return textwrap.fill(text, 98, initial_indent="  ", subsequent_indent="      ")


def help_text(parameters: Sequence[Decl] = (),
              interfaces: Sequence[tuple[str, str, str, str]] = ()) -> str:
    """The parameters (the node's table, then rclpy's own) and the interfaces, each
    (kind, name, type, what), as --help's epilog."""
    out = []
    if parameters:
        out.append("parameters (-p NAME:=VALUE after --ros-args; read-only ones only there, "
                   "the others also by ros2 param set):")
        out += [describe(p) for p in (*parameters, *ROS_OWN)]
    if interfaces:
        out.append("topics and services (relative names: in the node's namespace):")
        out += [textwrap.fill(f"{kind} {name} ({typ}): {what}", 98, initial_indent="  ",
                              subsequent_indent="      ") for kind, name, typ, what in interfaces]
    out.append("ROS arguments go after --ros-args (e.g. -p name:=value, -r from:=to, "
               "--params-file FILE).")
    return "\n".join(out)


def parser_for(prog: str, description: str, parameters: Sequence[Decl] = (),
               interfaces: Sequence[tuple[str, str, str, str]] = ()) -> argparse.ArgumentParser:
    """The node's argument parser; --help lists its parameters and interfaces (help_text)."""
    return argparse.ArgumentParser(
        prog=prog, description=description, epilog=help_text(parameters, interfaces),
        formatter_class=argparse.RawDescriptionHelpFormatter)


def machine_parameter(node: Node) -> Machine:
    """Declare the read-only `machine_config` parameter and load that machine ('' = nominal).

    A file that cannot be used is one logged line and exit status 2, not a traceback.
    """
    declare_one(node, (MACHINE_CONFIG,), "machine_config")
    try:
        return load_machine(node.get_parameter("machine_config").value or None)
    except ConfigError as e:
        node.get_logger().error(str(e))
        raise SystemExit(2) from None


def startup(description: str, lo: float, hi: float) -> ParameterDescriptor:
    """A read-only parameter read once at start, its range enforced by the middleware."""
    if isinstance(lo, int) and isinstance(hi, int):
        return ParameterDescriptor(description=description, read_only=True,
                                   integer_range=[IntegerRange(from_value=lo, to_value=hi,
                                                               step=1)])
    return ParameterDescriptor(description=description, read_only=True,
                               floating_point_range=[FloatingPointRange(
                                   from_value=float(lo), to_value=float(hi), step=0.0)])


def integers_as_doubles(names: Iterable[str]) -> Callable[[list[Parameter]], list[Parameter]]:
    """A pre-set callback: an integer for one of these double parameters (what
    `ros2 param set node p 400` sends) becomes the double it stands for."""
    doubles = frozenset(names)

    def convert(params: list[Parameter]) -> list[Parameter]:
        return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if p.name in doubles and p.type_ == Parameter.Type.INTEGER else p
                for p in params]
    return convert


def why_not_in(name: str, value: object, lo: float, hi: float, unit: str,
               lo_open: bool = False) -> str | None:
    """Why value is no number in [lo, hi] (or (lo, hi]), or None when it is one."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} must be a number{f' ({unit})' if unit else ''}, got {type(value).__name__}"
    if not math.isfinite(value):
        return f"{name} must be finite, got {value}"
    if not (lo < value if lo_open else lo <= value) or not value <= hi:
        unit = f" {unit}" if unit else ""
        return f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}]{unit}, got {value}"
    return None
