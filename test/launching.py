"""launch_testing-style helpers: start a team's real node processes, watch them, stop them.

A :class:`Team` starts the recorder, one follower per agent and the leader as separate processes
(`python -m multiagent_ptc.nodes.<node>`), each in the test's own ROS domain with localhost-only
discovery; waits until every node is visible in the ROS graph (ready); lets tests inspect the graph
while it runs (active checks); then stops it and keeps the exit codes, logs and the bag (post-shutdown
checks).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

from conftest import REPO, child_env


_used: set[int] = set()


def fresh_domain() -> int:
    """A ROS domain for one team, different from the session's and from earlier teams of this run.

    Only 1..101 and 215..232: the ports of domains 102..214 fall in Linux's ephemeral port range,
    where discovery can fail (seen here with domains 120..230)."""
    rng = random.Random(os.getpid() * 1000 + time.time_ns() % 1000)
    taken = _used | {int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)}
    choices = [d for d in list(range(1, 102)) + list(range(215, 233)) if d not in taken]
    d = rng.choice(choices)
    _used.add(d)
    return d


class Team:
    def __init__(self, scenario: str, workdir: str, mode: str = "lockstep", record: bool = True,
                 domain: int | None = None, params: dict | None = None, hosts: list[list[int]] | None = None):
        """``hosts``: run the followers in follower_host processes, one per group of follower numbers
        (``host_<g>``, g = 1, 2, ...), instead of one process each."""
        self.scenario = scenario
        self.workdir = workdir
        self.mode = mode
        self.record = record
        self.domain = domain or fresh_domain()
        self.params = dict(params or {})
        self.bag = os.path.join(workdir, "bag")
        self.hosts = hosts
        self.procs: dict[str, subprocess.Popen] = {}
        self.codes: dict[str, int] = {}
        from multiagent_ptc.core import scenario as scenario_mod

        self.sc = scenario_mod.load(scenario)

    def env(self) -> dict:
        return child_env(ROS_DOMAIN_ID=self.domain)

    def _args(self, extra: dict) -> list[str]:
        p = {"scenario": self.scenario, "mode": self.mode, "record": "true" if self.record else "false", **self.params, **extra}
        out = ["--ros-args"]
        for k, v in p.items():
            out += ["-p", f"{k}:={v}"]
        return out

    def start_node(self, name: str, module: str, extra: dict | None = None) -> subprocess.Popen:
        log = open(os.path.join(self.workdir, f"{name}.log"), "wb")
        proc = subprocess.Popen([sys.executable, "-m", f"multiagent_ptc.nodes.{module}", *self._args(extra or {})],
                                cwd=REPO, env=self.env(), stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def start(self) -> "Team":
        if self.record:
            self.start_node("recorder", "recorder", {"bag": self.bag})
        if self.hosts:
            for g, group in enumerate(self.hosts, 1):
                self.start_node(f"host_{g}", "host", {"agents": ",".join(map(str, group))})
        else:
            for i in range(1, self.sc.agents + 1):
                self.start_node(f"follower_{i}", "follower", {"agent_id": i})
        self.start_node("leader", "leader")
        return self

    def node_names(self) -> list[str]:
        """The ROS node names of the team (a host's followers are nodes follower_<i>)."""
        if not self.hosts:
            return list(self.procs)
        return [n for n in self.procs if not n.startswith("host_")] + [f"follower_{i}" for g in self.hosts for i in g]

    def start_ready(self, inspect=None, timeout: float = 60.0):
        """Start the team and wait until every node is visible in the ROS graph (ready).

        ``inspect(probe)`` runs while the team runs and the probe is open (active checks); its
        result is returned.
        """
        self.start()
        probe = GraphProbe(self.domain)
        try:
            probe.wait_for_nodes(self.node_names(), timeout=timeout)
            return inspect(probe) if inspect is not None else None
        finally:
            probe.close()

    def start_stepping(self, sim_time: float = 0.2, timeout: float = 120.0) -> None:
        """Start the team and wait until it runs: every follower has published a state of simulated
        time >= ``sim_time`` (discovery and matching are over; on a loaded machine that takes a while)."""
        self.start()
        probe = GraphProbe(self.domain)
        try:
            for i in range(1, self.sc.agents + 1):
                probe.wait_for_stamp(f"/follower_{i}/joint_states", sim_time, timeout)
        finally:
            probe.close()

    def log(self, name: str) -> str:
        with open(os.path.join(self.workdir, f"{name}.log"), encoding="utf-8", errors="replace") as f:
            return f.read()

    def wait(self, timeout: float) -> dict[str, int]:
        """Wait for every process to exit by itself; kill the rest after ``timeout``; return exit codes."""
        deadline = time.monotonic() + timeout
        for name, proc in self.procs.items():
            try:
                self.codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        hung = [n for n in self.procs if n not in self.codes]
        if hung:
            self.stop()
        return self.codes

    def stop(self, sig=signal.SIGINT, grace: float = 15.0) -> dict[str, int]:
        """SIGINT every live process, wait, then SIGKILL what still hangs (exit code -9 recorded)."""
        for name, proc in self.procs.items():
            if proc.poll() is None:
                proc.send_signal(sig)
        deadline = time.monotonic() + grace
        for name, proc in self.procs.items():
            try:
                self.codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                self.codes[name] = proc.wait()
        return self.codes


def assert_equals_simulation(team: "Team") -> None:
    """The recorded lockstep run of ``team`` equals the in-process simulation of its scenario to 1e-9:
    states, reference, events, tau (held and applied) and every theta_hat sample of the diagnostics."""
    import numpy as np

    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.recorded_run import load_run

    ref = simulate(team.sc)
    run = load_run(team.bag)
    assert run.complete
    assert run.q.shape == ref.q.shape and len(run.times) == team.sc.steps + 1
    np.testing.assert_allclose(run.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.dq, ref.dq, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.yd, ref.yd, rtol=0, atol=1e-12)
    assert np.array_equal(run.events, ref.events)
    np.testing.assert_allclose(run.tau, ref.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.applied, ref.applied, rtol=0, atol=1e-9)
    for i, samples in enumerate(run.theta_samples):
        assert samples
        for step, value in samples:
            assert abs(value - ref.theta[step, i]) <= 1e-9


def assert_follower_topics_are_the_graph(team: "Team", graph: dict) -> None:
    """``graph``: {node: (subscribed topics, published topics)} probed while ``team`` ran. Each follower
    subscribes to exactly its in-neighbours' states (and the leader's reference if pinned) and
    publishes its own state, tau and diagnostics."""
    g = team.sc.graph
    for i in range(g.size):
        subs, pubs = graph[f"follower_{i + 1}"]
        expected = {f"/follower_{j + 1}/joint_states" for j in g.in_neighbours[i]}
        if g.pinning[i] > 0:
            expected.add("/leader/reference")
        assert {t for t in subs if not t.startswith("/parameter_events")} == expected
        assert {f"/follower_{i + 1}/joint_states", f"/follower_{i + 1}/tau", f"/follower_{i + 1}/diagnostics"} <= pubs


class GraphProbe:
    """An rclpy node of the test process, in the team's domain, to see the ROS graph (active checks).

    Discovery through localhost unicast peers takes up to ~3.5 s here (one announcement period)
    whichever side joins first, so the team under test must live longer than that.
    """

    def __init__(self, domain: int):
        self.domain = domain
        os.environ["ROS_DOMAIN_ID"] = str(self.domain)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        from rclpy.context import Context

        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node("graph_probe", context=self.context)

    def node_names(self) -> set[str]:
        return set(self.node.get_node_names())

    def wait_for_nodes(self, names, timeout: float = 30.0) -> None:
        """Until every node is visible (ready)."""
        deadline = time.monotonic() + timeout
        while not set(names) <= self.node_names():
            if time.monotonic() > deadline:
                raise TimeoutError(f"nodes not visible after {timeout} s in domain {self.domain}: "
                                   f"{sorted(set(names) - self.node_names())}")
            time.sleep(0.05)

    def wait_for_stamp(self, topic: str, seconds: float, timeout: float) -> None:
        """Until a JointState on ``topic`` carries a header stamp >= ``seconds``."""
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        seen = []
        sub = self.node.create_subscription(
            JointState, topic, lambda m: seen.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec), 10)
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + timeout
        try:
            while not seen or max(seen) < seconds:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no message on {topic} with stamp >= {seconds} s after {timeout} s "
                                       f"(newest: {max(seen) if seen else 'none'})")
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.remove_node(self.node)
            executor.shutdown()
            self.node.destroy_subscription(sub)

    def subscriptions(self, node: str) -> set[str]:
        return {t for t, _ in self.node.get_subscriber_names_and_types_by_node(node, "/")}

    def publications(self, node: str) -> set[str]:
        return {t for t, _ in self.node.get_publisher_names_and_types_by_node(node, "/")}

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
