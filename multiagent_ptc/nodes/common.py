# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
What the nodes share: topic names, QoS, stamps, parameters, and the process wrapper.

Topic names, relative to the node's namespace (users and tools rely on them; followers are numbered
1..N as in the paper); with no namespace (the default) they are these, under ``NS`` (``team
--namespace NS``, ``-r __ns:=NS``) ``NS/leader/reference`` and so on:
  /leader/reference            sensor_msgs/JointState  y_d (position), y_d' (velocity), every step
  /clock                       rosgraph_msgs/Clock     simulated time t_k (lockstep mode)
  /follower_<i>/joint_states   sensor_msgs/JointState  q_i(t_k), q_i'(t_k), effort = tau_i applied
                                                       over [t_{k-1}, t_k) (zeros at k = 0), every
                                                       step
  /follower_<i>/tau            sensor_msgs/JointState  effort = tau_i transmitted at t_k, only at
                                                       events
  /follower_<i>/diagnostics    diagnostic_msgs/DiagnosticArray
                                                       theta_hat_i, events, last inter-event time
  /recorder/progress           rosgraph_msgs/Clock     t_p: every state and reference up to step p
                                                       is flushed to the bag (lockstep; the leader
                                                       paces by it)
Stamps carry simulated time t_k = k dt (in both modes; core/stamps.py converts each way).
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import re
import signal
import struct
import sys
import threading
import time

from ..core.errors import ConfigError
from ..core.modes import LOCKSTEP, MODE_HELP, MODE_RULE, REALTIME, RUN_MODES
from ..core.stamps import NS_PER_S
from ..core.timekeeping import EXIT_LATE

LEADER_TOPIC = 'leader/reference'
CLOCK_TOPIC = 'clock'
RECORDER_PROGRESS_TOPIC = 'recorder/progress'
#: realtime without ``start_at``: the team's start, wall-clock epoch time of step 0 (a
#: rosgraph_msgs/Clock, transient local), published once by the leader when every follower has
#: reported ready; the followers wait for it. It carries the team's clock, not the control law's
#: information: that flows along the graph's edges only.
START_TOPIC = 'leader/start'
#: seconds between the leader's start decision and step 0, for the start to reach every follower
START_LEAD = 0.5
ROOT_NAMESPACE = '/'


def state_topic(i: int) -> str:
    """Joint states of follower i (1-based)."""
    return f'follower_{i}/joint_states'


def tau_topic(i: int) -> str:
    return f'follower_{i}/tau'


def diagnostics_topic(i: int) -> str:
    return f'follower_{i}/diagnostics'


def in_namespace(topic: str, namespace: str = ROOT_NAMESPACE) -> str:
    """
    Return the absolute name of a relative ``topic`` of a node in ``namespace``.

    As rclpy resolves it (the names above have no ``~`` and no substitution), for whoever reads the
    names without a node: a bag, a test, the launcher.
    """
    return namespace.rstrip('/') + '/' + topic


_NAMESPACE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')
NAME_MAX = 247  # rmw: a full topic or service name has at most 255 - 8 characters
# the longest name rclpy gives a node's own topics and services (a parameter service)
LONGEST_NODE_NAME = 'set_parameters_atomically'


def check_namespace(text: str | None, agents: int = 1) -> str:
    """
    Return a team's namespace as ``__ns`` takes it.

    Absolute (a missing leading ``/`` is added), or the root for None, "" and "/"; ConfigError
    unless it is ``/``-separated tokens of letters, digits and underscores, none starting with a
    digit (ROS's rule), short enough that every name of a team of ``agents`` followers under it
    (``NS/follower_<agents>/set_parameters_atomically`` the longest) fits in :data:`NAME_MAX`.
    """
    if text is None or text.strip() in ('', ROOT_NAMESPACE):
        return ROOT_NAMESPACE
    ns = text.strip() if text.strip().startswith('/') else '/' + text.strip()
    if not _NAMESPACE.match(ns):
        raise ConfigError(
            'namespace',
            'must be names of letters, digits and _ separated by /, none '
            'starting with a digit (e.g. /team_a)',
            text,
        )
    longest = f'{ns}/follower_{agents}/{LONGEST_NODE_NAME}'
    if len(longest) > NAME_MAX:
        room = NAME_MAX - len(longest) + len(ns)
        raise ConfigError(
            'namespace',
            f'must be at most {room} characters: the names under it ({longest[len(ns):]} the '
            f'longest) may have {NAME_MAX} at most',
            text if len(text) <= 40 else f'{text[:37]}... ({len(text)} characters)',
        )
    return ns


_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time right after the 4-byte CDR header


def stamp_of_cdr(data: bytes) -> int:
    """
    Return the nanoseconds of the first field's stamp.

    A std_msgs/Header or builtin_interfaces/Time first.
    """
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * NS_PER_S + nsec


class StateCdr:
    """
    The CDR of one follower's joint states, laid out once; per step only the numbers are written.

    A follower's state message has a fixed frame, fixed joint names and three float64 arrays of
    one length; so its CDR (little-endian XCDR1, the encapsulation rmw serialises with) is built
    once here, every padding byte zero, and :meth:`state` writes the stamp and the position,
    velocity and effort in place at their offsets. The bytes deserialise to the JointState that
    would have been published, without a Python message or its conversion per step. ``message``
    is that state (any stamp and values); the layout is checked once by deserialising against it.
    :meth:`read` is the other way: a received message of this layout, read without a message.
    """

    def __init__(self, message):
        import numpy as np
        from rclpy.serialization import deserialize_message

        names, n = list(message.name), len(message.name)
        lengths = {len(message.position), len(message.velocity), len(message.effort)}
        if n == 0 or lengths != {n}:
            raise ValueError('a state has one position, velocity and effort per joint name')
        buf = bytearray(b'\x00\x01\x00\x00')  # CDR_LE encapsulation; alignment counts after it
        fixed = []  # (start, end) of the bytes every state of this layout has: lengths and text

        def align(size: int) -> None:
            buf.extend(bytes(-(len(buf) - 4) % size))

        def u32(value: int) -> None:
            align(4)
            fixed.append([len(buf), len(buf) + 4])
            buf.extend(struct.pack('<I', value))

        def string(text: str) -> None:
            data = text.encode() + b'\x00'
            u32(len(data))
            fixed[-1][1] += len(data)
            buf.extend(data)

        buf.extend(bytes(_STAMP.size))
        string(message.header.frame_id)
        u32(n)
        for name in names:
            string(name)
        offsets = []
        for _ in range(3):  # position, velocity, effort
            u32(n)
            align(8)
            offsets.append(len(buf))
            buf.extend(bytes(8 * n))
        self.buf, self.n, self.offsets = buf, n, offsets
        self.frame_id, self.names = message.header.frame_id, names
        # a received state's position and velocity are where this one's are if these bytes match
        # (the effort, last, may have any length); its padding may hold anything
        self.read_end = offsets[1] + 8 * n
        self.fixed = [(a, bytes(buf[a:b])) for a, b in fixed if b <= self.read_end]
        self.arrays = [np.frombuffer(buf, '<f8', n, offset) for offset in offsets]
        m = message
        check = deserialize_message(self.state(0, m.position, m.velocity, m.effort), type(m))
        check.header.stamp = m.header.stamp
        if check != m:
            raise RuntimeError("the state's CDR layout does not deserialise to its message")

    def state(self, ns: int, position, velocity, effort) -> bytes:
        """Return the CDR of the state stamped ``ns`` (nanoseconds) with these values."""
        _STAMP.pack_into(self.buf, 4, *divmod(ns, NS_PER_S))
        p, v, e = self.arrays
        p[:], v[:], e[:] = position, velocity, effort
        return bytes(self.buf)

    def read(self, data: bytes):
        """
        Return (stamp ns, position, velocity) of a received CDR message of this layout.

        None unless it is one: little-endian CDR with this frame, these names and this many
        positions and velocities (then the message, deserialised, says the same). The arrays are
        read-only views of ``data``.
        """
        import numpy as np

        if len(data) < self.read_end or data[:2] != b'\x00\x01':
            return None
        for start, want in self.fixed:
            if data[start:start + len(want)] != want:  # fmt: skip
                return None
        p, v = self.offsets[0], self.offsets[1]
        return (
            stamp_of_cdr(data),
            np.frombuffer(data, '<f8', self.n, p),
            np.frombuffer(data, '<f8', self.n, v),
        )


def message_class(type_name: str):
    """
    Return the Python class of an installed message type.

    Such as ``sensor_msgs/msg/JointState``.
    """
    import importlib

    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def deserialize(data: bytes, cls):
    """Return the message of class ``cls`` that the CDR bytes ``data`` hold (rclpy's reader)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, cls)


def set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, NS_PER_S)


def ns_of(stamp) -> int:
    """Convert a builtin_interfaces/Time to nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


#: Liveliness lease (seconds) offered by the followers' joint-state publishers, automatic
#: liveliness. A process killed without a goodbye (SIGKILL, power loss) is known to be gone this
#: long after its last assertion; DDS discovery alone notices only when its participant lease (20 s
#: in Fast DDS by default) runs out. The leader asks for it to tell a dead follower from one that
#: is blocked waiting for it. A subscription that does not ask keeps the infinite lease, which
#: matches any offer.
LIVELINESS_LEASE = 1.0

#: Seconds a lockstep leader that waits only for the recorder hears no newer flushed step before
#: it takes the recorder for gone, whether or not DDS has reported its liveliness lapsed: Fast DDS
#: can report a killed peer's writers only when the participant's own lease runs out, and a live
#: recorder that the team waits for has data to flush and reports every ``flush_period``.
RECORDER_SILENCE = 3 * LIVELINESS_LEASE

#: The longest lockstep ``flush_period`` of the recorder: half :data:`RECORDER_SILENCE`, so that a
#: live recorder always reports within it.
LOCKSTEP_FLUSH_MAX = RECORDER_SILENCE / 2


def liveliness_lapsed(info) -> bool:
    """
    Whether a liveliness event (rclpy's QoSLivelinessChangedInfo) says a writer's lease ran out.

    Its process was killed (or stopped): no live writer is left and one is counted not alive. A
    writer that ended cleanly is unmatched instead (``alive_count`` falls, ``not_alive_count``
    does not): its node exited, which its exit code tells.
    """
    return info.alive_count == 0 and info.not_alive_count > 0


#: Default ``startup_timeout`` (seconds) of the leader and the followers: how long a node waits for
#: its peers at start. The recorder, which has no such parameter, uses it as its start-up bound
#: (:func:`wait_limit`).
STARTUP_TIMEOUT = 60.0

#: Default ``timeout`` of the leader and the followers (seconds without input or progress).
TIMEOUT = 10.0

#: Default ``realtime_nice`` of the team's nodes: in realtime every thread of a node asks for this
#: nice value (CFS weight ~9x a normal process's), so that other work on the machine (a build, a
#: browser, a test's busy loop) takes less of its time; the control loop's thread runs at
#: ``realtime_priority`` on top where permitted.
REALTIME_NICE = -10

#: Default ``realtime_priority`` of the leader and the followers: the SCHED_FIFO priority of a
#: realtime node's control loop thread, ros2_control's default for its control thread (1..99).
REALTIME_PRIORITY = 50
REALTIME_PRIORITY_MAX = 99
REALTIME_PRIORITY_RULE = (
    f'must be a whole number in 0..{REALTIME_PRIORITY_MAX} (0: normal scheduling)'
)


def realtime_priority_ok(value: int) -> bool:
    """Whether ``value`` is a ``realtime_priority`` (the parameter, ``--realtime-priority``)."""
    return 0 <= value <= REALTIME_PRIORITY_MAX


#: Default ``window`` of every node: the steps the leader may run ahead of the slowest follower.
WINDOW = 50

#: Default ``diagnostics_period`` of a follower (simulated seconds between diagnostics).
DIAGNOSTICS_PERIOD = 0.1


def wait_limit(timeout: float, startup_timeout: float, starting: bool) -> float:
    """
    Return the seconds a node waits without input (progress, messages) before it fails.

    ``timeout``; while the team is still ``starting`` at least ``startup_timeout``: its nodes end
    their start-up waits at different moments, and in lockstep the leader holds the team at its
    window until the slowest follower has reported once (``RunAhead.startup_steps``).
    """
    return max(timeout, startup_timeout) if starting else timeout


def qos_profile(depth: int, lease: float | None = None):
    """
    Reliable, transient-local, keep-last ``depth``: the QoS of every topic of a run.

    ``lease``: automatic liveliness with this lease in seconds (offered by a publisher, asked for
    by a subscription, which needs lease >= the offered one to match); None keeps the infinite
    default.

    Transient local because a publisher's matched-subscriber count cannot tell who matched: an
    outside subscriber (``ros2 topic echo``, a test's probe) can make the count complete while an
    in-neighbour's reader has not matched yet, and a volatile writer's first samples would then
    never reach it. With transient local the late reader gets the writer's history (``depth``
    samples, :attr:`~multiagent_ptc.core.runahead.RunAhead.topic_depth`). The run-ahead window
    bounds every queue in lockstep.
    """
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    if lease is not None:
        from rclpy.duration import Duration

        qos.liveliness = LivelinessPolicy.AUTOMATIC
        qos.liveliness_lease_duration = Duration(nanoseconds=int(round(lease * NS_PER_S)))
    return qos


def subscription_qos_for(offered, depth: int):
    """
    Return the QoS to record a topic with, adapted to its publishers' offered QoS.

    As rosbag2 does: reliable if every publisher is, transient local if every publisher is,
    keep-last ``depth``.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    local = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if local else DurabilityPolicy.VOLATILE,
    )


def resolve_scenario(path: str) -> str:
    """
    Return a scenario path as given, or a file name under share/config or config/.

    The installed share/config, or the source config/.
    """
    if not path:
        raise ConfigError('scenario', 'parameter is required (a scenario YAML file)')
    if os.path.isfile(path):
        return path
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(
            os.path.join(get_package_share_directory('multiagent_ptc'), 'config', path)
        )
    except Exception:  # not installed in an ament prefix: fall back to the source tree
        pass
    candidates.append(
        os.path.join(
            os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
            'config',
            path,
        )
    )
    for c in candidates:
        if os.path.isfile(c):
            return c
    raise ConfigError(
        'scenario', "file not found (a path, or a name under the package's config/)", path
    )


def peek_parameter(argv: list[str], name: str):
    """
    Return a parameter's value before any node exists; None if it is not given.

    The value of ``-p name:=V`` / ``--param name:=V`` after --ros-args (a string, as given), or in
    a --params-file (as parsed).
    """
    import yaml

    value = None
    in_ros = False
    for idx, a in enumerate(argv):
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a in ('-p', '--param') and idx + 1 < len(argv):
            key, _, val = argv[idx + 1].partition(':=')
            if key == name:
                value = val
        elif in_ros and a == '--params-file' and idx + 1 < len(argv):
            try:
                with open(argv[idx + 1], encoding='utf-8') as f:
                    data = yaml.safe_load(f) or {}
                for section in data.values():
                    params = (
                        (section or {}).get('ros__parameters', {})
                        if isinstance(section, dict)
                        else {}
                    )
                    if name in params and value is None:
                        value = params[name]
            except (OSError, yaml.YAMLError, AttributeError):
                pass
    return value


def peek_int_parameter(argv: list[str], name: str) -> int | None:
    """
    Return :func:`peek_parameter` as an integer (to name the node).

    None if absent or not an integer.
    """
    value = peek_parameter(argv, name)
    if value is None:
        return None
    try:
        return int(value)
    except (TypeError, ValueError):
        return None


class NodeFailure(RuntimeError):
    """A run cannot go on (a neighbour vanished, a timeout, divergence): one line, exit code 1."""

    code = 1  # the process's exit code


class LateRun(NodeFailure):
    """A realtime follower ran to its end but did not keep time: one line, exit code 4."""

    code = EXIT_LATE


class Stopped(Exception):
    """SIGINT/SIGTERM arrived: shut down cleanly, exit code 0."""


class Teardown:
    """
    A deadline on a node's teardown (executor, node, rclpy shutdown).

    Everything the node owns (the bag, the last messages, acknowledged) is done before teardown
    starts; what is left is rclpy's and Fast DDS's own clean-up, which was seen to hang in
    ``destroy_node`` on a loaded machine. If it takes longer than ``LIMIT`` seconds the process
    says so on stderr and exits with the exit code it would have had. That hang can hold the
    interpreter lock, so that no Python thread runs again: ``BACKSTOP`` seconds later the
    stacks go to stderr and a C-library timer (:class:`~.exit_timer.ExitTimer`) exits with that
    code all the same.
    """

    LIMIT = 5.0
    BACKSTOP = 1.0

    def __init__(self, name: str):
        from .exit_timer import ExitTimer

        self.name = name
        self._code = 0
        self._timer = None
        self._hard = ExitTimer()
        self._deadline = None

    @property
    def code(self) -> int:
        return self._code

    @code.setter
    def code(self, value: int) -> None:
        self._code = value
        if self._deadline is not None:  # the pending hard exit takes the new code
            self._hard.arm(max(0.0, self._deadline - time.monotonic()), value)

    def arm(self) -> None:
        if self._timer is None:
            self._timer = threading.Timer(self.LIMIT, self._expire)
            self._timer.daemon = True
            self._timer.start()
            self._deadline = time.monotonic() + self.LIMIT + self.BACKSTOP
            faulthandler.dump_traceback_later(self.LIMIT + self.BACKSTOP / 2, exit=False)
            self._hard.arm(self.LIMIT + self.BACKSTOP, self._code)

    def _expire(self) -> None:
        print(
            f'{self.name}: ROS teardown still running after {self.LIMIT:g} s; exiting (exit code '
            f'{self.code})',
            file=sys.stderr,
            flush=True,
        )
        sys.stdout.flush()
        os._exit(self.code)

    def cancel(self) -> None:
        """
        Teardown is done: no message, no stacks.

        The hard exit stays armed through the interpreter's own exit (which ends DDS objects
        left to the garbage collector) and dies with the process.
        """
        if self._timer is not None:
            self._timer.cancel()
        faulthandler.cancel_dump_traceback_later()


class StopFlag:
    """
    Set by SIGINT/SIGTERM; the nodes' wait loops check it every few tens of milliseconds.

    While ``immediate`` is true (start-up: imports, the scenario, the arms, compiling the control
    law on a cold cache) a signal also raises :class:`Stopped` at once, so a stop never waits for a
    slow start-up; the run loops set it false and poll the flag instead.
    """

    def __init__(self):
        self.event = threading.Event()
        self.immediate = True

    STUCK_AFTER = 10.0  # seconds after a signal: if the process still runs, print where it is

    def _handler(self, *_):
        if not self.event.is_set():
            # a stop that hangs (a node that ignores the flag, DDS teardown) says where, on stderr
            faulthandler.dump_traceback_later(self.STUCK_AFTER, exit=False)
        self.event.set()
        if self.immediate:
            self.immediate = False  # once: the clean-up that follows must not be interrupted
            raise Stopped()

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def check(self) -> None:
        if self.event.is_set():
            raise Stopped()


def stopped_inside(exc: BaseException) -> bool:
    """
    Whether ``exc`` was caused by a :class:`Stopped` raised inside it (a signal during start-up).

    A signal that arrives while a compiled extension runs (rclpy's deserialisation, say) raises
    Stopped inside it, and the extension may turn that into an error of its own that carries
    Stopped as its cause; that is a stop too, not a failure.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, Stopped):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def run_process(body, name: str, argv: list[str] | None = None) -> int:
    """
    Run ``body(args, stop)`` inside an rclpy context; map outcomes to exit codes.

    0: finished or stopped by SIGINT/SIGTERM; 1: NodeFailure; 2: bad scenario or parameter; 4
    (:data:`~multiagent_ptc.core.timekeeping.EXIT_LATE`): a realtime run that did not keep time.
    """
    # a crash in the middleware (SIGSEGV, SIGABRT) leaves the Python stack in the node's log
    faulthandler.enable()
    stop = StopFlag()
    stop.install()  # first: a signal during start-up is a clean stop too
    # Fast DDS publishes synchronously by default in Jazzy (the publishing thread delivers to every
    # matched reader); asynchronous publication measured 1.4x faster for the lockstep team here
    # (benchmarks/lockstep_speed.py). Reliable delivery is the same; a user's setting wins.
    os.environ.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', 'ASYNCHRONOUS')
    try:
        # inside the try: its imports take a while on a loaded machine, and a signal then is a stop
        teardown = stop.teardown = Teardown(name)
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        argv = sys.argv if argv is None else argv
        try:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        except Stopped:
            raise
        except Exception as exc:  # malformed --ros-args
            print(
                f'{name}: error: bad ROS arguments '
                f'({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})',
                file=sys.stderr,
            )
            return 2
    except Stopped:  # before rclpy was up: nothing to shut down
        return 0
    code = 0
    try:
        stop.check()
        body(argv, stop)
    except (Stopped, KeyboardInterrupt):
        code = 0
    except ConfigError as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        code = 2
    except NodeFailure as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        code = exc.code
    except Exception as exc:  # after the kinds above
        if not stopped_inside(exc):
            raise
        code = 0
    finally:
        stop.immediate = False  # a signal during the clean-up below only sets the flag
        teardown.code = code
        teardown.arm()
        try:
            rclpy.shutdown()
        except Exception:  # already shut down
            pass
        teardown.cancel()
    sys.stderr.flush()
    return code


def declare(node, name, default, description=''):
    """
    Declare a parameter.

    The value must have the default's type (an int is accepted for a float).
    """
    from rcl_interfaces.msg import ParameterDescriptor

    value = node.declare_parameter(
        name, default, ParameterDescriptor(description=description, dynamic_typing=True)
    ).value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not type(default):
        kind = {bool: 'a boolean', int: 'an integer', float: 'a number', str: 'a string'}[
            type(default)
        ]
        raise ConfigError(name, f'parameter must be {kind}', value)
    return value


def declare_seconds(node, name, default: float, description='', zero: bool = False) -> float:
    """
    Declare a duration or time parameter (a number).

    Finite and > 0, or >= 0 when ``zero`` (then 0 means "not set"); anything else fails at once
    with one line (exit code 2).
    """
    import math

    value = declare(node, name, float(default), description)
    if not math.isfinite(value) or value < 0 or (value == 0 and not zero):
        raise ConfigError(
            name, f'must be a finite number of seconds {">=" if zero else ">"} 0', value
        )
    return value


def declare_run_parameters(obj, timeout_help: str) -> str:
    """Declare the parameters every team node shares on ``obj``; return the scenario path given."""
    node = obj.node
    path = declare(
        node, 'scenario', '', "scenario YAML file (a path, or a name under the package's config/)"
    )
    obj.mode = declare(node, 'mode', LOCKSTEP, MODE_HELP)
    obj.window = declare(
        node, 'window', WINDOW, 'steps the leader may run ahead of the slowest follower'
    )
    obj.record = declare(node, 'record', False, 'a recorder will subscribe: wait for it')
    obj.startup_timeout = declare_seconds(
        node, 'startup_timeout', STARTUP_TIMEOUT, 'seconds to wait for peers at start'
    )
    obj.timeout = declare_seconds(node, 'timeout', TIMEOUT, timeout_help)
    obj.start_at = declare_seconds(
        node,
        'start_at',
        0.0,
        "realtime: wall-clock epoch seconds to start (0: at the leader's start barrier)",
        zero=True,
    )
    if obj.mode not in RUN_MODES:
        raise ConfigError('mode', MODE_RULE, obj.mode)
    if obj.window < 1:
        raise ConfigError('window', 'must be >= 1', obj.window)
    declare_scheduling(obj)
    return path


def declare_scheduling(obj, control_loop: bool = True) -> None:
    """
    Declare ``realtime_nice`` (and ``realtime_priority``) on ``obj.node``; in realtime, apply nice.

    ``control_loop``: the node runs a realtime control loop (the leader, a follower), whose thread
    :func:`control_loop_priority` raises to ``realtime_priority`` while it paces; the recorder has
    none. ``obj.mode`` must be set.
    """
    node = obj.node
    if control_loop:
        obj.realtime_priority = declare(
            node,
            'realtime_priority',
            REALTIME_PRIORITY,
            'realtime: the SCHED_FIFO priority of the thread that runs the control loop '
            f'(1..{REALTIME_PRIORITY_MAX}; '
            '0: normal scheduling at realtime_nice; needs root, CAP_SYS_NICE or an rtprio limit)',
        )
        if not realtime_priority_ok(obj.realtime_priority):
            raise ConfigError('realtime_priority', REALTIME_PRIORITY_RULE, obj.realtime_priority)
    obj.realtime_nice = declare(
        node,
        'realtime_nice',
        REALTIME_NICE,
        'realtime: the nice value every thread of the node runs at (-20..19; lower needs root or '
        'CAP_SYS_NICE)',
    )
    if not -20 <= obj.realtime_nice <= 19:
        raise ConfigError('realtime_nice', 'must be a whole number in -20..19', obj.realtime_nice)
    if obj.mode == REALTIME:
        run_at_nice(obj.realtime_nice, node.get_logger())


def _threads() -> list[int]:
    """Return the ids of this process's threads (Linux keeps the scheduling per thread)."""
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def run_at_nice(nice: int, logger) -> bool:
    """
    Give every thread of this process (and those it starts later) the nice value ``nice``.

    Linux keeps a nice value per thread, so each of /proc/self/task is set: the middleware's
    threads, which deliver the inputs, as well as the control loop's. Where that is not permitted
    one warning says so and the node goes on at its own priority. Returns whether it was set.
    """
    try:
        for tid in _threads():
            try:
                if os.getpriority(os.PRIO_PROCESS, tid) != nice:
                    os.setpriority(os.PRIO_PROCESS, tid, nice)
            except ProcessLookupError:  # a thread that ended meanwhile
                pass
    except PermissionError:
        logger.warning(
            f'realtime: cannot run at nice {nice} (needs root or CAP_SYS_NICE): other work on '
            "this machine may take this node's control period (diagnostics skipped_steps)"
        )
        return False
    return True


_fifo_refused = False  # said once per process (a host's followers share its thread)


@contextlib.contextmanager
def control_loop_priority(priority: int, logger):
    """
    Run the calling thread at SCHED_FIFO ``priority`` for the block (0: leave it as it is).

    The thread that paces the control loop only, as ros2_control raises its control thread: it
    then preempts every normally scheduled process (a build, a browser, a test's busy loop), and
    the kernel's realtime throttling still leaves the rest of the machine 5 % of each core. The
    middleware's threads stay at normal scheduling (``realtime_nice``): one of them that busy-waits
    (Fast DDS's asynchronous writer does while a reader's queue is full) must not starve the very
    reader it waits for, as it would at a realtime priority. Only the pacing loop runs raised: the
    start-up waits and the teardown run as before. Where SCHED_FIFO is not permitted one warning
    says so and the loop runs at the thread's nice value. Yields whether it was raised.
    """
    global _fifo_refused
    raised = False
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            raised = True
        except PermissionError:
            if not _fifo_refused:
                _fifo_refused = True
                logger.warning(
                    f'realtime: cannot run the control loop at SCHED_FIFO priority {priority} '
                    '(realtime_priority; needs root, CAP_SYS_NICE or an rtprio limit): it runs at '
                    'its nice value, where other work on this machine can take part of its period'
                )
    try:
        yield raised
    finally:
        if raised:  # normal scheduling again; the thread keeps its nice value
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


class IdentityClash(ConfigError):
    """
    Another node of this node's role runs in its ROS domain and namespace.

    A second follower_i, a second leader: one line naming the clash and the way out, exit code 2.
    """


class IdentityCheck:
    """
    One node of a role per (ROS domain, namespace).

    The role's topic (a follower's joint states, the leader's reference) has exactly one publisher,
    its node's.

    Looked at during the node's start-up wait, before it publishes anything (so the team already
    running never hears it): another publisher of the topic in the graph is a clash; looked at
    again by a follower that waited in vain for its first input (:meth:`recheck`). Discovery is
    asynchronous, so two nodes of one role starting at the same moment may both see the other and
    both refuse. A writer whose process is gone is no clash: a newly started process never
    discovers a killed one's writers (nobody answers for them), but a discovery server may still
    list them until the dead participant's lease ends. So where the role's writers offer a
    liveliness ``lease`` (the followers' states, which a respawned follower takes over), another
    writer is a clash only once a probe subscription with that lease hears it alive (a liveliness
    event, or a sample of its transient-local history); one that stays silent for twice its lease
    is gone. The probe (created only when another writer is listed) stays: an EventsExecutor cannot
    drop one subscription of a node. This node's own writer has published nothing yet, so it is not
    alive to the probe.
    """

    SETTLE = 1.0
    """
    Seconds the graph is watched, once this node's peers have matched, before a lone writer counts.

    A lone writer counts as settled after at least as long again as the peers took to match: the
    peers this node waits for can all match before discovery has reported another writer of its
    role (its participant announces itself on its own schedule, later still on a loaded machine).
    """

    def __init__(self, node, publisher, role: str, lease: float | None = None):
        self.node, self.publisher, self.role, self.lease = node, publisher, role, lease
        self.first_look = None
        self.peers_at = None  # when this node's peers had all matched
        self.probe = None
        self.alive = 0  # live writers the probe hears (other nodes': this one's is silent)
        self.alive_writers = 0  # their count by the liveliness events alone
        self.since = 0.0  # when the probe was made, then when it first matched a writer
        self.matched = False
        self.newest = -1  # the newest stamp [ns] the probe has heard (any writer's)

    def look(self, executor, peers_ready: bool = True) -> bool:
        """
        Raise :class:`IdentityClash` on a clash; True once nothing is left undecided.

        ``executor``: the node's (it delivers the probe's liveliness events); ``peers_ready``:
        whether every peer this node waits for has matched.
        """
        topic = self.publisher.topic_name
        infos = self.node.get_publishers_info_by_topic(topic)
        now = time.monotonic()
        if self.first_look is None:
            self.first_look = now
        if peers_ready and self.peers_at is None:
            self.peers_at = now
        if len(infos) < 2:
            return self.peers_at is not None and now - self.peers_at >= max(
                self.SETTLE, self.peers_at - self.first_look
            )
        if self.lease is not None:
            self._ensure_probe(executor, infos, now)
            if not self.matched and self.probe.get_publisher_count() > 0:
                # a live writer now has two leases to be heard
                self.matched, self.since = True, now
            if self.alive < 1:
                return now - self.since > 2 * self.lease
        raise IdentityClash(topic, self.clash_line(infos))

    def _ensure_probe(self, executor, infos, now: float) -> None:
        """Make the probe subscription (once) that hears the other writers' liveliness."""
        if self.probe is not None:
            return
        from rclpy.event_handler import SubscriptionEventCallbacks

        def heard(info) -> None:
            self.alive = self.alive_writers = info.alive_count

        def sample(data: bytes) -> None:
            # a writer that delivers (its transient-local history) is alive
            self.alive = max(self.alive, 1)
            try:
                self.newest = max(self.newest, stamp_of_cdr(data))
            except struct.error:  # too short to hold a stamp: alive all the same
                pass

        self.since = now
        self.probe = self.node.create_subscription(
            message_class(infos[0].topic_type),
            self.publisher.topic_name,
            sample,
            qos_profile(1, self.lease),
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(liveliness=heard),
        )
        # an EventsExecutor takes a node's new entities so (no-op otherwise)
        executor.add_node(self.node)

    def recheck(self, executor, published_ns: int) -> None:
        """
        Raise :class:`IdentityClash` if the graph now lists another live writer of the role.

        For a node that waits for its first input while the stamps it gets are far ahead (a team
        already running, its writer discovered only after the start-up look settled).
        ``published_ns``: the newest stamp this node's writer has sent. With a lease the other
        writer must be alive (a dead writer that a discovery server still lists is none): the
        probe hears a stamp newer than any of this node's (it just sent), or the liveliness
        count says two (this node's writer and another).
        """
        infos = self.node.get_publishers_info_by_topic(self.publisher.topic_name)
        if len(infos) < 2:
            return
        if self.lease is not None:
            self._ensure_probe(executor, infos, time.monotonic())
            if self.alive_writers < 2 and self.newest <= published_ns:
                return
        raise IdentityClash(self.publisher.topic_name, self.clash_line(infos))

    def listed(self) -> str:
        """Say how many writers of the role's topic the graph lists and the probe heard."""
        topic = self.publisher.topic_name
        n = len(self.node.get_publishers_info_by_topic(topic))
        heard = '' if self.probe is None else f', {self.alive_writers} alive by liveliness'
        return f'the graph lists {n} publisher{"s" if n != 1 else ""} of {topic}{heard}'

    def clash_line(self, infos) -> str:
        names = [f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos]
        own = f'{self.node.get_namespace().rstrip("/")}/{self.node.get_name()}'
        if own in names:
            names.remove(own)  # one of them is this node's (the other one may have the same name)
        where = (
            f'ROS domain {self.node.context.get_domain_id()}, namespace '
            f'{self.node.get_namespace()}'
        )
        return (
            f'already published by {", ".join(names)}: another {self.role} runs in {where}; start '
            'this one (its team) in another ROS_DOMAIN_ID or under another --namespace'
        )


class ProcessNode:
    """
    One rclpy node per process, driven from the main thread with an EventsExecutor.

    The fastest executor measured here; its spin() in a thread hung, so it is spun from the run
    loop.
    """

    process_name = 'node'

    def __init__(self, stop: StopFlag, node_name: str, node=None, executor=None):
        """
        ``node``, ``executor``.

        Given when several nodes share one process (nodes/host.py); the executor is then the host's
        (spun by the host, shut down by it).
        """
        import rclpy

        self.stop = stop
        self.node = node if node is not None else rclpy.create_node(node_name)
        self.executor = executor
        self._own_executor = executor is None

    def start_executor(self) -> None:
        """Call once every publisher and subscription exists."""
        from rclpy.experimental import EventsExecutor

        if self.executor is None:
            self.executor = EventsExecutor(context=self.node.context)
        self.executor.add_node(self.node)

    def spin(self, timeout: float = 0.05) -> None:
        self.stop.check()
        self.executor.spin_once(timeout_sec=timeout)
        # after as well: a signal during a long spin is a stop, not the stall its caller then sees
        self.stop.check()

    def wait_matched(self, subscriptions, publishers, timeout: float, identity=None) -> None:
        """
        Wait until each subscription has a publisher and each (publisher, n) has n subscribers.

        Only then is every message of the run delivered (volatile, reliable). ``identity``: an
        :class:`IdentityCheck` looked at on every pass (a clash raises it) and settled before this
        returns. ``timeout`` bounds the matching; the look's settling after it may take as long
        again (on a loaded machine the peers can match late in the timeout).
        """
        deadline = time.monotonic() + timeout
        while True:
            missing = [s.topic_name for s in subscriptions if s.get_publisher_count() < 1]
            missing += [
                f'{p.topic_name} subscribers ({p.get_subscription_count()}/{n})'
                for p, n in publishers
                if p.get_subscription_count() < n
            ]
            settled = identity is None or identity.look(self.executor, not missing)
            if not missing and settled:
                return
            # every peer here, the identity look still watching: it settles by itself, in at most
            # as long again as the peers took to match (IdentityCheck.SETTLE), so never a failure
            if missing and time.monotonic() > deadline:
                raise NodeFailure(
                    f'{self.node.get_name()}: peers missing after {timeout:g} s: '
                    + ', '.join(missing)
                )
            self.spin(0.02)

    def wait_acked(self, publishers, seconds: float = 5.0) -> None:
        """
        Before exiting.

        Until every subscriber has every message (reliable delivery done); says so when that did
        not happen in time (unrepaired losses leave with this process).
        """
        from rclpy.duration import Duration

        for pub in publishers:
            if pub is not None and not pub.wait_for_all_acked(Duration(seconds=seconds)):
                self.node.get_logger().warning(
                    f'{pub.topic_name}: not acknowledged by every subscriber within {seconds:g} '
                    's; messages lost on the way may never arrive (lossy link? see '
                    'config/fastdds_fast_recovery.xml)'
                )

    def run(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Shut the executor and the node down (subclasses finish their own work first)."""
        teardown = getattr(self.stop, 'teardown', None)
        if teardown is not None:
            teardown.arm()  # rclpy/DDS clean-up was seen to hang in destroy_node: bounded
        if self.executor is not None and self._own_executor:
            self.executor.shutdown()
        self.node.destroy_node()

    @classmethod
    def main(cls, argv: list[str] | None = None) -> int:
        """Console-script entry point: construct, run, close; exit codes as :func:`run_process`."""
        return run_node(lambda stop, _argv: cls(stop), cls.process_name, argv)


def run_node(make, name: str, argv: list[str] | None = None) -> int:
    """
    Run ``make(stop, argv)`` (an object with ``run()`` and ``close()``.

    A node, or a host of several) in an rclpy context: construct, run, close; exit codes as
    :func:`run_process`.
    """

    def body(args, stop):
        node = make(stop, args)
        stop.immediate = False  # from here the loops poll the flag (and stop cleanly)
        stop.check()
        try:
            node.run()
        except NodeFailure as exc:
            stop.teardown.code = exc.code
            raise
        except ConfigError:
            stop.teardown.code = 2
            raise
        finally:
            node.close()

    return run_process(body, name, argv)
