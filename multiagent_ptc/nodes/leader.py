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
Leader node: publishes the reference y_d, y_d' (sensor_msgs/JointState) at every step.

  ros2 run multiagent_ptc leader --ros-args -p scenario:=paper.yaml

realtime: without ``start_at``, the leader waits until every follower has reported its first
state, then publishes the team's start (``leader/start``: the wall-clock time of step 0, a moment
ahead) and steps from there on; with ``start_at`` every node starts at that time by its own clock.

lockstep: publishes step k, and /clock = t_k, only when every follower has reported step k - window
or later (it hears their joint states), so no node runs more than ``window`` steps ahead and every
queue stays bounded; it ends when every follower has reached the last step. Recorded (``record``),
it also waits for the recorder: step k only when the recorder has flushed every state and reference
up to step k - ``RunAhead.recorder_lead`` (its /recorder/progress), so that a killed recorder loses
a bounded part of the run; a recorder whose liveliness lapses (killed), or that reports no newer
flushed step for ``RECORDER_SILENCE`` seconds while every follower's state of a later step is out,
is no longer waited for, and the run goes on unrecorded. It logs the recorder's largest lag at the
end. realtime: publishes at wall-clock pace from ``start_at``. When no follower moves for
``timeout`` seconds it stops with one line naming the followers that are gone (their state's
liveliness lease lapsed: killed) apart from those merely waiting.
"""

from __future__ import annotations

import sys
import time

from .common import (
    CLOCK_TOPIC,
    control_loop_priority,
    declare_run_parameters,
    LEADER_TOPIC,
    liveliness_lapsed,
    LIVELINESS_LEASE,
    NodeFailure,
    ProcessNode,
    qos_profile,
    RECORDER_PROGRESS_TOPIC,
    RECORDER_SILENCE,
    resolve_scenario,
    set_stamp,
    stamp_of_cdr,
    START_LEAD,
    START_TOPIC,
    state_topic,
    wait_limit,
)
from ..core.modes import LOCKSTEP, REALTIME
from ..core.pacing import due
from ..core.stamps import NS_PER_S, stamp_ns, step_of


class Leader(ProcessNode):
    process_name = 'leader'

    def __init__(self, stop):
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from ..core import scenario as scenario_mod
        from ..core.runahead import RunAhead

        super().__init__(stop, 'leader')
        node = self.node
        path = declare_run_parameters(self, 'seconds without follower progress before failing')
        self.scenario = sc = scenario_mod.load(resolve_scenario(path))
        self.dt, self.K, self.N = sc.simulation.dt, sc.steps, sc.agents
        self.JointState, self.Clock = JointState, Clock
        ahead = RunAhead(self.window, sc.agents)
        depth = ahead.topic_depth
        qos = qos_profile(depth)
        self.pub = node.create_publisher(JointState, LEADER_TOPIC, qos)
        from .common import IdentityCheck  # a second team's leader refuses to start

        self.identity = IdentityCheck(node, self.pub, 'leader')
        self.clock_pub = (
            node.create_publisher(Clock, CLOCK_TOPIC, qos) if self.mode == LOCKSTEP else None
        )
        self.progress = [-1] * self.N
        self.gone = [
            False
        ] * self.N  # the follower's liveliness lapsed (killed, or starved for a lease)
        self.subs = []
        # realtime without start_at: the start barrier (every follower reported), then the start
        self.barrier = self.mode == REALTIME and self.start_at <= 0
        self.start_pub = (
            node.create_publisher(Clock, START_TOPIC, qos_profile(1)) if self.barrier else None
        )
        if self.mode == LOCKSTEP or self.barrier:
            from rclpy.event_handler import SubscriptionEventCallbacks

            state_qos = qos_profile(depth, LIVELINESS_LEASE)
            for i in range(self.N):
                # raw: only the stamp is read, straight from the CDR bytes (no Python message per
                # step)
                events = SubscriptionEventCallbacks(liveliness=self._on_liveliness(i))
                self.subs.append(
                    node.create_subscription(
                        JointState,
                        state_topic(i + 1),
                        self._on_state(i),
                        state_qos,
                        raw=True,
                        event_callbacks=events,
                    )
                )
        # the recorder's flushed step: -1 before its first report; None when it is not waited for
        self.recorder = -1 if self.mode == LOCKSTEP and self.record else None
        self.recorder_lead = ahead.recorder_lead(self.dt)
        self.recorder_lag = 0  # the largest (step published - recorder's flushed step) seen
        self._recorder_rx = time.monotonic()  # when the recorder last reported a newer step
        if self.recorder is not None:
            from rclpy.event_handler import SubscriptionEventCallbacks
            from rosgraph_msgs.msg import Clock as ClockMsg

            events = SubscriptionEventCallbacks(liveliness=self._on_recorder_liveliness)
            self.recorder_sub = node.create_subscription(
                ClockMsg,
                RECORDER_PROGRESS_TOPIC,
                self._on_recorder,
                qos_profile(1, LIVELINESS_LEASE),
                raw=True,
                event_callbacks=events,
            )
            self.subs.append(self.recorder_sub)
        self.expect_subs = int((sc.graph.pinning > 0).sum()) + (1 if self.record else 0)
        self.start_executor()
        self.values, self.rates = sc.leader.sample([k * self.dt for k in range(self.K + 1)])
        self.names = list(sc.joint_names)
        self._last_rx = time.monotonic()

    def _on_state(self, i):
        dt = self.dt

        def cb(data: bytes):
            k = step_of(stamp_of_cdr(data), dt)  # None (off the grid): not a follower's step
            if k is not None and k > self.progress[i]:
                self.progress[i] = k
                self._last_rx = time.monotonic()

        return cb

    def _on_recorder(self, data: bytes) -> None:
        k = step_of(stamp_of_cdr(data), self.dt)
        if self.recorder is not None and k is not None and k > self.recorder:
            self.recorder = k
            self._last_rx = self._recorder_rx = time.monotonic()

    def _on_recorder_liveliness(self, info) -> None:
        if self.recorder is None or info.alive_count > 0:
            return
        if liveliness_lapsed(info):
            self.give_up_recorder(f'no liveliness for {LIVELINESS_LEASE:g} s')
        else:  # unmatched alive: the recorder ended (or its participant was dropped)
            self.give_up_recorder('its progress writer is gone')

    def give_up_recorder(self, why: str) -> None:
        """Wait no longer for the recorder: the run goes on unrecorded."""
        self.node.get_logger().warning(
            f'the recorder is gone ({why}; its bag is flushed up to step {self.recorder}): '
            'the run goes on unrecorded'
        )
        self.recorder = None

    def recorder_behind(self, k: int) -> bool:
        """
        Tell whether publishing step k would put the team too far ahead of the recorder.

        Too far: more than recorder_lead steps ahead of the recorder's flushed step.
        """
        return self.recorder is not None and self.recorder < k - self.recorder_lead

    def _on_liveliness(self, i):
        def cb(info) -> None:
            self.gone[i] = liveliness_lapsed(info)

        return cb

    def publish(self, k: int) -> None:
        ns = stamp_ns(k, self.dt)
        if self.clock_pub is not None:
            c = self.Clock()
            set_stamp(c.clock, ns)
            self.clock_pub.publish(c)
        msg = self.JointState()
        set_stamp(msg.header.stamp, ns)
        msg.header.frame_id = 'leader'
        msg.name = self.names
        msg.position = self.values[k]
        msg.velocity = self.rates[k]
        self.pub.publish(msg)

    def wait_progress(self, k: int, what: str) -> None:
        """
        Until every follower has reported step >= k.

        Fail if none moves for ``timeout`` seconds, naming first the followers that are gone
        (liveliness lapsed), then those it waits for. A follower blocked by a dead in-neighbour is
        slow but alive; the dead one may well be ahead. Until every follower has reported once,
        the wait is still start-up (each ends its own start-up wait at its own moment), bounded
        by ``startup_timeout`` when that is longer.
        """
        self._last_rx = time.monotonic()
        pending = None  # since when the recorder has had states to flush beyond its last report
        while min(self.progress) < k or self.recorder_behind(k + self.window):
            self.spin()
            # before its first report the recorder may still be starting
            if self.recorder is None or not 0 <= self.recorder < min(self.progress):
                pending = None
            else:
                now = time.monotonic()
                pending = now if pending is None else pending
                if now - max(pending, self._recorder_rx) > RECORDER_SILENCE:
                    self.give_up_recorder(f'no newer flushed step for {RECORDER_SILENCE:g} s')
                    continue
            limit = wait_limit(self.timeout, self.startup_timeout, min(self.progress) < 0)
            if time.monotonic() - self._last_rx > limit:
                raise NodeFailure(
                    f'leader: no progress for {limit:g} s {what}: {self.stall_report(k)}'
                )

    def stall_report(self, k: int) -> str:
        gone = [
            f'follower_{i + 1} (last at step {p})'
            for i, p in enumerate(self.progress)
            if self.gone[i]
        ]
        slow = [
            f'follower_{i + 1} (at step {p})'
            for i, p in enumerate(self.progress)
            if p < k and not self.gone[i]
        ]
        if self.recorder_behind(k + self.window):
            slow.append(f'the recorder (flushed up to step {self.recorder})')
        parts = (
            [f'gone (no liveliness for {LIVELINESS_LEASE:g} s): {", ".join(gone)}'] if gone else []
        )
        return '; '.join(parts + ([f'waiting for {", ".join(slow)}'] if slow else []))

    def run(self) -> None:
        pubs = [(self.pub, self.expect_subs)] + (
            [(self.clock_pub, 1)] if self.clock_pub is not None and self.record else []
        )
        self.wait_matched(self.subs, pubs, self.startup_timeout, self.identity)
        if self.mode == LOCKSTEP:
            for k in range(self.K + 1):
                if min(self.progress) < k - self.window or self.recorder_behind(k):
                    self.wait_progress(k - self.window, f'before step {k}')
                if self.recorder is not None:
                    self.recorder_lag = max(self.recorder_lag, k - self.recorder)
                self.publish(k)
                if k % 64 == 0:
                    self.executor.spin_once(timeout_sec=0)  # keep up with the followers' progress
            self.wait_progress(self.K, 'at the end of the run')
        else:
            start = self.start_at
            if self.barrier:
                self.wait_progress(0, 'before the start')  # every follower's first state
                start = time.time() + START_LEAD
                c = self.Clock()
                set_stamp(c.clock, int(start * NS_PER_S))
                self.start_pub.publish(c)
            with control_loop_priority(self.realtime_priority, self.node.get_logger()):
                for k in range(self.K + 1):
                    while (now := time.time()) < (at := due(start, k, self.dt)):
                        self.spin(min(0.05, at - now))
                    self.publish(k)
        self.wait_acked((self.pub, self.clock_pub, self.start_pub))
        lag = ''
        if self.mode == LOCKSTEP and self.record:
            lag = (
                f"; the recorder's flushed step was at most {self.recorder_lag} steps "
                f'({self.recorder_lag * self.dt:.3f} s) behind (bound {self.recorder_lead})'
            )
        self.node.get_logger().info(f'done: {self.K + 1} reference samples' + lag)


main = Leader.main


if __name__ == '__main__':
    sys.exit(main())
