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
IdentityCheck's decisions with a stand-in node and clock (the real processes: test_namespaces.py).

A lone writer settles only after the node's peers have matched, for at least SETTLE seconds and at
least as long again as the peers took; a second writer listed later is caught by recheck().
"""

from types import SimpleNamespace

from multiagent_ptc.nodes import common
from multiagent_ptc.nodes.common import IdentityCheck, IdentityClash
import pytest


class FakeNode:
    """The graph calls IdentityCheck makes, answered from a list of writers."""

    def __init__(self):
        self.writers = []  # (namespace, name) of every publisher the graph lists

    def get_publishers_info_by_topic(self, topic):
        return [
            SimpleNamespace(node_namespace=ns, node_name=name, topic_type='x/msg/Y')
            for ns, name in self.writers
        ]

    def get_namespace(self):
        return '/'

    def get_name(self):
        return 'follower_1'

    @property
    def context(self):
        return SimpleNamespace(get_domain_id=lambda: 7)


@pytest.fixture
def clock(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(common.time, 'monotonic', lambda: now[0])
    return now


def make_check():
    node = FakeNode()
    node.writers = [('/', 'follower_1')]  # this node's own writer
    pub = SimpleNamespace(topic_name='/follower_1/joint_states')
    return node, IdentityCheck(node, pub, 'follower_1', lease=None)


def test_a_lone_writer_settles_settle_seconds_after_quick_peers(clock):
    _, check = make_check()
    assert not check.look(None, peers_ready=True)
    clock[0] += IdentityCheck.SETTLE - 0.01
    assert not check.look(None, peers_ready=True)
    clock[0] += 0.02
    assert check.look(None, peers_ready=True)


def test_slow_peers_lengthen_the_watch_by_as_long_again(clock):
    _, check = make_check()
    assert not check.look(None, peers_ready=False)
    clock[0] += 4.0  # the peers took 4 s to match: discovery is slow here
    assert not check.look(None, peers_ready=True)
    clock[0] += 3.9
    assert not check.look(None, peers_ready=True)  # 1 s would have settled; 4 s is the rule
    clock[0] += 0.2
    assert check.look(None, peers_ready=True)


def test_never_settled_while_peers_are_missing(clock):
    _, check = make_check()
    for _ in range(5):
        assert not check.look(None, peers_ready=False)
        clock[0] += 10.0


def test_another_writer_without_a_lease_is_a_clash_naming_it(clock):
    node, check = make_check()
    node.writers.append(('/', 'follower_1'))
    with pytest.raises(IdentityClash) as err:
        check.look(None, peers_ready=True)
    text = str(err.value)
    assert 'already published by /follower_1' in text and 'ROS domain 7' in text, text
    assert 'ROS_DOMAIN_ID' in text and '--namespace' in text, text


def test_recheck_catches_a_writer_discovered_after_settling(clock):
    node, check = make_check()
    check.look(None, peers_ready=True)
    clock[0] += 2 * IdentityCheck.SETTLE
    assert check.look(None, peers_ready=True)
    check.recheck(None, 0)  # still alone: nothing raised
    node.writers.append(('/', 'follower_1'))
    with pytest.raises(IdentityClash):
        check.recheck(None, 0)


def test_recheck_with_a_lease_counts_a_writer_alive_or_ahead_of_this_one(clock):
    node, _ = make_check()
    pub = SimpleNamespace(topic_name='/follower_1/joint_states')
    check = IdentityCheck(node, pub, 'follower_1', lease=0.5)
    check.probe = object()  # the probe subscription exists: its callbacks set what follows
    node.writers.append(('/', 'follower_1'))
    check.alive_writers, check.newest = 1, 5_000_000
    check.recheck(None, 5_000_000)  # one live writer (this one), no stamp newer than its own
    check.newest = 5_000_001  # a sample stamped after this node's newest: a running twin
    with pytest.raises(IdentityClash):
        check.recheck(None, 5_000_000)
    check.newest, check.alive_writers = 0, 2  # or liveliness counts two writers
    with pytest.raises(IdentityClash):
        check.recheck(None, 5_000_000)
