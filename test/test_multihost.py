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
Many hosts.

The paper team with every node in its own network namespace, so that DDS really crosses a network
(veth pairs on a private bridge, see multiagent_ptc/team/netns.py), with each discovery mode:
multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), static peers without multicast (ROS_STATIC_PEERS)
and the Fast DDS discovery server without multicast (ROS_DISCOVERY_SERVER).

Nothing leaves this machine: the namespaces have no route off it and no link to the machine's own
network namespace. Where namespaces cannot be created (not root, no CAP_NET_ADMIN, no ``ip``, no
veth/bridge support) every test here skips and says why.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from conftest import child_env, PAPER, REPO
from launching import Team
from multiagent_ptc.bag import read_bag
from multiagent_ptc.team import netns
import pytest
import yaml

SERVER_PORT = 11811
HORIZON = 2.0  # simulated seconds, lockstep (dt 1 ms: 2000 steps)

pytestmark = pytest.mark.slow  # root, network namespaces and ROS node processes

# per variant: can the links carry multicast, is there a discovery server (environments:
# discovery_env)
VARIANTS = {
    'multicast': {'multicast': True, 'server': False},
    'static_peers': {'multicast': False, 'server': False},
    'discovery_server': {'multicast': False, 'server': True},
}


def short_scenario(tmp_path, horizon: float) -> str:
    with open(PAPER, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = horizon
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def discovery_env(variant: str, net: netns.PrivateNet, server_host: int | None, node: str) -> dict:
    if (
        variant == 'multicast'
    ):  # ROS's default discovery; the bridge is the only network the hosts have
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    if (
        variant == 'static_peers'
    ):  # localhost-only automatic discovery plus the listed peers (unicast)
        return {
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_STATIC_PEERS': ';'.join(net.addresses),
        }
    env = {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'ROS_DISCOVERY_SERVER': f'{net.addresses[server_host]}:{SERVER_PORT}',
    }
    if node == 'recorder':
        # the recorder subscribes to a topic once it sees its publishers in the ROS graph; a plain
        # client of the discovery server only hears of topics it has endpoints on, a super client
        # of all
        env['ROS_SUPER_CLIENT'] = 'TRUE'
    return env


class NamespacedTeam(Team):
    """The leader in host 0, follower i in host i, the recorder in host N+1 of a PrivateNet."""

    def __init__(self, scenario: str, workdir: str, net: netns.PrivateNet, env_of, **kw):
        super().__init__(scenario, workdir, **kw)
        self.net = net
        self.env_of = env_of
        n = self.sc.agents
        self.host_of = {
            'leader': 0,
            **{f'follower_{i}': i for i in range(1, n + 1)},
            'recorder': n + 1,
        }

    def node_env(self, name: str) -> dict:
        env = child_env(ROS_DOMAIN_ID=self.domain)
        for var in (
            'ROS_STATIC_PEERS',
            'ROS_DISCOVERY_SERVER',
            'ROS_SUPER_CLIENT',
            'FASTRTPS_DEFAULT_PROFILES_FILE',
            'FASTDDS_DEFAULT_PROFILES_FILE',
        ):
            env.pop(var, None)  # only what the variant sets
        env.update(self.env_of(name))
        return env

    def wrap(self, name: str, argv: list[str], env: dict) -> list[str]:
        return self.net.exec_argv(self.host_of[name], argv, env)


def host_state() -> dict:
    """Return the machine's own interfaces, addresses and routes (must not change)."""

    def ip(*a):
        return subprocess.run(['ip', *a], capture_output=True, text=True, timeout=30).stdout

    links = sorted(ln['ifname'] for ln in json.loads(ip('-j', 'link', 'show')))
    return {
        'links': links,
        'addr': ip('-4', '-o', 'addr', 'show'),
        'routes': ip('route', 'show', 'table', 'all'),
    }


def namespace_of(pid: int) -> str | None:
    try:
        return os.readlink(f'/proc/{pid}/ns/net')
    except OSError:
        return None


@pytest.fixture(scope='module', params=list(VARIANTS))
def multihost(request, tmp_path_factory):
    """One lockstep run of the paper team across namespaces for each discovery variant."""
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)
    variant = request.param
    spec = VARIANTS[variant]
    tmp = tmp_path_factory.mktemp(f'multihost_{variant}')
    scenario = short_scenario(tmp, HORIZON)
    from multiagent_ptc.core import scenario as scenario_mod

    n = scenario_mod.load(scenario).agents
    before = host_state()
    hosts = n + 2 + (1 if spec['server'] else 0)  # leader, followers, recorder (, server)
    net = netns.PrivateNet(hosts, multicast=spec['multicast'])
    request.addfinalizer(
        net.close
    )  # also after a failure: kills what still runs there, deletes all
    server_host = n + 2 if spec['server'] else None
    server = None
    if spec['server']:
        server_log = open(tmp / 'discovery_server.log', 'wb')
        server = subprocess.Popen(
            net.exec_argv(
                server_host,
                [
                    os.path.join(REPO, 'scripts', 'discovery_server.sh'),
                    '-i',
                    '0',
                    '-l',
                    net.addresses[server_host],
                    '-p',
                    str(SERVER_PORT),
                ],
                child_env(),
            ),
            cwd=REPO,
            stdout=server_log,
            stderr=subprocess.STDOUT,
        )
    team = NamespacedTeam(
        scenario, str(tmp), net, lambda node: discovery_env(variant, net, server_host, node)
    )
    t0 = time.monotonic()
    team.start()
    # each node runs in its own namespace (read while they run; the run takes several seconds)
    spaces = {}
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(spaces) < len(team.procs):
        for name, proc in team.procs.items():
            ns = namespace_of(proc.pid)
            if ns is not None and proc.poll() is None and ns != namespace_of(os.getpid()):
                spaces[name] = ns
        time.sleep(0.05)
    codes = team.wait(timeout=150)
    elapsed = time.monotonic() - t0
    if server is not None:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    counters = {name: net.counters(k) for name, k in team.host_of.items()}
    yield {
        'variant': variant,
        'team': team,
        'net': net,
        'codes': codes,
        'counters': counters,
        'spaces': spaces,
        'before': before,
        'elapsed': elapsed,
    }


def test_every_node_ran_in_its_own_namespace_and_exited_0(multihost):
    team, codes = multihost['team'], multihost['codes']
    for name in team.procs:
        assert codes.get(name) == 0, (
            f'{multihost["variant"]}: {name} exited {codes.get(name)}:\n{team.log(name)[-2000:]}'
        )
    spaces = multihost['spaces']
    assert set(spaces) == set(team.procs), spaces
    assert len(set(spaces.values())) == len(spaces), (
        spaces
    )  # one namespace each, none the machine's


def test_the_bag_is_complete_and_the_run_equals_the_in_process_simulation(multihost):
    from launching import assert_equals_simulation

    assert_equals_simulation(multihost['team'])


def test_the_samples_crossed_the_bridge(multihost):
    """
    Every sample a node received came over its veth, not through shared memory.

    The bytes the bridge delivered to each host are at least the serialized payloads (as recorded)
    of the topics its node subscribes to, and the bytes each host sent at least those of what its
    node publishes.
    """
    team, counters = multihost['team'], multihost['counters']
    size: dict[str, int] = {}
    for topic, _, _, data in read_bag(team.bag):
        size[topic] = size.get(topic, 0) + len(data)
    g = team.sc.graph
    N = team.sc.agents
    states = [f'/follower_{i}/joint_states' for i in range(1, N + 1)]
    hears = {'recorder': list(size), 'leader': states}
    says = {'recorder': [], 'leader': ['/leader/reference', '/clock']}
    for i in range(N):
        hears[f'follower_{i + 1}'] = [states[j] for j in g.in_neighbours[i]] + (
            ['/leader/reference'] if g.pinning[i] > 0 else []
        )
        says[f'follower_{i + 1}'] = [
            f'/follower_{i + 1}/{t}' for t in ('joint_states', 'tau', 'diagnostics')
        ]
    for name in team.procs:
        got, sent = counters[name]['tx_bytes'], counters[name]['rx_bytes']
        need_in = sum(size[t] for t in hears[name])
        need_out = sum(size[t] for t in says[name])
        assert need_in > 0 and need_out > 0 or name == 'recorder'
        assert got >= need_in, (
            f'{name}: {got} bytes delivered over its link < {need_in} bytes of its inputs'
        )
        assert sent >= need_out, (
            f'{name}: {sent} bytes sent over its link < {need_out} bytes it published'
        )


def test_the_hosts_have_no_way_off_the_machine_and_the_machine_is_untouched(multihost):
    net = multihost['net']
    for k in range(net.n):
        assert net.links(k) == ['lo', 'eth0']
        routes = net.routes(k)
        assert not [r for r in routes if r.startswith('default')], routes
        subnet = f'10.231.{net.subnet}.'
        for r in routes:  # only the private subnet, loopback, link-local/multicast on eth0
            dest = (
                r.split()[1]
                if r.split()[0] in ('local', 'broadcast', 'multicast', 'unicast')
                else r.split()[0]
            )
            assert dest.startswith((subnet, '127.', '224.0.0.0/4', 'fe80::', 'ff00::', '::1')), r
    assert host_state() == multihost['before']


def test_multicast_is_possible_only_where_the_variant_allows_it(multihost):
    """
    The variants without multicast really have none.

    A datagram to the DDS discovery group (239.255.0.1) cannot even be sent from their hosts; with
    multicast one host's reaches another.
    """
    net = multihost['net']
    code = (
        'import socket, sys\n'
        's = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n'
        "try:\n    s.sendto(b'x', ('239.255.0.1', 7399)); print('sent')\n"
        "except OSError as e:\n    print('refused', e.errno)\n"
    )
    env = {'PATH': os.environ.get('PATH', '/usr/bin:/bin')}
    res = subprocess.run(
        net.exec_argv(1, [sys.executable, '-I', '-S', '-c', code], env),
        capture_output=True,
        text=True,
        timeout=30,
    )
    if multihost['variant'] == 'multicast':
        assert res.stdout.strip() == 'sent', res.stderr
    else:
        assert res.stdout.strip().startswith('refused'), (res.stdout, res.stderr)


def test_leftovers_of_a_crashed_run_are_cleaned_up():
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)
    # a namespace named as by a process that no longer exists (a pytest killed mid-test)
    dead = subprocess.Popen(['true'])
    dead.wait()
    name = f'{netns.PREFIX}-{dead.pid}-0-h0'
    subprocess.run(['ip', 'netns', 'add', name], check=True, timeout=30)
    try:
        assert name in netns.list_namespaces()
        assert name in netns.clean_leftovers()
        assert name not in netns.list_namespaces()
    finally:
        subprocess.run(['ip', 'netns', 'delete', name], capture_output=True, timeout=30)


def test_close_kills_what_still_runs_and_deletes_every_namespace():
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)
    net = netns.PrivateNet(2)
    names = [net.hub, *net.hosts]
    proc = subprocess.Popen(
        net.exec_argv(0, ['sleep', '300'], {'PATH': os.environ.get('PATH', '/usr/bin:/bin')})
    )
    time.sleep(0.5)
    net.close()
    assert proc.wait(timeout=10) == -signal.SIGKILL
    assert not set(names) & set(netns.list_namespaces())


def test_launch_team_keeps_a_discovery_range_already_set(tmp_path):
    """
    scripts/launch_team.sh sets LOCALHOST only when ROS_AUTOMATIC_DISCOVERY_RANGE is unset.

    With SUBNET set it runs the team with SUBNET (here inside one private namespace, so still
    sealed).
    """
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)
    from launching import fresh_domain

    scenario = short_scenario(tmp_path, 0.5)
    with netns.PrivateNet(1) as net:
        env = child_env(
            ROS_DOMAIN_ID=fresh_domain(),
            ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
            VIRTUAL_ENV=os.path.dirname(os.path.dirname(sys.executable)),
        )
        res = subprocess.run(
            net.exec_argv(
                0,
                [
                    os.path.join(REPO, 'scripts', 'launch_team.sh'),
                    scenario,
                    '--no-analyze',
                    '--bags',
                    str(tmp_path / 'bags'),
                    '--name',
                    'run',
                ],
                env,
            ),
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=150,
        )
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        assert 'discovery SUBNET' in res.stdout and 'all 5 nodes exited 0' in res.stdout
