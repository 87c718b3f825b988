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
Recorder node: every topic of a run, as received (raw CDR), into an MCAP bag in rosbag2's layout.

  ros2 run multiagent_ptc recorder --ros-args -p scenario:=paper.yaml -p bag:=bags/run1

It subscribes to the leader's, every follower's and (lockstep) the clock topic, each as soon as a
publisher of it appears, with the QoS adapted to what the publishers offer (transient local for the
team's nodes, so nothing published before the match is missed; volatile for a replayed old bag) and
records their offered QoS in the bag, as rosbag2 does. It writes each message with its receive
time, flushes small chunks every ``flush_period`` seconds (so a SIGKILL loses at most what it
received since; ``multiagent-ptc bag recover`` completes such a file), and stops by itself once the
leader and every follower have reported the last step (``stop_when_done``), or on SIGINT/SIGTERM,
closing a complete bag either way.

In lockstep, after each flush it publishes on /recorder/progress the newest step p up to which
every state and reference is flushed; the leader holds the team when p falls more than
:meth:`~multiagent_ptc.core.runahead.RunAhead.recorder_lead` steps behind it, so a SIGKILL loses at
most that much of the team's time, however slowly this process keeps up (docs/reliability.md);
so ``flush_period`` is at most ``LOCKSTEP_FLUSH_MAX`` there (half the leader's silence bound).
"""

from __future__ import annotations

import os
import sys
import time

from .common import (
    CLOCK_TOPIC,
    declare,
    declare_scheduling,
    declare_seconds,
    diagnostics_topic,
    LEADER_TOPIC,
    LIVELINESS_LEASE,
    LOCKSTEP_FLUSH_MAX,
    message_class,
    NodeFailure,
    ProcessNode,
    qos_profile,
    RECORDER_PROGRESS_TOPIC,
    resolve_scenario,
    set_stamp,
    stamp_of_cdr,
    STARTUP_TIMEOUT,
    state_topic,
    subscription_qos_for,
    tau_topic,
    wait_limit,
    WINDOW,
)
from ..core.modes import LOCKSTEP, MODE_HELP, MODE_RULE, RUN_MODES


def run_topics(scenario, mode: str) -> list[tuple[str, str]]:
    """(topic, type) of every topic a run publishes (names relative to the team's namespace)."""
    topics = [(LEADER_TOPIC, 'sensor_msgs/msg/JointState')]
    if mode == LOCKSTEP:
        topics.append((CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock'))
    for i in range(1, scenario.agents + 1):
        topics += [
            (state_topic(i), 'sensor_msgs/msg/JointState'),
            (tau_topic(i), 'sensor_msgs/msg/JointState'),
            (diagnostics_topic(i), 'diagnostic_msgs/msg/DiagnosticArray'),
        ]
    return topics


class Recorder(ProcessNode):
    process_name = 'recorder'

    def __init__(self, stop):
        from ..bag import BagWriter
        from ..core import scenario as scenario_mod
        from ..core.errors import ConfigError
        from ..core.runahead import RunAhead
        from ..core.stamps import stamp_ns

        super().__init__(stop, 'recorder')
        node = self.node
        self.writer = None
        path = declare(node, 'scenario', '', 'scenario YAML file')
        bag = declare(node, 'bag', '', 'bag folder to create (rosbag2 layout)')
        self.mode = declare(node, 'mode', LOCKSTEP, MODE_HELP)
        window = int(
            declare(node, 'window', WINDOW, 'run-ahead window of the run (sets queue depths)')
        )
        self.flush_period = declare_seconds(
            node, 'flush_period', 0.1, 'seconds between flushes of complete chunks'
        )
        self.stop_when_done = bool(
            declare(node, 'stop_when_done', True, 'stop after the last step of the run')
        )
        self.timeout = declare_seconds(
            node, 'timeout', 120.0, 'seconds without any message before failing'
        )
        if self.mode not in RUN_MODES:
            raise ConfigError('mode', MODE_RULE, self.mode)
        if self.mode == LOCKSTEP and self.flush_period > LOCKSTEP_FLUSH_MAX:
            # the leader takes a recorder that reports no flush for RECORDER_SILENCE s for gone
            rule = f'must be <= {LOCKSTEP_FLUSH_MAX:g} s in lockstep'
            raise ConfigError('flush_period', rule, self.flush_period)
        declare_scheduling(self, control_loop=False)  # realtime: the nodes' nice value
        if not bag:
            raise ConfigError('bag', 'parameter is required (the bag folder to create)')
        if os.path.exists(bag) and os.listdir(bag):
            raise ConfigError('bag', 'folder exists and is not empty', bag)
        self.scenario = sc = scenario_mod.load(resolve_scenario(path))
        self.bag_dir = bag
        ahead = RunAhead(window, sc.agents)
        self.depth = ahead.recorder_depth
        # past the team's start barrier once every paced topic is beyond this stamp
        self.startup_end_ns = stamp_ns(ahead.startup_steps, sc.simulation.dt)
        import json

        from ..recorded_run import CUSTOM_KEY

        # the namespace too: a bag is read back by its topics' absolute names
        # (recorded_run.load_run)
        constants = {
            CUSTOM_KEY: json.dumps({**sc.summary(self.mode), 'namespace': node.get_namespace()})
        }
        self.writer = BagWriter(bag, custom_data=constants)
        # also inside the MCAP (written at once), so that a recovered bag still knows its run
        self.writer.add_metadata(CUSTOM_KEY, constants)
        with open(sc.source, 'rb') as f:
            self.writer.add_attachment('scenario.yaml', 'application/yaml', f.read())
        self.counts = {}
        self.last_stamp = {}
        self.subs = []
        # its team's topics: resolved against this node's namespace; subscribed once a publisher
        # appears
        self.pending = [
            (node.resolve_topic_name(t), type_name) for t, type_name in run_topics(sc, self.mode)
        ]
        for topic, _ in self.pending:
            self.counts[topic] = 0
        self.end_ns = stamp_ns(sc.steps, sc.simulation.dt)
        resolve = node.resolve_topic_name
        self.done_topics = [
            resolve(t)
            for t in [LEADER_TOPIC] + [diagnostics_topic(i) for i in range(1, sc.agents + 1)]
        ]
        self.paced_topics = [
            resolve(t) for t in [LEADER_TOPIC] + [state_topic(i) for i in range(1, sc.agents + 1)]
        ]
        self.progress_pub = None
        if self.mode == LOCKSTEP:
            from rosgraph_msgs.msg import Clock

            self.Clock = Clock
            # liveliness: the leader stops waiting for a recorder that is gone (killed)
            self.progress_pub = node.create_publisher(
                Clock, RECORDER_PROGRESS_TOPIC, qos_profile(1, LIVELINESS_LEASE)
            )
        self.start_executor()
        self._last_rx = time.monotonic()

    def subscribe_discovered(self) -> None:
        """Subscribe to every pending topic that has publishers now, with QoS adapted to theirs."""
        still = []
        for topic, type_name in self.pending:
            offered = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not offered:
                still.append((topic, type_name))
                continue
            self.writer.add_topic(topic, type_name, offered)
            sub = self.node.create_subscription(
                message_class(type_name),
                topic,
                self._on_raw(topic),
                subscription_qos_for(offered, self.depth),
                raw=True,
            )
            self.subs.append(sub)
            self.executor.add_node(
                self.node
            )  # no-op if present; new entities are picked up on the next spin
        self.pending = still

    def _on_raw(self, topic: str):
        write = self.writer.write
        counts, last = self.counts, self.last_stamp

        def cb(data: bytes):
            now = time.time_ns()
            write(topic, data, now)
            counts[topic] += 1
            last[topic] = stamp_of_cdr(data)
            self._last_rx = time.monotonic()

        return cb

    def flush(self) -> None:
        """
        Flush the bag.

        In lockstep then publish the step up to which every state and reference is on disk (each
        topic arrives in step order: reliable, one writer).
        """
        newest = [self.last_stamp.get(t) for t in self.paced_topics]
        self.writer.flush()
        if self.progress_pub is None or None in newest:
            return
        msg = self.Clock()
        set_stamp(msg.clock, min(newest))
        self.progress_pub.publish(msg)

    def done(self) -> bool:
        return all(self.last_stamp.get(t, -1) >= self.end_ns for t in self.done_topics)

    def run(self) -> None:
        next_flush = time.monotonic() + self.flush_period
        self.node.get_logger().info(f'recording {len(self.pending)} topics to {self.bag_dir}')
        quiet_since = None
        while True:
            self.stop.check()
            if self.pending:
                self.subscribe_discovered()
            self.executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if now >= next_flush:
                self.flush()
                next_flush = now + self.flush_period
            if self.stop_when_done and self.done():
                # the last messages of other topics may still be on their way: wait for 0.3 s of
                # quiet
                if quiet_since is None or self._last_rx > quiet_since:
                    quiet_since = max(now, self._last_rx)
                elif now - quiet_since > 0.3:
                    return
            elif now - self._last_rx > self._limit():
                raise NodeFailure(
                    f'recorder: no message for {self._limit():g} s; bag closed at {self.bag_dir}'
                )

    def _limit(self) -> float:
        """
        Return the seconds without a message before failing.

        ``timeout`` once the team is past its start barrier (every paced topic beyond step
        ``RunAhead.startup_steps``); before that at least STARTUP_TIMEOUT: the team's nodes end
        their start-up waits before they publish, and the leader holds the team at its window
        until the slowest follower has reported once.
        """
        started = all(self.last_stamp.get(t, -1) > self.startup_end_ns for t in self.paced_topics)
        return wait_limit(self.timeout, STARTUP_TIMEOUT, not started)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            total = sum(self.counts.values())
            print(
                f'recorder: wrote {total} messages on {len(self.counts)} topics to {self.bag_dir}',
                file=sys.stderr,
            )
        super().close()


main = Recorder.main


if __name__ == '__main__':
    sys.exit(main())
