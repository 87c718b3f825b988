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
Several followers in one process, like composable nodes in one container.

  ros2 run multiagent_ptc follower_host --ros-args -p scenario:=paper.yaml -p agents:=1-3

``agents``: the followers this process hosts, numbers and ranges separated by commas (``1,2,5-8``)
or ``all``. Every other parameter is the follower's (nodes/follower.py) and applies to each hosted
follower (a global ``-p`` reaches every node of a process); ``agent_id`` is set per node, and the
checkpoint file, the log lines and the diagnostics stay per follower.

Each hosted follower is its own node (``follower_<i>``) with exactly its own subscriptions and
publishers, so the ROS graph, the topics and the bag are the same as with one process per follower,
and a lockstep run still equals the in-process simulation. They share one EventsExecutor, spun by
this process's loop: in lockstep every follower computes its next step as soon as its inputs are
there (cooperatively, in the order given: along a chain, one pass computes one step of each); in
realtime every hosted follower steps at each tick of the common clock. Messages between followers
of one process are still DDS messages (Fast DDS hands them over within the process). What a host
saves is a process per follower: the interpreter, rclpy, Pinocchio and numba are loaded once
(``benchmarks/scale_speed.py --hosts`` and ``benchmarks/lockstep_speed.py --hosts`` measure speed
and memory against one process per follower).

A failure of any hosted follower (no input within ``timeout``, divergence) stops the host with exit
code 1 naming it; a bad scenario, agent list or parameter, exit code 2; a realtime run in which a
hosted follower did not keep time, exit code 4 naming each such follower (after every follower's
last line).
"""

from __future__ import annotations

import sys
import time

from .common import (
    control_loop_priority,
    LateRun,
    peek_parameter,
    resolve_scenario,
    run_node,
    StopFlag,
)
from ..core.errors import ConfigError
from ..core.modes import LOCKSTEP

PROCESS_NAME = 'follower_host'


def parse_agents(text, agents: int) -> list[int]:
    """
    Return the 1-based follower numbers of an ``agents`` parameter.

    ``all``, ``1,2,5-8``, or a list.
    """
    if text is None or text == '':
        raise ConfigError(
            'agents', 'parameter is required: the followers to host, e.g. 1-3 or 1,4 or all'
        )
    if isinstance(text, (list, tuple)):
        parts = [str(x) for x in text]
    else:
        body = str(text).strip()
        if body == 'all':
            return list(range(1, agents + 1))
        parts = [p.strip() for p in body.strip('[]').split(',')]
    out = []
    for part in parts:
        lo, sep, hi = part.partition('-')
        try:
            a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise ConfigError(
                'agents', 'must be follower numbers and ranges such as 1,2,5-8 (or all)', text
            ) from None
        if not 1 <= a <= b <= agents:
            raise ConfigError(
                'agents',
                f"numbers must be in 1..{agents} (the scenario's followers), ranges low-high",
                text,
            )
        out += [i for i in range(a, b + 1) if i not in out]
    return out


class FollowerHost:
    """The followers of one process and the loop that steps them."""

    def __init__(self, stop: StopFlag, argv: list[str]):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.parameter import Parameter

        from .follower import Follower
        from ..core import scenario as scenario_mod

        self.stop = stop
        path = peek_parameter(argv, 'scenario')
        sc = scenario_mod.load(resolve_scenario('' if path is None else str(path)))
        ids = parse_agents(peek_parameter(argv, 'agents'), sc.agents)
        self.executor = EventsExecutor()
        self.followers = []
        for i in ids:
            node = rclpy.create_node(
                f'follower_{i}', parameter_overrides=[Parameter('agent_id', value=i)]
            )
            self.followers.append(Follower(stop, node=node, executor=self.executor))
        self.mode = self.followers[0].mode
        self.K = sc.steps
        self.dt = sc.simulation.dt

    def spin(self, timeout: float = 0.05) -> None:
        self.stop.check()
        self.executor.spin_once(timeout_sec=timeout)

    def run(self) -> None:
        for f in self.followers:
            f.prepare()
        (self.run_lockstep if self.mode == LOCKSTEP else self.run_realtime)()
        late = []  # every follower's last line and diagnostics go out, then the late ones fail
        for f in self.followers:
            try:
                f.finish()
            except LateRun as exc:
                late.append(str(exc))
        if late:
            raise LateRun('; '.join(late))

    def run_lockstep(self) -> None:
        for f in self.followers:
            f.lockstep_begin()
        active = list(self.followers)
        while active:
            progressed = False
            for f in active:
                while f.now < f.K and f.lockstep_ready():
                    f.lockstep_step()
                    progressed = True
            active = [f for f in active if f.now < f.K]
            if progressed:
                self.stop.check()
                self.executor.spin_once(timeout_sec=0)  # hand over what was just published
            elif active:
                self.spin()
                for f in active:
                    f.lockstep_check_timeout()

    def run_realtime(self) -> None:
        for f in self.followers:  # the leader's start barrier: each follower ready, then the start
            f.realtime_ready()
        for f in self.followers:
            if f.start_sub is not None:
                f.wait_for_start()
        first = self.followers[0]
        start = first.rt_start if first.rt_start is not None else time.time()
        for f in self.followers:
            if f.rt_start is None:
                f.rt_start = start  # one clock for the process
            f.realtime_begin()

        def coast(k: int, first: bool) -> None:
            for f in self.followers:
                if k >= f.start_step:
                    f.realtime_coast(k, first)

        def step(k: int) -> None:
            for f in self.followers:
                if k >= f.start_step:
                    f.realtime_step(k)

        from ..core.pacing import pace_realtime

        k0 = min(f.start_step for f in self.followers)
        log = first.node.get_logger()
        with control_loop_priority(first.realtime_priority, log):  # one thread steps them all
            pace_realtime(start, k0, self.K, self.dt, self.spin, coast, step)

    def close(self) -> None:
        for f in self.followers:  # each close arms the teardown deadline (common.Teardown) first
            f.close()
        self.executor.shutdown()


def main(argv: list[str] | None = None) -> int:
    return run_node(FollowerHost, PROCESS_NAME, argv)


if __name__ == '__main__':
    sys.exit(main())
