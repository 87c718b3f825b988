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
`replay`: a bag republished as recorded (raw CDR, topic, type, QoS), at the recorded pace.

Real processes, each test in a ROS domain of its own (localhost only). Messages are compared by
value.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import signal
import subprocess
import sys
import time

from conftest import child_env, PAPER, REPO
from launching import fresh_domain, GraphProbe
from multiagent_ptc.bag import bag_info, read_bag
from multiagent_ptc.core.stamps import NS_PER_S
import numpy as np
import pytest
import yaml

BAG = os.path.join(REPO, 'bags', 'reference')
DISCOVERY = 3.5  # seconds: localhost-unicast discovery takes up to that long here

# the `register(sub)` entry point, through a tiny argparse harness (as multiagent_ptc.cli calls it)
HARNESS = (
    'import argparse, sys\n'
    'from multiagent_ptc.cli.replay import register\n'
    "p = argparse.ArgumentParser(prog='multiagent-ptc')\n"
    "register(p.add_subparsers(dest='command', required=True))\n"
    'a = p.parse_args(sys.argv[1:])\n'
    'sys.exit(a.func(a))\n'
)


def replay_cmd(*args, harness: bool = False) -> list[str]:
    if harness:
        return [sys.executable, '-c', HARNESS, 'replay', *map(str, args)]
    return [sys.executable, '-m', 'multiagent_ptc.nodes.replay', *map(str, args)]


def start(cmd, domain, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        cmd,
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=domain),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@contextlib.contextmanager
def running(cmd, domain, **kw):
    """Start a process that is killed (and reaped) if it is still alive when the block ends."""
    proc = start(cmd, domain, **kw)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def run(cmd, domain, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd,
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=domain),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def printed_counts(stdout: str) -> dict[str, int]:
    """Return the per-topic table replay prints at the end."""
    return {m.group(1): int(m.group(2)) for m in re.finditer(r'^  (/\S+)\s+(\d+)$', stdout, re.M)}


def bag_seconds(bag=BAG) -> float:
    """Return the bag's length in receive time (the recording's wall-clock span)."""
    info = bag_info(bag)
    return (info['end_ns'] - info['start_ns']) / NS_PER_S


def bag_counts(bag, since_ns: int = 0, topics=None) -> dict[str, int]:
    out: dict[str, int] = {}
    for topic, _, t, _ in read_bag(bag, topics):
        if t >= since_ns:
            out[topic] = out.get(topic, 0) + 1
    return out


def read_values(bag) -> dict[str, list]:
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def first_difference(sent: list, got: list) -> int | None:
    """Return the index of the first message of ``sent`` that ``got`` lacks or has otherwise."""
    for i, msg in enumerate(sent):
        if i >= len(got) or not same(msg, got[i]):
            return i
    return None


def same(a, b) -> bool:
    """
    Tell whether two messages are equal by value.

    Same message type, every field equal, float arrays exactly (NaN where NaN).
    """
    if getattr(a, '__msgtype__', type(a)) != getattr(b, '__msgtype__', type(b)):
        return False
    if isinstance(a, np.ndarray):
        return (
            a.dtype == b.dtype
            and a.shape == b.shape
            and np.array_equal(a, b, equal_nan=a.dtype.kind in 'fc')
        )
    if dataclasses.is_dataclass(a):
        return all(same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


class Listener:
    """
    Subscriptions of the test process (raw), in the replay's domain.

    Arrival times on the monotonic clock.
    """

    def __init__(self, domain: int, topics: dict[str, str], keep_all: bool = False):
        from multiagent_ptc.nodes.common import message_class
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.probe = GraphProbe(domain)
        self.got: dict[str, list[tuple[float, bytes]]] = {t: [] for t in topics}
        qos = QoSProfile(
            depth=10000,
            history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        self.subs = [
            self.probe.node.create_subscription(message_class(ty), t, self._cb(t), qos, raw=True)
            for t, ty in topics.items()
        ]
        self.executor = EventsExecutor(context=self.probe.context)
        self.executor.add_node(self.probe.node)

    def _cb(self, topic):
        box = self.got[topic]

        def cb(data: bytes):
            box.append((time.monotonic(), data))

        return cb

    def spin_until(self, cond, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if cond():
                return True
        return False

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.close()


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def passes_began(messages: list, n: int):
    """
    Return a predicate: the stamps of ``messages`` ((arrival, CDR) as they come) went back n times.

    A looping replay's stamps go back where a pass starts again: n times, n passes after the first
    began. ``.seen``: what it counted so far.
    """
    from multiagent_ptc.nodes.common import stamp_of_cdr

    seen = {'n': 0, 'last': -1, 'back': 0}

    def began() -> bool:
        for _, data in messages[seen['n']:]:  # fmt: skip
            s = stamp_of_cdr(data)
            seen['back'] += s < seen['last']
            seen['last'] = s
        seen['n'] = len(messages)
        return seen['back'] >= n

    began.seen = seen
    return began


# --- 1. replay -> record again: the same messages ------------------------------------------------


@pytest.fixture(scope='module')
def round_trip(tmp_path_factory):
    """
    Return the reference bag replayed at rate 1 into the project's recorder (paper scenario).

    Rate 1: 5.6 k messages/s. The replay is paced by the recorded times, not by its reader, and a
    reliable keep-last writer overwrites what a reader has not acknowledged yet: a recorder on a
    loaded machine falls more than the recorded depth (1000) behind now and then. So the writers
    get the whole run's depth with a QoS override, as a user replaying into a slow reader would.
    """
    tmp = tmp_path_factory.mktemp('round_trip')
    domain = fresh_domain()
    again = tmp / 'again'
    rec = start(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.nodes.recorder',
            '--ros-args',
            '-p',
            f'scenario:={PAPER}',
            '-p',
            f'bag:={again}',
            '-p',
            'stop_when_done:=true',
        ],
        domain,
    )
    t0 = time.monotonic()
    overrides = tmp / 'deep.yaml'
    overrides.write_text(
        yaml.safe_dump({t['name']: {'depth': 20000} for t in bag_info(BAG)['topics']})
    )
    res = run(
        replay_cmd(
            BAG, '--rate', 1, '--wait-subscribers', 1, '--qos-profile-overrides-path', overrides
        ),
        domain,
        timeout=300,  # 10 s of bag, then up to ACK_TIMEOUT (120 s) for a recorder far behind
    )
    try:
        rec_out, rec_err = rec.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        rec.send_signal(signal.SIGINT)
        rec_out, rec_err = rec.communicate(timeout=20)
    return {
        'replay': res,
        'recorder': (rec.returncode, rec_err),
        'bag': str(again),
        'wall': time.monotonic() - t0,
    }


@pytest.mark.slow
def test_reference_replay_exits_0_and_sends_every_message(round_trip):
    res = round_trip['replay']
    assert res.returncode == 0, res.stderr
    info = bag_info(BAG)
    expected = {t['name']: t['count'] for t in info['topics']}
    assert sum(expected.values()) == 56722 and len(expected) == 11
    assert printed_counts(res.stdout) == expected
    assert 'sent 56722 messages on 11 topics' in res.stdout


@pytest.mark.slow
def test_recording_the_replay_gives_the_same_messages_by_value(round_trip):
    code, err = round_trip['recorder']
    assert code == 0, err[-2000:]
    original, again = read_values(BAG), read_values(round_trip['bag'])
    short = {
        topic: (len(again.get(topic, [])), len(msgs), first_difference(msgs, again.get(topic, [])))
        for topic, msgs in original.items()
        if len(again.get(topic, [])) != len(msgs)
    }
    # where the first message went missing tells a late start from a loss on the way
    assert not short and again.keys() == original.keys(), (
        '(recorded, sent, first missing index): ' + repr(short) + '\n' + err[-1500:]
    )
    for topic, msgs in original.items():
        bad = [i for i, (a, b) in enumerate(zip(msgs, again[topic])) if not same(a, b)]
        assert not bad, f'{topic}: {len(bad)} messages differ, first at index {bad[0]}'
    # the comparison is not vacuous: consecutive steps differ
    assert not same(
        original['/follower_1/joint_states'][1], original['/follower_1/joint_states'][2]
    )


@pytest.mark.slow
def test_the_replay_of_the_reference_bag_took_the_recorded_duration(round_trip):
    out = round_trip['replay'].stdout
    took, late = float(sent_in(out, 'rate 1')), lateness(out)[1]
    want = bag_info(BAG)['duration_ns'] / NS_PER_S
    # never early; late by no more than the lateness the replay reports (a loaded machine, a
    # reader that acknowledges slowly)
    assert want - 0.05 <= took <= 1.01 * want + 0.05 + late, (took, want, late)


def sent_in(out: str, how: str) -> str:
    """Return the seconds the replay's summary line says it sent for."""
    m = re.search(rf'in ([0-9.]+) s \(\d+ pass(es)?, {how}', out)
    assert m, out
    return m.group(1)


def lateness(out: str) -> tuple[float, float]:
    """Return the (mean, max) lateness in seconds that the replay's summary line reports."""
    m = re.search(r'late by ([0-9.]+) ms on average, ([0-9.]+) ms at most', out)
    assert m, out
    return float(m.group(1)) / 1e3, float(m.group(2)) / 1e3


# --- 2. a subscriber started during a replay: the recorded pace ----------------------------------


def _spans(arrivals: list[tuple[float, int]], log_of: dict[int, int], rate: float):
    """Return (received, recorded / rate): each message's seconds after the first one's."""
    arr = np.array([a for a, _ in arrivals])
    log = np.array([log_of[s] for _, s in arrivals], dtype=np.int64)
    return arr - arr[0], (log - log[0]) / NS_PER_S / rate


def pacing_errors(arrivals: list[tuple[float, int]], log_of: dict[int, int], rate: float):
    """
    (span received, span recorded / rate, |arrival - recorded pace| per message).

    The deviations are taken after aligning both time lines by their median offset, so that one
    late first message (this VM stalls a process for 15-30 ms now and then even when idle) does not
    shift them all.
    """
    got, want = _spans(arrivals, log_of, rate)
    diff = got - want
    return got[-1], want[-1], np.abs(diff - np.median(diff))


def caught_up(arrivals: list[tuple[float, int]], log_of: dict[int, int], rate, slack: float):
    """
    Return the messages of a pass from the one where a subscriber that joined it is caught up.

    What was sent before it matched reaches it in one burst (transient local), faster than the
    recorded pace, so the arrival lags the pace less and less; once the backlog is through, the lag
    stays level. Caught up: the first message whose lag is within ``slack`` of the level (the
    median lag over the pass's second half).
    """
    got, want = _spans(arrivals, log_of, rate)
    lag = got - want
    level = np.median(lag[len(lag) // 2:])
    return arrivals[int(np.argmax(lag <= level + slack)):]


@pytest.mark.slow
def test_a_subscriber_joining_a_looping_replay_gets_the_recorded_pace_and_only_the_chosen_topics():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    rate, offset = 2.0, 6.0  # passes of (10.14 - 6) / 2 = 2.07 s
    domain = fresh_domain()
    info = bag_info(BAG)
    since = info['start_ns'] + int(offset * NS_PER_S)
    log_of = {}  # the leader's stamp -> its recorded log time (stamps are unique: one per step)
    for _, _, t, data in read_bag(BAG, ['/leader/reference']):
        if t >= since:
            log_of[stamp_ns(deserialize_message(data, JointState))] = t
    with running(
        replay_cmd(
            BAG,
            '--rate',
            rate,
            '--start',
            offset,
            '--loop',
            '--topics',
            '/leader/reference,/follower_1/tau',
        ),
        domain,
    ) as proc:
        time.sleep(
            1.0
        )  # the replay is sending (nobody listens yet): this subscriber joins during the replay
        listener = Listener(
            domain,
            {
                '/leader/reference': 'sensor_msgs/msg/JointState',
                '/follower_2/joint_states': 'sensor_msgs/msg/JointState',
                '/follower_1/tau': 'sensor_msgs/msg/JointState',
            },
        )
        try:
            leader = listener.got['/leader/reference']
            assert listener.spin_until(lambda: len(leader) > 0, DISCOVERY + 10), (
                'no message after discovery'
            )
            pubs = listener.probe.node.get_publishers_info_by_topic('/leader/reference')
            two_pass_boundaries = passes_began(leader, 2)
            assert listener.spin_until(two_pass_boundaries, 12.0), two_pass_boundaries.seen
        finally:
            listener.close()
        assert proc.poll() is None, proc.communicate()[1]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    print(out.splitlines()[0])
    mean_late, max_late = lateness(out)
    # --topics: nothing else is published
    assert listener.got['/follower_2/joint_states'] == []
    assert len(listener.got['/follower_1/tau']) > 0
    assert set(printed_counts(out)) == {'/leader/reference', '/follower_1/tau'}
    # the offered QoS is the recorded one (reliable, transient local: the team's)
    assert len(pubs) == 1
    assert pubs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert pubs[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    # --start: every message received is from the window; split into passes where the stamps go
    # back
    arrivals = [(a, stamp_ns(deserialize_message(d, JointState))) for a, d in leader]
    assert all(s in log_of for _, s in arrivals)
    passes, cur = [], [arrivals[0]]
    for prev, nxt in zip(arrivals, arrivals[1:]):
        if nxt[1] < prev[1]:
            passes.append(cur)
            cur = []
        cur.append(nxt)
    passes.append(cur)
    # --loop: the second pass is whole, from the start offset on (nothing lost)
    assert [s for _, s in passes[1]] == sorted(log_of, key=log_of.get)
    # the pace: a whole pass, and the pass the subscriber joined from where it caught up (the
    # messages sent while it was being matched arrive in one burst)
    joined = caught_up(passes[0], log_of, rate, 0.005 + mean_late)
    for name, p in (('whole pass', passes[1]), ('joined pass', joined)):
        if name == 'joined pass' and len(p) < 200:
            continue  # joined near the end of the pass
        span_got, span_want, dev = pacing_errors(p, log_of, rate)
        print(
            f'{name}: {len(p)} messages over {span_want:.3f} s: span error '
            f'{1e3 * (span_got - span_want):+.1f} ms; arrival vs recorded pace: median '
            f'{1e3 * np.median(dev):.2f} ms, p90 {1e3 * np.percentile(dev, 90):.2f} ms, p95 '
            f'{1e3 * np.percentile(dev, 95):.2f} ms, max {1e3 * dev.max():.2f} ms'
        )
        # within what the replay reports of its own lateness (a loaded machine delays it): a
        # replay that ignores the pace fails the span, one that sends in bursts the median; the
        # 75th percentile bounds the stragglers (36 ms measured with a busy loop competing for
        # the 2 cores)
        assert abs(span_got - span_want) <= 0.1 * span_want + 0.05 + max_late, (
            name,
            span_got,
            span_want,
            max_late,
        )
        assert np.median(dev) < 0.005 + mean_late and np.percentile(dev, 75) < 0.05 + max_late, (
            name,
            mean_late,
            max_late,
        )


# --- 2b. --clock on a bag without /clock ---------------------------------------------------------


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    """300 JointStates at ~2 ms (0.6 s), a transient-local status topic, no /clock."""
    from multiagent_ptc.bag import BagWriter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    path = str(tmp_path_factory.mktemp('small') / 'small')
    w = BagWriter(path)
    w.add_topic(
        '/leader/reference',
        'sensor_msgs/msg/JointState',
        [
            {
                'history': 'keep_last',
                'depth': 50,
                'reliability': 'reliable',
                'durability': 'volatile',
            }
        ],
    )
    w.add_topic(
        '/status',
        'std_msgs/msg/String',
        [
            {
                'history': 'keep_last',
                'depth': 5,
                'reliability': 'reliable',
                'durability': 'transient_local',
            }
        ],
    )
    base = 1_700_000_000_123_456_789
    for i in range(300):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
        msg.name = ['j1', 'j2']
        msg.position = [0.1 * i, -1.0 / (i + 1)]
        msg.velocity = [float(i), 2.5]
        w.write(
            '/leader/reference', serialize_message(msg), base + i * 2_000_000 + (i % 3) * 100_000
        )
        if i % 100 == 0:
            w.write('/status', serialize_message(String(data=f'at {i}')), base + i * 2_000_000 + 1)
    w.close()
    return path


@pytest.mark.slow
def test_clock_publishes_the_recorded_times_and_qos_follows_the_bag(small_bag):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    domain = fresh_domain()
    recorded = [(t, d) for _, _, t, d in read_bag(small_bag, ['/leader/reference'])]
    listener = Listener(
        domain,
        {
            '/clock': 'rosgraph_msgs/msg/Clock',
            '/leader/reference': 'sensor_msgs/msg/JointState',
            '/status': 'std_msgs/msg/String',
        },
    )
    with running(
        replay_cmd(small_bag, '--clock', '--wait-subscribers', 1, harness=True), domain
    ) as proc:
        try:
            leader = listener.got['/leader/reference']
            listener.spin_until(lambda: len(leader) > 0 or proc.poll() is not None, DISCOVERY + 20)
            status = listener.probe.node.get_publishers_info_by_topic('/status')  # while it runs
            ref = listener.probe.node.get_publishers_info_by_topic('/leader/reference')
            listener.spin_until(lambda: proc.poll() is not None, 20)
            listener.spin_until(lambda: False, 0.2)  # the last messages still on their way
        finally:
            listener.close()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert printed_counts(out)['/leader/reference'] == 300 and printed_counts(out)['/status'] == 3
    # every message, by value, in order
    got = [deserialize_message(d, JointState) for _, d in leader]
    want = [deserialize_message(d, JointState) for _, d in recorded]
    assert len(got) == 300
    for a, b in zip(got, want):
        assert stamp_ns(a) == stamp_ns(b) and list(a.name) == list(b.name)
        assert np.array_equal(a.position, b.position) and np.array_equal(a.velocity, b.velocity)
    # the clock: ticks every 1 ms of bag time from the first log time, and the last log time at the
    # end
    first, last = recorded[0][0], recorded[-1][0]
    ticks = list(range(first, last + 1, 1_000_000)) + [last]
    assert printed_counts(out)['/clock'] == len(ticks)
    clock = [(a, deserialize_message(d, Clock).clock) for a, d in listener.got['/clock']]
    values = [c.sec * 1_000_000_000 + c.nanosec for _, c in clock]
    assert values[-1] == last and set(values) <= set(ticks)
    assert all(x < y for x, y in zip(values, values[1:]))
    assert len(values) >= 0.9 * len(
        ticks
    )  # the first ticks may go before /clock's subscriber matched
    span_want = (values[-1] - values[0]) / NS_PER_S
    span_got = clock[-1][0] - clock[0][0]
    assert abs(span_got - span_want) <= 0.1 * span_want + 0.05
    # QoS as offered in the bag
    assert [p.qos_profile.durability for p in status] == [DurabilityPolicy.TRANSIENT_LOCAL]
    assert [p.qos_profile.reliability for p in ref] == [ReliabilityPolicy.RELIABLE]
    assert [p.qos_profile.durability for p in ref] == [DurabilityPolicy.VOLATILE]


def test_qos_from_mixed_profiles_follows_rosbag2_rules():
    from multiagent_ptc.nodes.replay import qos_from_profiles
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    q = qos_from_profiles(
        [{'reliability': 'reliable', 'durability': 'transient_local', 'depth': 7}]
    )
    assert (q.reliability, q.durability, q.history, q.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.TRANSIENT_LOCAL,
        HistoryPolicy.KEEP_LAST,
        7,
    )
    q = qos_from_profiles(
        [
            {'reliability': 'reliable', 'depth': 7},
            {'reliability': 'best_effort', 'durability': 'transient_local', 'depth': 20},
        ]
    )
    assert (q.reliability, q.durability, q.depth) == (
        ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.VOLATILE,
        20,
    )
    q = qos_from_profiles([{'history': 'keep_all', 'depth': 0, 'deadline': {'sec': 1, 'nsec': 5}}])
    assert q.history == HistoryPolicy.KEEP_ALL and q.deadline.nanoseconds == 1_000_000_005
    q = qos_from_profiles([])
    assert (q.reliability, q.durability, q.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.VOLATILE,
        1000,
    )


def test_qos_overrides_replace_only_the_policies_they_name(tmp_path):
    from multiagent_ptc.core.errors import ConfigError
    from multiagent_ptc.nodes.replay import load_qos_overrides, qos_from_profiles
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    f = tmp_path / 'qos.yaml'
    f.write_text(
        '/leader/reference:\n  durability: transient_local\n  depth: 20\n'
        '/status:\n  reliability: best_effort\n  deadline:\n    sec: 2\n    nsec: 5\n'
    )
    over = load_qos_overrides(str(f), ['/leader/reference', '/status', '/other'])
    assert over == {
        '/leader/reference': {'durability': 'transient_local', 'depth': 20},
        '/status': {'reliability': 'best_effort', 'deadline': {'sec': 2, 'nsec': 5}},
    }
    volatile = [{'reliability': 'reliable', 'durability': 'volatile', 'depth': 1000}]
    q = qos_from_profiles(volatile, over['/leader/reference'])
    assert (q.reliability, q.durability, q.history, q.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.TRANSIENT_LOCAL,
        HistoryPolicy.KEEP_LAST,
        20,
    )
    q = qos_from_profiles(volatile, over['/status'])
    assert (q.reliability, q.durability, q.deadline.nanoseconds) == (
        ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.VOLATILE,
        2_000_000_005,
    )
    for text, needle in [
        ('/nope: {durability: volatile}', '/nope: is not a topic of the bag'),
        ('/status: {durability: sometimes}', 'durability'),
        ('/status: {colour: red}', "unknown QoS key 'colour'"),
        ('/status: {liveliness: manual_by_node}', 'liveliness must be one of'),
        ('- /status', 'must map topic names'),
    ]:
        f.write_text(text)
        with pytest.raises(ConfigError, match=needle):
            load_qos_overrides(str(f), ['/status'])
    with pytest.raises(ConfigError, match='cannot read it'):
        load_qos_overrides(str(tmp_path / 'missing.yaml'), ['/status'])


@pytest.mark.slow
def test_an_old_volatile_bag_plays_into_real_followers_with_a_qos_override(tmp_path):
    """
    An old volatile bag plays into real followers with a QoS override.

    A bag recorded before the state topics became transient local (its follower_1 states offered
    volatile, as the first reference bag did) plays into followers 2 and 3 with
    ``--qos-profile-overrides-path`` asking for transient local, their readers' durability; they
    run the whole run on the replayed states and end where the recorded followers ended, to 1e-9.
    """
    from launching import Team
    from multiagent_ptc.bag import BagWriter
    from multiagent_ptc.bag.qos import DEFAULT_QOS
    from multiagent_ptc.core.runahead import topic_depth
    from multiagent_ptc.nodes.common import in_namespace, qos_profile, state_topic
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    topic = in_namespace(state_topic(1))  # as the bag names it
    old = str(tmp_path / 'old')
    w = BagWriter(old)
    w.add_topic(
        topic, 'sensor_msgs/msg/JointState', [dict(DEFAULT_QOS)]
    )  # reliable, volatile, keep_last 1000
    for t, _, log_time, data in read_bag(BAG, [topic]):
        w.write(t, data, log_time)
    w.close()
    assert [p['durability'] for p in bag_info(old)['topics'][0]['offered_qos_profiles']] == [
        'volatile'
    ]
    overrides = tmp_path / 'qos.yaml'
    # and a writer history of the whole run: a replay is paced by the recorded times, not by its
    # readers, and a keep-last 1000 writer overwrites what a follower on a loaded machine has not
    # taken yet (the follower then waits for a step that never comes)
    overrides.write_text(f'{topic}:\n  durability: transient_local\n  depth: 10001\n')
    recorded = read_values(BAG)
    final = {i: recorded[in_namespace(state_topic(i))][-1] for i in (2, 3)}
    # a replay is paced by the recorded times, not by its readers: a window of 2000 lets the
    # followers accept samples up to 4 * 2000 + 3 steps (8 s) ahead of the step they are at while
    # they end their start-up waits, which watch the graph for as long again as discovery took
    team = Team(PAPER, str(tmp_path), record=False, params={'window': 2000, 'timeout': 30.0})
    procs = {i: team.start_node(f'follower_{i}', 'follower', {'agent_id': i}) for i in (2, 3)}
    probe = GraphProbe(team.domain)  # the followers' state reader (the leader's, in a team)
    last = {}
    probe.subs = [
        probe.node.create_subscription(
            JointState,
            state_topic(i),
            lambda m, i=i: last.__setitem__(i, m),
            qos_profile(topic_depth(2000)),
        )
        for i in (2, 3)
    ]
    executor = SingleThreadedExecutor(context=probe.context)
    executor.add_node(probe.node)
    try:
        with running(
            replay_cmd(
                old,
                '--wait-subscribers',
                2,
                '--qos-profile-overrides-path',
                overrides,
                harness=True,
            ),
            team.domain,
        ) as rep:
            deadline = time.monotonic() + 120
            while any(p.poll() is None for p in procs.values()):
                assert time.monotonic() < deadline, {
                    i: team.log(f'follower_{i}')[-2000:] for i in procs
                }
                executor.spin_once(timeout_sec=0.05)
            # a follower exits once its readers acknowledged every state; on a loaded machine the
            # last ones may still wait in the probe's queue: take them all
            drain = time.monotonic() + 30
            while time.monotonic() < drain and any(
                i not in last or stamp_ns(last[i]) < stamp_ns(final[i]) for i in procs
            ):
                executor.spin_once(timeout_sec=0.05)
            out, err = rep.communicate(timeout=30)
    finally:
        executor.shutdown()
        probe.close()
        team.stop()
    assert rep.returncode == 0, err
    assert printed_counts(out) == {topic: 10001}
    for i, proc in procs.items():
        assert proc.returncode == 0, team.log(f'follower_{i}')[-2000:]
        assert 'done: 10000 steps' in team.log(f'follower_{i}')
        assert stamp_ns(last[i]) == stamp_ns(final[i])
        np.testing.assert_allclose(last[i].position, final[i].position, rtol=0, atol=1e-9)


# --- 3. --topics, --start, --loop, SIGINT --------------------------------------------------------


@pytest.mark.slow
def test_topics_and_start_select_what_is_sent():
    info = bag_info(BAG)
    topics = ['/follower_1/tau', '/leader/reference']
    start = round(bag_seconds() - 1.0, 3)  # the last second of the bag
    res = run(
        replay_cmd(BAG, '--rate', 0, '--topics', ','.join(topics), '--start', start, harness=True),
        fresh_domain(),
    )
    assert res.returncode == 0, res.stderr
    want = bag_counts(BAG, info['start_ns'] + int(start * NS_PER_S), topics)
    assert printed_counts(res.stdout) == want
    assert 0 < want['/leader/reference'] < 10001 / 5


@pytest.mark.slow
def test_as_fast_as_possible_loses_nothing_to_a_reliable_reader():
    """
    ``--rate 0`` sends as fast as the readers acknowledge.

    The reader keeps all and takes nothing for a while once the first state has come: its
    history fills and it stops acknowledging. An unpaced keep-last writer would overwrite the
    states it has not acknowledged (gone for good); the replay waits instead, and every state
    arrives, in order.
    """
    from multiagent_ptc.nodes.common import stamp_of_cdr

    topic = '/follower_1/joint_states'
    want = bag_counts(BAG, topics=[topic])[topic]
    domain = fresh_domain()
    listener = Listener(domain, {topic: 'sensor_msgs/msg/JointState'}, keep_all=True)
    got = listener.got[topic]
    try:
        cmd = replay_cmd(BAG, '--rate', 0, '--topics', topic, '--wait-subscribers', 1)
        with running(cmd, domain) as proc:
            assert listener.spin_until(lambda: len(got) > 0, 60), proc.poll()
            time.sleep(2.0)  # a reader that takes nothing for a while (a slow one), on purpose
            assert listener.spin_until(lambda: proc.poll() is not None, 120), 'replay still runs'
            out, err = proc.communicate()
            assert proc.returncode == 0, err
            # it ended once its reader acknowledged everything: all of it is here
            listener.spin_until(lambda: len(got) >= want, 10)
    finally:
        listener.close()
    assert printed_counts(out) == {topic: want}
    stamps = [stamp_of_cdr(data) for _, data in got]
    assert len(stamps) == want and stamps == sorted(stamps)


@pytest.mark.slow
def test_library_call_with_clock_replays_the_recorded_clock_instead_of_making_one():
    """
    Check that ``replay()`` initialises rclpy itself.

    --clock on a bag with /clock adds the recorded /clock.
    """
    code = (
        'import json, sys\nfrom multiagent_ptc.nodes.replay import replay\ncounts = '
        f"replay({BAG!r}, rate=0, topics=['/leader/reference'], start_offset=9.5, "
        'clock=True)\nprint(json.dumps(counts))\n'
    )
    res = run([sys.executable, '-c', code], fresh_domain())
    assert res.returncode == 0, res.stderr
    import json

    want = bag_counts(
        BAG, bag_info(BAG)['start_ns'] + 9_500_000_000, ['/leader/reference', '/clock']
    )
    assert json.loads(res.stdout.strip().splitlines()[-1]) == want and len(want) == 2


@pytest.mark.slow
def test_loop_repeats_until_sigterm():
    start = round(bag_seconds() - 0.24, 3)  # passes of the bag's last 0.24 s
    one_pass = bag_counts(
        BAG, bag_info(BAG)['start_ns'] + int(start * NS_PER_S), ['/leader/reference']
    )['/leader/reference']
    domain = fresh_domain()
    with running(
        replay_cmd(BAG, '--loop', '--start', start, '--topics', '/leader/reference'),
        domain,
    ) as proc:
        # until a subscriber has seen the third pass begin (the stamps went back twice)
        listener = Listener(domain, {'/leader/reference': 'sensor_msgs/msg/JointState'})
        try:
            third_pass = passes_began(listener.got['/leader/reference'], 2)
            assert listener.spin_until(third_pass, DISCOVERY + 30), third_pass.seen
        finally:
            listener.close()
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    n = printed_counts(out)['/leader/reference']
    assert n > 2 * one_pass, (n, one_pass)
    assert int(re.search(r'\((\d+) passes', out).group(1)) >= 3


@pytest.mark.slow
def test_sigint_mid_replay_exits_0_promptly_with_the_counts_so_far():
    domain = fresh_domain()
    with running(replay_cmd(BAG), domain) as proc:
        # until a subscriber gets messages: the replay is under way in its 10 s bag
        listener = Listener(domain, {'/leader/reference': 'sensor_msgs/msg/JointState'})
        try:
            got = listener.got['/leader/reference']
            assert listener.spin_until(lambda: len(got) >= 100, DISCOVERY + 30)
        finally:
            listener.close()
        assert proc.poll() is None
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        stopped_in = time.monotonic() - t0
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert stopped_in < 3.0
    total = sum(printed_counts(out).values())
    assert 0 < total < 56722


# --- 4. bad input: one line on stderr, exit 2 ----------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    'case', ['missing', 'broken', 'topic', 'rate', 'start', 'qos_topic', 'startup_timeout']
)
def test_bad_input_exits_2_with_one_line(tmp_path, case):
    bag, extra = BAG, []
    if case == 'missing':
        bag = tmp_path / 'no_such_bag'
    elif case == 'broken':
        bag = tmp_path / 'broken'
        bag.mkdir()
        (bag / 'broken_0.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(200))
    elif case == 'topic':
        extra = ['--topics', '/nope']
    elif case == 'rate':
        extra = ['--rate', '-1']
    elif case == 'qos_topic':
        (tmp_path / 'qos.yaml').write_text('/nope:\n  durability: transient_local\n')
        extra = ['--qos-profile-overrides-path', tmp_path / 'qos.yaml']
    elif case == 'startup_timeout':
        extra = ['--startup-timeout', 'nan']
    else:
        extra = ['--start', '99']
    t0 = time.monotonic()
    res = run(replay_cmd(bag, *extra), fresh_domain(), timeout=60)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'Traceback' not in res.stderr, res.stderr
    assert res.stdout == ''
    assert time.monotonic() - t0 < 20
