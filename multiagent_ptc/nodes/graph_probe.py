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
The ROS graph as a team's launcher or a test sees it: a probe node for ready checks (rclpy).

Kept apart from :mod:`multiagent_ptc.team.launcher`, which starts processes and loads no ROS
library.
"""

from __future__ import annotations

import os
import time

from ..core.stamps import NS_PER_S
from ..team.domain import DISCOVERY_RANGE


class GraphProbe:
    """
    An rclpy node of the launching process in the team's domain, to see the ROS graph.

    The launching process: a test, a launcher; the graph: ready and active checks.

    Discovery through localhost unicast peers takes up to ~3.5 s here (one announcement period)
    whichever side joins first, so the team under test must live longer than that.
    """

    def __init__(self, domain: int):
        self.domain = domain
        os.environ['ROS_DOMAIN_ID'] = str(self.domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGE
        import rclpy
        from rclpy.context import Context

        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node('graph_probe', context=self.context)
        self.seen: dict = {}  # (name, namespace) -> (subscribed, published): every look's union

    def node_names(self, namespace: str = '/') -> set[str]:
        """Return the names of the nodes in ``namespace``."""
        return {name for name, ns in self.node.get_node_names_and_namespaces() if ns == namespace}

    def wait_for_nodes(self, names, timeout: float = 30.0, namespace: str = '/') -> None:
        """Until every node is visible in ``namespace`` (ready)."""
        deadline = time.monotonic() + timeout
        while not set(names) <= self.node_names(namespace):
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f'nodes not visible after {timeout} s in domain {self.domain}, namespace '
                    f'{namespace}: {sorted(set(names) - self.node_names(namespace))}'
                )
            time.sleep(0.05)

    def wait_for_stamp(self, topic: str, seconds: float, timeout: float) -> None:
        """
        Until a JointState on ``topic`` carries a header stamp >= ``seconds``.

        Transient local, as the run's topics: a writer that published its state before this
        subscription matched, and then waits (for its inputs), still hands over what it sent.
        """
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        from .common import qos_profile

        seen = []
        sub = self.node.create_subscription(
            JointState,
            topic,
            lambda m: seen.append(m.header.stamp.sec + m.header.stamp.nanosec / NS_PER_S),
            qos_profile(10),
        )
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + timeout
        try:
            while not seen or max(seen) < seconds:
                if time.monotonic() > deadline:
                    raise TimeoutError(
                        f'no message on {topic} with stamp >= {seconds} s after {timeout} s '
                        f'(newest: {max(seen) if seen else "none"})'
                    )
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.remove_node(self.node)
            executor.shutdown()
            self.node.destroy_subscription(sub)

    def subscriptions(self, node: str, namespace: str = '/') -> set[str]:
        """Topics ``node`` subscribes to; none while it is not (or no longer) in the graph."""
        return self._endpoints(self.node.get_subscriber_names_and_types_by_node, node, namespace)

    def publications(self, node: str, namespace: str = '/') -> set[str]:
        """Topics ``node`` publishes; none while it is not (or no longer) in the graph."""
        return self._endpoints(self.node.get_publisher_names_and_types_by_node, node, namespace)

    def observe(self, nodes, whole, timeout: float = 30.0) -> dict:
        """
        Each node's topics as seen over time, until ``whole(graph)`` holds or ``timeout`` passes.

        ``nodes``: (name, namespace) pairs; the result maps each pair to (subscribed, published)
        topics, the union of every look (of this call and the probe's earlier ones). A node's
        endpoints reach the probe a little after its name, later on a loaded machine, and a short
        run can end while the probe still looks: the union keeps what a node showed while it
        lived, and any topic it should not have.
        """
        graph = {key: self.seen.setdefault(key, (set(), set())) for key in nodes}
        deadline = time.monotonic() + timeout
        while True:
            for (name, ns), (subs, pubs) in graph.items():
                subs |= self.subscriptions(name, ns)
                pubs |= self.publications(name, ns)
            if whole(graph) or time.monotonic() > deadline:
                return graph
            time.sleep(0.1)

    @staticmethod
    def _endpoints(query, node: str, namespace: str) -> set[str]:
        from rclpy.node import NodeNameNonExistentError

        try:
            return {t for t, _ in query(node, namespace)}
        except NodeNameNonExistentError:  # not yet discovered, or already gone
            return set()

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
