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
Replay a bag: every message on its original topic, type and QoS, at the recorded pace.

  multiagent-ptc replay bags/reference --rate 4 --wait-subscribers 1
  python -m multiagent_ptc.nodes.replay bags/reference --topics /leader/reference --start 2 --loop

What is sent: the raw CDR bytes as recorded (never deserialised; ``Publisher.publish(bytes)``
publishes them as serialized data), one publisher per topic with the bag's type name, on the
recorded (absolute) names: a team's bag recorded under a namespace replays under it.

Pacing: message m is sent at ``t0 + (log_time(m) - (bag_start + start_offset)) / rate`` on the
monotonic clock, where log time is the recorder's receive time and ``t0`` is the start of the pass;
every wait is against that absolute schedule, so lateness (sleep granularity, chunk decompression)
never accumulates. ``rate`` 0 or inf sends as fast as possible, and loses nothing: on a reliable
keep-last topic it waits, every half history, until every reader has acknowledged what it sent.
``start_offset`` is measured from the first message of the whole bag (also when ``topics``
filters), so the silence before the first selected message is kept. ``loop`` replays the same
window again and again, the pacing restarting at each pass, until SIGINT/SIGTERM.

QoS (``qos_from_profiles``): from the topic's ``offered_qos_profiles`` as rosbag2's player adapts
them: reliable only if every recorded publisher offered reliable (else best effort), transient
local only if every one did (else volatile), history keep_all if every one did, else keep_last with
the largest recorded depth (1000 if none); deadline, lifespan and liveliness lease are copied when
every profile agrees on a finite value; liveliness is always automatic (the replayer asserts
nothing by hand). A topic without profiles gets :data:`~multiagent_ptc.bag.DEFAULT_QOS`. Overrides
(``qos_overrides``, the CLI's ``--qos-profile-overrides-path FILE``, the YAML of ``ros2 bag play
--qos-profile-overrides-path``: topic name -> policy keys as rosbag2 writes them, durations as
``{sec, nsec}``) replace the policies they name; the others stay as adapted. They let a bag
recorded with older QoS (volatile) play into readers that ask for more (transient local).

Clock (``clock=True``): if the bag has a /clock topic (NS/clock for a team's bag recorded under NS)
it is simply replayed (also when ``topics`` leaves it out), no second clock is made. Otherwise the
replayer publishes ``rosgraph_msgs/Clock`` on that topic at a fixed step of *bag* time
(``clock_period``, default 1 ms, i.e. 1 kHz at rate 1), merged into the schedule: ticks at
``bag_start + start_offset + k * clock_period`` up to the last message, plus one final tick at the
last message's log time. Each tick carries the recorded time itself (the absolute log time, epoch
nanoseconds), as ``ros2 bag play --clock`` does, so a node with ``use_sim_time`` sees a clock that
is never more than one period behind the message being delivered. Each loop pass starts the clock
again (a jump back in time, which rclpy's time source reports as a time jump). Generated /clock is
reliable, volatile, keep_last 1000 (reliable matches both reliable and best-effort subscribers such
as rclpy's).

Subscribers: with ``wait_for_subscribers`` ({topic: n}; the CLI's ``--wait-subscribers N`` is n
for every replayed bag topic) nothing is sent until each topic has its subscribers (else exit 1
after ``startup_timeout``). With 0 (the default) sending starts at once, and the first messages
may reach nobody while subscribers are still being discovered (up to ~3.5 s here). At the end the
replayer waits (``ACK_TIMEOUT``, 120 s, at most; SIGINT ends the wait) until reliable subscribers
have acknowledged everything.

Exit codes (:func:`~.common.run_process`): 0 done or SIGINT/SIGTERM (the counts so far are
printed), 1 subscribers missing after ``startup_timeout``, 2 bad input (no or broken bag, unknown
topic or type, bad option), one line on stderr.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
import struct
import sys
import time
from typing import Any

from .common import (
    CLOCK_TOPIC,
    in_namespace,
    NodeFailure,
    ProcessNode,
    run_process,
    StopFlag,
    Stopped,
)
from ..cli.common import Parser
from ..core.errors import ConfigError
from ..core.stamps import NS_PER_S

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DEFAULT_CLOCK_PERIOD = 0.001  # seconds of bag time between generated /clock ticks
# seconds, in total, for reliable subscribers to acknowledge the last messages: it ends as soon as
# they have (a reader that is gone no longer counts; SIGINT ends it too); a reader on a loaded
# machine can be tens of seconds behind a replay at the recorded pace, and what it has not
# acknowledged when the replay exits is lost
ACK_TIMEOUT = 120.0
_CLOCK_CDR = struct.Struct(
    '<4siI'
)  # CDR little-endian header, builtin_interfaces/Time {int32 sec, uint32 nanosec}
_CDR_LE = b'\x00\x01\x00\x00'


def clock_cdr(ns: int) -> bytes:
    """Return serialized ``rosgraph_msgs/Clock`` for ``ns`` nanoseconds (12 bytes of CDR)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return _CLOCK_CDR.pack(_CDR_LE, sec, nsec)


# --- QoS --------------------------------------------------------------------------------------


def _agreed(profiles: list[dict], key: str):
    values = {(p[key]['sec'], p[key]['nsec']) for p in profiles}
    if len(values) != 1:
        return None
    sec, nsec = values.pop()
    ns = sec * 1_000_000_000 + nsec
    from ..bag.qos import INFINITE_NS

    return None if ns >= INFINITE_NS or ns == 0 else ns


def qos_from_profiles(profiles: list[dict[str, Any]], override: dict[str, Any] | None = None):
    """
    Return an rclpy QoSProfile offering what the recorded publishers offered.

    See the module doc; the policies ``override`` names (:func:`load_qos_overrides`) are replaced.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    from ..bag.qos import DEFAULT_QOS, INFINITE_NS, normalize_qos

    profiles = [normalize_qos(p) for p in profiles] or [normalize_qos(DEFAULT_QOS)]
    reliable = all(p['reliability'] == 'reliable' for p in profiles)
    transient = all(p['durability'] == 'transient_local' for p in profiles)
    keep_all = all(p['history'] == 'keep_all' for p in profiles)
    depth = (
        max((p['depth'] for p in profiles if p['history'] != 'keep_all'), default=0)
        or DEFAULT_QOS['depth']
    )
    kwargs = {
        'history': HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        'depth': depth,
        'reliability': ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        'durability': DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
        'liveliness': LivelinessPolicy.AUTOMATIC,
    }
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        ns = _agreed(profiles, key)
        if ns is not None:
            kwargs[key] = Duration(nanoseconds=ns)
    enums = {
        'history': HistoryPolicy,
        'reliability': ReliabilityPolicy,
        'durability': DurabilityPolicy,
        'liveliness': LivelinessPolicy,
    }
    for key, value in (override or {}).items():
        if key in enums:
            kwargs[key] = enums[key][value.upper()]
        elif isinstance(value, dict):  # a duration {sec, nsec}; infinite is rclpy's default
            ns = value['sec'] * 1_000_000_000 + value['nsec']
            kwargs.pop(key, None)
            if ns < INFINITE_NS:
                kwargs[key] = Duration(nanoseconds=ns)
        else:
            kwargs[key] = value
    return QoSProfile(**kwargs)


OVERRIDE_POLICIES = {
    'history': ('keep_last', 'keep_all', 'system_default'),
    'reliability': ('reliable', 'best_effort', 'system_default'),
    'durability': ('transient_local', 'volatile', 'system_default'),
    'liveliness': ('automatic', 'manual_by_topic', 'system_default'),
}
"""The policy values an override may name (those rclpy can offer)."""


def load_qos_overrides(source, topics) -> dict[str, dict[str, Any]]:
    """
    Return the QoS overrides of a YAML file (a path) or a dict, for the bag's ``topics``.

    {topic: the policies it names, in rosbag2's form}. A topic not in the bag, an unknown key or a
    bad value raises ConfigError naming it.
    """
    import yaml

    from ..bag.qos import KEYS, normalize_qos

    field_name = 'qos-profile-overrides-path'
    data = source
    if not isinstance(source, dict):
        try:
            with open(source, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except OSError as exc:
            raise ConfigError(
                field_name, f'cannot read it ({exc.strerror or exc})', source
            ) from None
        except yaml.YAMLError as exc:
            raise ConfigError(
                field_name, f'is not YAML ({" ".join(str(exc).split())})', source
            ) from None
    if not isinstance(data, dict) or not all(isinstance(p, dict) for p in data.values()):
        raise ConfigError(
            field_name,
            'must map topic names to QoS policies (topic: {reliability: ..., ...})',
            source,
        )
    out = {}
    for topic, policies in data.items():
        where = f'{field_name}: {topic}'
        if topic not in topics:
            raise ConfigError(
                where, f'is not a topic of the bag (it has {", ".join(sorted(topics))})'
            )
        unknown = sorted(set(policies) - set(KEYS))
        if unknown:
            raise ConfigError(where, f'unknown QoS key {unknown[0]!r} (keys: {", ".join(KEYS)})')
        try:
            full = normalize_qos(policies)
        except ValueError as exc:
            raise ConfigError(where, str(exc)) from None
        for key, allowed in OVERRIDE_POLICIES.items():
            if key in policies and full[key] not in allowed:
                raise ConfigError(
                    where, f'QoS {key} must be one of {", ".join(allowed)}', policies[key]
                )
        out[topic] = {key: full[key] for key in policies}
    return out


# --- what to replay -----------------------------------------------------------------------------


@dataclass
class ReplayTopic:
    name: str
    type_name: str
    count: int
    qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    qos_override: dict[str, Any] = field(
        default_factory=dict
    )  # policies replaced (load_qos_overrides)

    def qos(self):
        """Return the QoS this topic is replayed with."""
        return qos_from_profiles(self.qos_profiles, self.qos_override)


@dataclass
class ReplayPlan:
    """A checked replay request: the bag's topics to send, the time window, the pacing."""

    bag_dir: str
    topics: list[ReplayTopic]
    rate: float
    loop: bool
    start_ns: int  # absolute log time where each pass starts (bag start + start_offset)
    end_ns: int  # the bag's last log time
    generate_clock: bool
    clock_period_ns: int
    clock_topic: str = in_namespace(
        CLOCK_TOPIC
    )  # the clock of the bag's namespace (recorded or generated)

    @property
    def inv_rate(self) -> float:
        """Wall seconds per bag second; 0 = as fast as possible."""
        return 0.0 if self.rate == 0 or math.isinf(self.rate) else 1.0 / self.rate

    def published_topics(self) -> list[str]:
        return [t.name for t in self.topics] + ([self.clock_topic] if self.generate_clock else [])


def plan_replay(
    bag_dir: str,
    rate: float = 1.0,
    loop: bool = False,
    topics=None,
    start_offset: float = 0.0,
    clock: bool = False,
    clock_period: float = DEFAULT_CLOCK_PERIOD,
    qos_overrides=None,
) -> ReplayPlan:
    """
    Check the bag and the options without touching ROS; bad input raises ConfigError (exit 2).

    ``qos_overrides``: a YAML file or a dict (:func:`load_qos_overrides`), or None.
    """
    from .common import message_class
    from ..bag import bag_info, BagError

    try:
        rate = float(rate)
        start_offset = float(start_offset)
        clock_period = float(clock_period)
    except (TypeError, ValueError):
        raise ConfigError(
            'rate/start/clock_period', 'must be numbers', (rate, start_offset, clock_period)
        ) from None
    if math.isnan(rate) or rate < 0:
        raise ConfigError('rate', 'must be >= 0 (0 or inf: as fast as possible)', rate)
    if not math.isfinite(start_offset) or start_offset < 0:
        raise ConfigError('start', 'must be a finite number of seconds >= 0', start_offset)
    if not math.isfinite(clock_period) or clock_period <= 0:
        raise ConfigError('clock_period', 'must be a positive number of seconds', clock_period)
    try:
        info = bag_info(bag_dir)
    except (BagError, OSError, ValueError) as exc:
        raise ConfigError('bag', ' '.join(str(exc).split()) or type(exc).__name__) from None
    if not info['complete']:
        raise ConfigError(
            'bag',
            f'{bag_dir} is incomplete (its writer did not close it); '
            f"run 'multiagent-ptc bag recover {bag_dir}'",
        )
    in_bag = {t['name']: t for t in info['topics']}
    if topics is not None:
        wanted = [topics] if isinstance(topics, str) else list(topics)
        unknown = [t for t in wanted if t not in in_bag]
        if unknown:
            raise ConfigError(
                'topics',
                f'not in the bag (it has {", ".join(sorted(in_bag))})',
                ', '.join(unknown),
            )
        names = list(dict.fromkeys(wanted))
    else:
        names = sorted(in_bag)
    from ..recorded_run import namespace_of

    clock_topic = in_namespace(
        CLOCK_TOPIC, namespace_of(bag_dir)
    )  # a team's bag: its clock's absolute name
    has_clock = clock_topic in in_bag
    overrides = load_qos_overrides(qos_overrides, in_bag) if qos_overrides is not None else {}
    if clock and has_clock and clock_topic not in names:
        names.append(clock_topic)  # --clock with a recorded clock: replay it
    selected = []
    for name in names:
        t = in_bag[name]
        if t.get('serialization_format', 'cdr') != 'cdr':
            raise ConfigError(
                'bag',
                f'{name} is stored as {t["serialization_format"]!r}, only cdr can be replayed',
            )
        try:
            message_class(t['type'])
        except (ImportError, AttributeError, ValueError):
            raise ConfigError(
                'bag', f'{name}: message type {t["type"]!r} is not installed'
            ) from None
        selected.append(
            ReplayTopic(
                name,
                t['type'],
                int(t['count']),
                list(t['offered_qos_profiles']),
                overrides.get(name, {}),
            )
        )
    start = info['start_ns']
    end = info['end_ns']
    if start is None:  # an empty bag: nothing to send
        start = end = 0
    window = int(round(start_offset * NS_PER_S))
    if start_offset > 0 and start + window > end:
        raise ConfigError(
            'start',
            f'is beyond the end of the bag ({(end - start) / NS_PER_S:.3f} s long)',
            start_offset,
        )
    return ReplayPlan(
        bag_dir=bag_dir,
        topics=selected,
        rate=rate,
        loop=bool(loop),
        start_ns=start + window,
        end_ns=end,
        generate_clock=bool(clock) and not has_clock,
        clock_period_ns=max(1, int(round(clock_period * NS_PER_S))),
        clock_topic=clock_topic,
    )


# --- the node -----------------------------------------------------------------------------------


class Replayer(ProcessNode):
    """
    Publishers for a :class:`ReplayPlan`.

    :meth:`run` sends it and returns the counts per topic.
    """

    process_name = 'replay'

    def __init__(
        self,
        stop: StopFlag,
        plan: ReplayPlan,
        wait_for_subscribers: dict[str, int] | None = None,
        startup_timeout: float = 30.0,
        node_name: str = 'replay',
    ):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from .common import message_class

        super().__init__(stop, node_name)
        self.plan = plan
        self.startup_timeout = float(startup_timeout)
        self.pubs = {}
        for t in plan.topics:
            self.pubs[t.name] = self.node.create_publisher(
                message_class(t.type_name), t.name, t.qos()
            )
        if plan.generate_clock:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=1000,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE,
            )
            clock_type = message_class(CLOCK_TYPE)
            self.pubs[plan.clock_topic] = self.node.create_publisher(
                clock_type, plan.clock_topic, qos
            )
        wait = dict(wait_for_subscribers or {})
        unknown = [t for t in wait if t not in self.pubs]
        if unknown:
            raise ConfigError(
                'wait_for_subscribers', 'names topics that are not replayed', ', '.join(unknown)
            )
        self.wait = [(self.pubs[t], int(n)) for t, n in wait.items() if int(n) > 0]
        self.counts = dict.fromkeys(self.pubs, 0)
        self.passes = 0
        self.sent_s = 0.0
        self.max_late = 0.0
        self.late_sum = 0.0
        self.start_executor()

    def _ack_windows(self) -> dict[str, int]:
        """Messages a reliable keep-last topic may have unacknowledged: half its history."""
        from rclpy.qos import HistoryPolicy, ReliabilityPolicy

        return {
            name: max(1, pub.qos_profile.depth // 2)
            for name, pub in self.pubs.items()
            if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
            and pub.qos_profile.history == HistoryPolicy.KEEP_LAST
        }

    def _acked(self, pub, deadline: float) -> bool:
        """
        Wait until every reader of ``pub`` acknowledged all it was sent; False at ``deadline``.

        In slices, so that SIGINT/SIGTERM stops the wait (Stopped) within a tenth of a second.
        """
        from rclpy.duration import Duration

        while not pub.wait_for_all_acked(Duration(seconds=0.1)):
            if self.stop.event.is_set():
                raise Stopped()
            if time.monotonic() > deadline:
                return False
        return True

    def _wait_acked(self, topic: str) -> None:
        """Wait until every reader of ``topic`` acknowledged it all (ACK_TIMEOUT at most)."""
        if not self._acked(self.pubs[topic], time.monotonic() + ACK_TIMEOUT):
            raise NodeFailure(
                f'{topic}: not acknowledged by every reader within {ACK_TIMEOUT:g} s (as fast '
                'as possible, the replay waits for each reliable reader)'
            )

    def _sleep_until(self, target: float) -> None:
        """Sleep until ``target`` (monotonic seconds), checking the stop flag every 20 ms."""
        is_set = self.stop.event.is_set
        while True:
            if is_set():
                raise Stopped()
            left = target - time.monotonic()
            if left <= 0:
                return
            time.sleep(left if left < 0.02 else 0.02)

    def _messages(self):
        from ..bag import BagError, read_bag

        plan = self.plan
        try:
            for topic, _type, t, data in read_bag(plan.bag_dir, [x.name for x in plan.topics]):
                if t >= plan.start_ns:
                    yield topic, t, data
        except BagError as exc:
            raise ConfigError('bag', ' '.join(str(exc).split())) from None

    def _pass(self) -> int:
        """
        One pass over the window, paced from the first message's arrival on.

        Returns the messages sent.
        """
        plan = self.plan
        scale = plan.inv_rate / NS_PER_S  # wall seconds per bag nanosecond
        base = plan.start_ns
        pubs = {name: pub.publish for name, pub in self.pubs.items()}
        counts = self.counts
        is_set = self.stop.event.is_set
        monotonic = time.monotonic
        clock_topic = plan.clock_topic
        clock_pub = pubs.get(clock_topic) if plan.generate_clock else None
        period = plan.clock_period_ns
        next_tick = base
        last_t = None
        messages = self._messages()
        first = next(
            messages, None
        )  # the seek to start_offset happens here, before the clock starts
        t0 = monotonic()
        if first is None:
            return 0
        sent_late = 0.0
        n = 0
        # as fast as possible: a reliable keep-last writer would overwrite what its readers have
        # not acknowledged yet, so every half history the pass waits for their acknowledgements
        ack_every = {} if scale else self._ack_windows()
        unacked = dict.fromkeys(ack_every, 0)

        def send(publish, topic, t, data):
            nonlocal sent_late, n
            if topic in unacked:
                if unacked[topic] >= ack_every[topic]:
                    self._wait_acked(topic)
                    unacked[topic] = 0
                unacked[topic] += 1
            if scale:
                target = t0 + (t - base) * scale
                late = monotonic() - target
                if late < 0:
                    self._sleep_until(target)
                    late = monotonic() - target
                if late > self.max_late:
                    self.max_late = late
                sent_late += late
            elif is_set():
                raise Stopped()
            publish(data)
            counts[topic] += 1
            n += 1

        try:
            for topic, t, data in _chain(first, messages):
                if clock_pub is not None:
                    while next_tick <= t:
                        send(clock_pub, clock_topic, next_tick, clock_cdr(next_tick))
                        next_tick += period
                send(pubs[topic], topic, t, data)
                last_t = t
            if clock_pub is not None and last_t is not None and next_tick - period != last_t:
                send(clock_pub, clock_topic, last_t, clock_cdr(last_t))
        finally:
            self.sent_s += monotonic() - t0
            self.late_sum += sent_late
            self.passes += 1
        return n

    def run(self) -> dict[str, int]:
        """
        Wait for subscribers, send the bag, wait for acknowledgements.

        With ``loop``, the bag is sent again and again.
        """
        if self.wait:
            self.wait_matched([], self.wait, self.startup_timeout)
        while True:
            if not self._pass() or not self.plan.loop:
                break
        deadline = time.monotonic() + ACK_TIMEOUT
        for pub in self.pubs.values():
            if not self._acked(pub, deadline):
                self.node.get_logger().warning(
                    f'{pub.topic_name}: not acknowledged by every subscriber within '
                    f'{ACK_TIMEOUT:g} s of the end; its last messages may not have arrived'
                )
        return self.counts

    def mean_late(self) -> float:
        n = sum(self.counts.values())
        return self.late_sum / n if n else 0.0


def _chain(first, rest):
    yield first
    yield from rest


def _run_plan(
    plan: ReplayPlan, stop: StopFlag, wait_for_subscribers, startup_timeout, report=None
) -> dict[str, int]:
    replayer = Replayer(stop, plan, wait_for_subscribers, startup_timeout)
    try:
        try:
            replayer.run()
        except Stopped:
            pass  # a clean stop: the counts so far
        return dict(replayer.counts)
    finally:
        if report is not None:
            report(replayer)
        replayer.close()


def replay(
    bag_dir: str,
    rate: float = 1.0,
    loop: bool = False,
    topics=None,
    start_offset: float = 0.0,
    clock: bool = False,
    wait_for_subscribers: dict[str, int] | None = None,
    startup_timeout: float = 30.0,
    stop: StopFlag | None = None,
    clock_period: float = DEFAULT_CLOCK_PERIOD,
    qos_overrides=None,
) -> dict[str, int]:
    """
    Republish a bag (see the module doc); return the messages sent per topic.

    Uses rclpy's default context, initialising it (and shutting it down afterwards) if nobody did;
    the environment must then already name the domain (ROS_DOMAIN_ID,
    ROS_AUTOMATIC_DISCOVERY_RANGE). ``stop`` (a :class:`~.common.StopFlag`) ends the replay early:
    the counts so far are returned. Bad input raises ConfigError; subscribers missing after
    ``startup_timeout`` raise NodeFailure.
    """
    plan = plan_replay(
        bag_dir, rate, loop, topics, start_offset, clock, clock_period, qos_overrides
    )
    stop = stop or StopFlag()
    import rclpy

    own = not rclpy.ok()
    if own:
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        return _run_plan(plan, stop, wait_for_subscribers, startup_timeout)
    finally:
        if own:
            rclpy.shutdown()


# --- command line -------------------------------------------------------------------------------


def _topics_arg(text: str) -> list[str]:
    names = [t.strip() for t in text.split(',') if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError('give topic names separated by commas')
    return names


def _nonneg_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'invalid count {text!r}') from None
    if n < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0 (got {n})')
    return n


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'invalid number {text!r}') from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f'must be a finite number of seconds > 0 (got {text})')
    return value


def add_arguments(sp) -> None:
    sp.add_argument(
        'bag', metavar='BAG', help='bag directory (metadata.yaml + .mcap) or an .mcap file'
    )
    sp.add_argument(
        '--rate',
        type=float,
        default=1.0,
        metavar='R',
        help='speed factor on the recorded receive times (2: twice as fast; 0 or inf: as '
        'fast as possible)',
    )
    sp.add_argument(
        '--loop',
        action='store_true',
        help='repeat until SIGINT/SIGTERM (the pacing restarts each pass)',
    )
    sp.add_argument(
        '--topics',
        type=_topics_arg,
        default=None,
        metavar='T1,T2',
        help='replay only these topics (exact names, comma separated)',
    )
    sp.add_argument(
        '--start', type=float, default=0.0, metavar='S', help='start S seconds into the bag'
    )
    sp.add_argument(
        '--clock',
        action='store_true',
        help='publish /clock from the recorded times (every 1 ms of bag time); a recorded '
        '/clock is '
        'replayed instead',
    )
    sp.add_argument(
        '--wait-subscribers',
        type=_nonneg_int,
        default=0,
        metavar='N',
        help='send nothing until every replayed topic has N subscribers (default 0: start at '
        'once, '
        'so the first messages may reach nobody while subscribers are still being discovered)',
    )
    sp.add_argument(
        '--startup-timeout',
        type=_seconds,
        default=30.0,
        metavar='S',
        help='seconds to wait for --wait-subscribers before failing (exit 1)',
    )
    sp.add_argument(
        '--qos-profile-overrides-path',
        metavar='FILE',
        default=None,
        help='YAML of QoS policies per topic that replace the recorded ones, as for ros2 bag play '
        "(e.g. '/leader/reference: {durability: transient_local}')",
    )


def format_counts(counts: dict[str, int], replayer: Replayer | None = None, bag: str = '') -> str:
    total = sum(counts.values())
    head = f'replay: sent {total} messages on {len(counts)} topics'
    if bag:
        head += f' from {bag}'
    if replayer is not None:
        plan = replayer.plan
        head += (
            f' in {replayer.sent_s:.2f} s ({replayer.passes} '
            f'pass{"es" if replayer.passes != 1 else ""}'
        )
        if plan.inv_rate:
            head += (
                f', rate {plan.rate:g}; late by {1e3 * replayer.mean_late():.2f} ms on average, '
                f'{1e3 * replayer.max_late:.1f} ms at most)'
            )
        else:
            head += ', as fast as possible)'
    width = max((len(t) for t in counts), default=0)
    return '\n'.join([head] + [f'  {t.ljust(width)}  {n}' for t, n in sorted(counts.items())])


def cmd_replay(args, ros_args: list[str] | None = None) -> int:
    """
    Replay by the flags of :func:`add_arguments` (``multiagent-ptc replay``, :func:`main`).

    Runs in this process (rclpy initialised by :func:`run_process`).
    """
    try:
        plan = plan_replay(
            args.bag,
            args.rate,
            args.loop,
            args.topics,
            args.start,
            args.clock,
            qos_overrides=args.qos_profile_overrides_path,
        )
    except ConfigError as exc:
        print(f'replay: error: {exc}', file=sys.stderr)
        return 2
    wait = {t.name: args.wait_subscribers for t in plan.topics} if args.wait_subscribers else None
    result = {}

    def report(replayer):
        result['replayer'] = replayer

    def body(_argv, stop):
        stop.immediate = False  # the replay loop polls the flag (and reports what it sent)
        stop.check()
        result['counts'] = _run_plan(plan, stop, wait, args.startup_timeout, report)

    code = run_process(body, 'replay', ['replay', *(ros_args or [])])
    if 'counts' in result:
        print(format_counts(result['counts'], result.get('replayer'), args.bag), flush=True)
    return code


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(own arguments, ``--ros-args ...`` sections) of a command line."""
    own, ros = [], []
    in_ros = False
    for a in argv:
        if a == '--ros-args':
            in_ros = True
            ros.append(a)
        elif in_ros and a == '--':
            in_ros = False
        elif in_ros:
            ros.append(a)
        else:
            own.append(a)
    return own, ros


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros = split_ros_args(argv)
    parser = Parser(
        prog='replay',
        description='Republish a bag at the recorded pace (see multiagent-ptc replay).',
    )
    add_arguments(parser)
    args = parser.parse_args(own)
    return cmd_replay(args, ros)


if __name__ == '__main__':
    sys.exit(main())
