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
Test conveniences over the package's team launcher (:mod:`multiagent_ptc.team`).

:class:`Team` starts the recorder, one follower per agent and the leader as separate processes
(`python -m multiagent_ptc.nodes.<node>`), each in the test's own ROS domain with localhost-only
discovery, logging to ``<workdir>/<name>.log``; :class:`GraphProbe` sees the ROS graph while it
runs (ready and active checks); the bag and the exit codes stay for the post-shutdown checks.
"""

from __future__ import annotations

import time

from multiagent_ptc.nodes.graph_probe import GraphProbe
from multiagent_ptc.team import fresh_domain, Team as _Team
from multiagent_ptc.team.checks import assert_equals_simulation
from multiagent_ptc.team.launcher import POLL

#: every Team the tests made, in order (conftest stops what a test left running)
CREATED: list = []


class Team(_Team):
    """The package's launcher, remembered so that a failed test leaves no node running."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        CREATED.append(self)


__all__ = [
    'GraphProbe',
    'Team',
    'assert_equals_simulation',
    'assert_follower_topics_are_the_graph',
    'fresh_domain',
    'team_graphs',
    'wait_until',
]


def wait_until(observe, timeout: float, hopeless=lambda: None):
    """
    Return the first true value of ``observe()``, looked at every POLL seconds.

    AssertionError after ``timeout`` seconds, or as soon as ``hopeless()`` returns a message (what
    ended, so that the condition can no longer come).
    """
    deadline = time.monotonic() + timeout
    while not (seen := observe()):
        why = hopeless()
        assert why is None, why
        assert time.monotonic() < deadline, f'not seen within {timeout:g} s'
        time.sleep(POLL)
    return seen


def assert_follower_topics_are_the_graph(team: 'Team', graph: dict) -> None:
    """
    ``graph``: {node: (subscribed topics, published topics)} probed while ``team`` ran.

    Each follower subscribes to exactly its in-neighbours' states (and the leader's reference if
    pinned) and publishes its own state, tau and diagnostics, under the team's namespace.
    """
    from multiagent_ptc.nodes.common import in_namespace

    g = team.sc.graph
    ns = team.namespace
    for i in range(g.size):
        subs, pubs = graph[f'follower_{i + 1}']
        expected = {in_namespace(f'follower_{j + 1}/joint_states', ns) for j in g.in_neighbours[i]}
        if g.pinning[i] > 0:
            expected.add(in_namespace('leader/reference', ns))
        assert {t for t in subs if not t.startswith('/parameter_events')} == expected, (
            i,
            subs,
            expected,
        )
        assert {
            in_namespace(f'follower_{i + 1}/{t}', ns)
            for t in ('joint_states', 'tau', 'diagnostics')
        } <= pubs


def assert_leader_topics_are_the_team(team: 'Team', graph: dict) -> None:
    """
    ``graph`` as in :func:`assert_follower_topics_are_the_graph`.

    The leader publishes the reference and the clock and hears every follower's state, under the
    team's namespace.
    """
    from multiagent_ptc.nodes.common import CLOCK_TOPIC, in_namespace, LEADER_TOPIC, state_topic

    ns = team.namespace
    subs, pubs = graph['leader']
    assert {in_namespace(LEADER_TOPIC, ns), in_namespace(CLOCK_TOPIC, ns)} <= pubs, pubs
    states = {t for t in subs if t.endswith('/joint_states')}
    assert states == {
        in_namespace(state_topic(i), ns) for i in range(1, team.sc.agents + 1)
    }, subs


def team_graphs(probe: GraphProbe, *teams: 'Team', timeout: float = 30.0) -> list[dict]:
    """
    Each team's graph, {node: (subscribed, published)}, seen by ``probe`` while the teams run.

    It looks again until every team's graph is whole (every follower's topics as the scenario's
    graph says) or ``timeout`` passes, and returns what it saw: the assertions are the caller's.
    """
    keys = [(n, t.namespace) for t in teams for n in t.node_names()]

    def split(seen):
        return [{n: seen[n, t.namespace] for n in t.node_names()} for t in teams]

    def whole(seen):
        try:
            for team, graph in zip(teams, split(seen)):
                assert_follower_topics_are_the_graph(team, graph)
                leader = team.procs.get('leader')  # started last (Team.start_ready)
                if leader is not None and leader.poll() is None:  # an ended one is not found
                    assert_leader_topics_are_the_team(team, graph)
        except AssertionError:
            return False
        return True

    return split(probe.observe(keys, whole, timeout))
