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
The bare probe of benchmarks/ceiling.py: a team of the project's shape with nothing else.

  python benchmarks/_probe.py CONFIG leader
  python benchmarks/_probe.py CONFIG followers 1,2,3 [--recorder]
  python benchmarks/_probe.py CONFIG recorder

CONFIG is a JSON file written by ceiling.py: the graph (0-based in-neighbours, pinning), the steps,
dt, the window, the joint names, each follower's event steps (from an in-process simulation of the
scenario), the diagnostics period in steps and the shape variant (durability, where the recorder
runs, how messages are published and taken), and ``out``: the folder each process writes its
result JSON into.

What runs is the team's message pattern and nothing more: the leader publishes the reference and
/clock every step and paces by every follower's state with the window; a follower publishes a
JointState with the scenario's joints every step, tau at its event steps, diagnostics every
``diag_every`` steps, and waits for its in-neighbours' (and the leader's) step k before it
publishes step k + 1; the recorder takes every topic raw and appends it to a file. No control law,
no checks. The QoS, the depths, the executor and the process wrapper are the project's
(nodes/common.py, core/runahead.py), so the probe differs from the team only in what a node does
per message.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from multiagent_ptc.core.runahead import RunAhead  # noqa: E402
from multiagent_ptc.core.stamps import stamp_ns, step_of  # noqa: E402
from multiagent_ptc.nodes.common import (  # noqa: E402
    CLOCK_TOPIC,
    diagnostics_topic,
    LEADER_TOPIC,
    LIVELINESS_LEASE,
    NodeFailure,
    qos_profile,
    run_process,
    set_stamp,
    stamp_of_cdr,
    state_topic,
    tau_topic,
)

NO_PROGRESS_S = 30.0  # a probe process that sees no progress this long gives up (exit code 1)
QUIET_S = 0.3  # the recorder stops after this much quiet once it has every topic's last step


def qos(cfg: dict, depth: int, lease: float | None = None):
    """Return the project's QoS, with the variant's durability."""
    from rclpy.qos import DurabilityPolicy

    q = qos_profile(depth, lease)
    if cfg['durability'] == 'volatile':
        q.durability = DurabilityPolicy.VOLATILE
    return q


def wait_matched(executor, stop, subs, pubs, what: str) -> None:
    """Until every subscription has a publisher and every (publisher, n) n subscribers."""
    deadline = time.monotonic() + 60.0
    while any(s.get_publisher_count() < 1 for s in subs) or any(
        p.get_subscription_count() < n for p, n in pubs
    ):
        if time.monotonic() > deadline:
            raise NodeFailure(f'probe {what}: peers missing after 60 s')
        stop.check()
        executor.spin_once(timeout_sec=0.02)


def write_result(cfg: dict, name: str, payload: dict) -> None:
    with open(os.path.join(cfg['out'], f'{name}.json'), 'w', encoding='utf-8') as f:
        json.dump(payload, f)


class StateMessage:
    """
    A follower's JointState of step k.

    A Python message filled per step (``message``), or the CDR of one serialised once, with the
    stamp patched in place (``bytes``).
    """

    def __init__(self, cfg: dict, frame: str):
        from sensor_msgs.msg import JointState

        self.dt = cfg['dt']
        self.names = list(cfg['joint_names'])
        self.n = len(self.names)
        self.JointState = JointState
        self.frame = frame
        self.raw = cfg['publish'] == 'bytes'
        if self.raw:
            from rclpy.serialization import serialize_message

            self.buf = bytearray(serialize_message(self.message(0, True)))
            self.stamp = struct.Struct('<iI')

    def message(self, k: int, state: bool):
        msg = self.JointState()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        msg.header.frame_id = self.frame
        msg.name = self.names
        if state:
            msg.position = [0.0] * self.n
            msg.velocity = [0.0] * self.n
        msg.effort = [0.0] * self.n
        return msg

    def state(self, k: int):
        if not self.raw:
            return self.message(k, True)
        self.stamp.pack_into(self.buf, 4, *divmod(stamp_ns(k, self.dt), 1_000_000_000))
        return bytes(self.buf)


class ProbeFollower:
    """One follower of the probe: one node, the project's topics, no control law."""

    def __init__(self, cfg: dict, number: int, executor, recorded: bool):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        import rclpy
        from sensor_msgs.msg import JointState

        i = number - 1
        self.number, self.K, self.dt = number, cfg['steps'], cfg['dt']
        self.node = rclpy.create_node(f'follower_{number}')
        depth = RunAhead(cfg['window'], cfg['agents']).topic_depth
        q = qos(cfg, depth)
        senders = list(cfg['in_neighbours'][i]) + (['leader'] if cfg['pinned'][i] else [])
        self.have = dict.fromkeys(senders, -1)
        typed = cfg['take'] == 'message'
        self.subs = [
            self.node.create_subscription(
                JointState,
                LEADER_TOPIC if s == 'leader' else state_topic(s + 1),
                self._on_input(s, typed),
                q,
                raw=not typed,
            )
            for s in senders
        ]
        self.state_pub = self.node.create_publisher(
            JointState, state_topic(number), qos(cfg, depth, LIVELINESS_LEASE)
        )
        self.tau_pub = self.node.create_publisher(JointState, tau_topic(number), q)
        self.diag_pub = self.node.create_publisher(DiagnosticArray, diagnostics_topic(number), q)
        self.expect = [
            (self.state_pub, cfg['out_degree'][i] + 1 + recorded),
            (self.tau_pub, int(recorded)),
            (self.diag_pub, int(recorded)),
        ]
        self.events = set(cfg['events'][i])
        self.diag_every = cfg['diag_every']
        self.msg = StateMessage(cfg, f'follower_{number}')
        self.DiagnosticArray, self.DiagnosticStatus, self.KeyValue = (
            DiagnosticArray,
            DiagnosticStatus,
            KeyValue,
        )
        executor.add_node(self.node)
        self.now = 0

    def _on_input(self, sender, typed: bool):
        have, dt = self.have, self.dt

        def cb(data):
            k = step_of(
                data.header.stamp.sec * 1_000_000_000 + data.header.stamp.nanosec
                if typed
                else stamp_of_cdr(data),
                dt,
            )
            if k is not None and k > have[sender]:
                have[sender] = k

        return cb

    def ready(self) -> bool:
        now = self.now
        return all(k >= now for k in self.have.values())

    def begin(self) -> None:
        self.state_pub.publish(self.msg.state(0))

    def step(self) -> None:
        k = self.now
        if k in self.events:
            self.tau_pub.publish(self.msg.message(k, False))
        self.state_pub.publish(self.msg.state(k + 1))
        if (k + 1) % self.diag_every == 0:
            self.diagnostics(k + 1)
        self.now = k + 1

    def diagnostics(self, k: int) -> None:
        msg = self.DiagnosticArray()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        st = self.DiagnosticStatus(
            level=self.DiagnosticStatus.OK,
            name=f'follower_{self.number}',
            hardware_id=f'arm_{self.number}',
            message=f'step {k}/{self.K}',
        )
        st.values = [self.KeyValue(key='step', value=str(k))]
        msg.status = [st]
        self.diag_pub.publish(msg)


class ProbeRecorder:
    """
    Every topic of the run, raw, appended to one file (length-prefixed).

    The receive times of the states give the stepping span, as the project's bag does
    (recorded_run.wall_span_s).
    """

    def __init__(self, cfg: dict, executor):
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        self.cfg = cfg
        self.node = rclpy.create_node('recorder')
        q = qos(cfg, RunAhead(cfg['window'], cfg['agents']).recorder_depth)
        topics = [(LEADER_TOPIC, JointState, False), (CLOCK_TOPIC, Clock, False)]
        for i in range(1, cfg['agents'] + 1):
            topics += [
                (state_topic(i), JointState, True),
                (tau_topic(i), JointState, False),
                (diagnostics_topic(i), DiagnosticArray, False),
            ]
        self.file = open(os.path.join(cfg['out'], 'recorded.bin'), 'wb')
        self.first_rx = self.last_rx = None
        self.count = 0
        self.last = {}
        self.end = stamp_ns(cfg['steps'], cfg['dt'])
        self.done_topics = [LEADER_TOPIC] + [
            diagnostics_topic(i) for i in range(1, cfg['agents'] + 1)
        ]
        self.subs = [
            self.node.create_subscription(cls, t, self._on_raw(t, state), q, raw=True)
            for t, cls, state in topics
        ]
        self._rx = time.monotonic()
        executor.add_node(self.node)

    def _on_raw(self, topic: str, state: bool):
        write, header = self.file.write, struct.Struct('<qI').pack
        last = self.last

        def cb(data: bytes):
            now = time.time_ns()
            write(header(now, len(data)))
            write(data)
            self.count += 1
            last[topic] = stamp_of_cdr(data)
            if state:
                self.first_rx = now if self.first_rx is None else self.first_rx
                self.last_rx = now
            self._rx = time.monotonic()

        return cb

    def done(self) -> bool:
        """Every topic's last step is here and nothing came for QUIET_S."""
        if all(self.last.get(t, -1) >= self.end for t in self.done_topics):
            return time.monotonic() - self._rx > QUIET_S
        if time.monotonic() - self._rx > NO_PROGRESS_S:
            raise NodeFailure('probe recorder: no message for 30 s')
        return False

    def close(self) -> None:
        self.file.close()
        write_result(
            self.cfg,
            'recorder',
            {'first_rx_ns': self.first_rx, 'last_rx_ns': self.last_rx, 'messages': self.count},
        )


def run_leader(cfg: dict, stop) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    K, N, dt, window = cfg['steps'], cfg['agents'], cfg['dt'], cfg['window']
    recorded = cfg['recorder'] != 'none'
    node = rclpy.create_node('leader')
    depth = RunAhead(window, N).topic_depth
    pub = node.create_publisher(JointState, LEADER_TOPIC, qos(cfg, depth))
    clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, qos(cfg, depth))
    progress = [-1] * N
    rx = {'first': None, 'last': None, 'moved': time.monotonic()}

    def on_state(i):
        def cb(data: bytes):
            k = step_of(stamp_of_cdr(data), dt)
            if k is not None and k > progress[i]:
                progress[i] = k
                now = time.time_ns()
                rx['first'] = now if rx['first'] is None else rx['first']
                rx['last'] = now
                rx['moved'] = time.monotonic()

        return cb

    subs = [
        node.create_subscription(
            JointState,
            state_topic(i + 1),
            on_state(i),
            qos(cfg, depth, LIVELINESS_LEASE),
            raw=True,
        )
        for i in range(N)
    ]
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    wait_matched(
        executor,
        stop,
        subs,
        [(pub, sum(cfg['pinned']) + recorded), (clock_pub, int(recorded))],
        'leader',
    )
    names = list(cfg['joint_names'])

    def wait_progress(k: int) -> None:
        while min(progress) < k:
            stop.check()
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - rx['moved'] > NO_PROGRESS_S:
                raise NodeFailure(f'probe leader: no progress for 30 s (followers at {progress})')

    for k in range(K + 1):
        if min(progress) < k - window:
            wait_progress(k - window)
        ns = stamp_ns(k, dt)
        c = Clock()
        set_stamp(c.clock, ns)
        clock_pub.publish(c)
        msg = JointState()
        set_stamp(msg.header.stamp, ns)
        msg.header.frame_id = 'leader'
        msg.name = names
        msg.position = [float(k)] * len(names)
        msg.velocity = [0.0] * len(names)
        pub.publish(msg)
        if k % 64 == 0:
            executor.spin_once(timeout_sec=0)
    wait_progress(K)
    write_result(cfg, 'leader', {'first_rx_ns': rx['first'], 'last_rx_ns': rx['last']})
    for p in (pub, clock_pub):
        from rclpy.duration import Duration

        p.wait_for_all_acked(Duration(seconds=5))
    executor.shutdown()
    node.destroy_node()


def run_followers(cfg: dict, stop, numbers: list[int], with_recorder: bool) -> None:
    from rclpy.duration import Duration
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    recorded = cfg['recorder'] != 'none'
    followers = [ProbeFollower(cfg, i, executor, recorded) for i in numbers]
    recorder = ProbeRecorder(cfg, executor) if with_recorder else None
    for f in followers:
        wait_matched(executor, stop, f.subs, f.expect, f'follower_{f.number}')
    for f in followers:
        f.begin()
    active, moved = list(followers), time.monotonic()
    while (
        active
    ):  # as nodes/host.py steps its followers: each as far as its inputs allow, then spin
        progressed = False
        for f in active:
            while f.now < f.K and f.ready():
                f.step()
                progressed = True
        active = [f for f in active if f.now < f.K]
        stop.check()
        executor.spin_once(timeout_sec=0 if progressed else 0.05)
        if progressed:
            moved = time.monotonic()
        elif time.monotonic() - moved > NO_PROGRESS_S:
            raise NodeFailure(
                f'probe followers: no progress for 30 s (at {[f.now for f in followers]})'
            )
    while recorder is not None and not recorder.done():
        stop.check()
        executor.spin_once(timeout_sec=0.02)
    if recorder is not None:
        recorder.close()
    for f in followers:
        for p in (f.state_pub, f.tau_pub, f.diag_pub):
            p.wait_for_all_acked(Duration(seconds=5))
    write_result(
        cfg, 'followers_' + '-'.join(map(str, numbers)), {'steps': [f.now for f in followers]}
    )
    executor.shutdown()
    for node in [f.node for f in followers] + ([recorder.node] if recorder else []):
        node.destroy_node()


def run_recorder(cfg: dict, stop) -> None:
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor()
    recorder = ProbeRecorder(cfg, executor)
    try:
        while not recorder.done():
            stop.check()
            executor.spin_once(timeout_sec=0.02)
    finally:
        recorder.close()
    executor.shutdown()
    recorder.node.destroy_node()


def main(argv: list[str]) -> int:
    with open(argv[1], encoding='utf-8') as f:
        cfg = json.load(f)
    role = argv[2]
    if role == 'leader':
        body = lambda _args, stop: run_leader(cfg, stop)  # noqa: E731
    elif role == 'followers':
        numbers = [int(x) for x in argv[3].split(',')]
        body = lambda _args, stop: run_followers(  # noqa: E731
            cfg, stop, numbers, '--recorder' in argv
        )
    elif role == 'recorder':
        body = lambda _args, stop: run_recorder(cfg, stop)  # noqa: E731
    else:
        print(f'probe: unknown role {role!r} (leader, followers, recorder)', file=sys.stderr)
        return 2
    return run_process(body, f'probe_{role}', [argv[0]])


if __name__ == '__main__':
    sys.exit(main(sys.argv))
