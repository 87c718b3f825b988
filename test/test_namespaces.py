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
Namespaced teams and refused duplicate identities.

Every topic name is relative, resolved against the node's namespace: with none the names are the
absolute ones users know (/leader/reference, ...); ``Team(namespace=NS)`` / ``team --namespace NS``
starts every node (a follower_host's nodes too) under NS, so two teams share a ROS domain. A node
whose role's topic already has another live publisher in its domain and namespace (a second
follower_i, a second team) refuses to start: one line, exit code 2, the running team untouched.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from conftest import child_env, PAPER
from launching import (
    assert_equals_simulation,
    assert_follower_topics_are_the_graph,
    assert_leader_topics_are_the_team,
    fresh_domain,
    Team,
    team_graphs,
)
from multiagent_ptc.team.launcher import wait_stepping
import pytest
import yaml

STEPPED = 1.0  # simulated seconds each of the two namespaced teams runs before its stop


def short_scenario(tmp_path, horizon: float, name: str = 'scenario.yaml') -> str:
    with open(PAPER, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = horizon
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


# --- names, without processes --------------------------------------------------------------------


def test_topic_names_are_relative_and_unchanged_without_a_namespace():
    from multiagent_ptc.nodes import common

    names = [
        common.LEADER_TOPIC,
        common.CLOCK_TOPIC,
        common.state_topic(3),
        common.tau_topic(3),
        common.diagnostics_topic(3),
    ]
    assert not any(n.startswith('/') for n in names)
    assert [common.in_namespace(n) for n in names] == [
        '/leader/reference',
        '/clock',
        '/follower_3/joint_states',
        '/follower_3/tau',
        '/follower_3/diagnostics',
    ]
    assert common.in_namespace(common.LEADER_TOPIC, '/team_a') == '/team_a/leader/reference'


@pytest.mark.parametrize('namespace', [None, '/team_a', '/lab/arm_2'])
def test_in_namespace_is_how_rclpy_resolves_the_names(namespace):
    from multiagent_ptc.nodes import common
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain())
    try:
        node = rclpy.create_node('names', namespace=namespace or '', context=context)
        for name in (
            common.LEADER_TOPIC,
            common.CLOCK_TOPIC,
            common.state_topic(1),
            common.tau_topic(2),
            common.diagnostics_topic(12),
        ):
            assert node.resolve_topic_name(name) == common.in_namespace(name, node.get_namespace())
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_check_namespace():
    from multiagent_ptc.core.errors import ConfigError
    from multiagent_ptc.nodes.common import check_namespace

    assert check_namespace(None) == check_namespace('') == check_namespace('/') == '/'
    assert check_namespace('team_a') == check_namespace('/team_a') == '/team_a'
    assert check_namespace('/lab/arm_2') == '/lab/arm_2'
    # every name under it fits rmw's bound: /NS/follower_<N>/set_parameters_atomically the longest
    from multiagent_ptc.nodes.common import LONGEST_NODE_NAME, NAME_MAX

    room = NAME_MAX - len(f'/follower_12/{LONGEST_NODE_NAME}')
    assert check_namespace('/' + 'n' * (room - 1), agents=12) == '/' + 'n' * (room - 1)
    with pytest.raises(ConfigError, match=f'at most {room} characters'):
        check_namespace('/' + 'n' * room, agents=12)
    for bad in ('1team', '/team a', '/team_a/', '//x', 'a-b', '/x/~'):
        with pytest.raises(ConfigError, match='namespace'):
            check_namespace(bad)


def test_team_puts_every_node_in_the_namespace(tmp_path):
    team = Team(
        short_scenario(tmp_path, 0.5), str(tmp_path), namespace='team_a', hosts=[[1, 2], [3]]
    )
    for module, extra in (
        ('leader', {}),
        ('recorder', {'bag': 'b'}),
        ('host', {'agents': '1-2'}),
        ('follower', {'agent_id': 3}),
    ):
        argv = team.command(module, extra)
        i = argv.index('--ros-args')
        assert argv[i + 1:i + 3] == ['-r', '__ns:=/team_a'], argv  # fmt: skip
    assert '__ns:=' not in ' '.join(
        Team(short_scenario(tmp_path, 0.5), str(tmp_path)).command('leader', {})
    )


def test_team_command_refuses_a_bad_namespace_with_one_line(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.team',
            PAPER,
            '--namespace',
            '9lives',
            '--bags',
            str(tmp_path),
        ],
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and '--namespace' in lines[0], res.stderr


# --- two teams in one domain ---------------------------------------------------------------------


@pytest.mark.slow
def test_two_namespaced_teams_share_a_domain(tmp_path):
    """
    /team_a (one process per follower) and /team_b (follower hosts) at once in one domain.

    Each equals its simulation bit for bit, each bag holds exactly its own team's topics, and the
    recorded-run tools read the namespaced bags.
    """
    from multiagent_ptc.nodes.common import in_namespace
    from multiagent_ptc.nodes.recorder import run_topics

    domain = fresh_domain()
    # the teams run until both were seen whole and stepped a while (then SIGINT), not for a time
    # that must outlast the probe's discovery on however loaded a machine
    path = short_scenario(tmp_path, 600.0)
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    a = Team(path, str(tmp_path / 'a'), domain=domain, namespace='/team_a')
    b = Team(path, str(tmp_path / 'b'), domain=domain, namespace='/team_b', hosts=[[1, 2], [3]])

    def inspect(probe):  # both teams are up: each node where it belongs, with its team's topics
        if 'leader' in a.procs:  # the second look (Team.start_ready): b's leader starts too
            b.start_leader()
        probe.wait_for_nodes(b.node_names(), namespace='/team_b')
        return dict(zip(('/team_a', '/team_b'), team_graphs(probe, a, b)))

    # both teams' followers wait for their leaders while the probe first looks at them
    b.start_recorder()
    b.start_followers()
    graphs = a.start_ready(inspect)
    codes = {}
    for key, team in (('a', a), ('b', b)):  # each stopped once it stepped (the other steps on)
        wait_stepping(domain, team.sc.agents, STEPPED, namespace=team.namespace)
        codes[key] = team.stop(signal.SIGINT, grace=60.0)
    for key, team in (('a', a), ('b', b)):
        assert all(c == 0 for c in codes[key].values()), team.logs()
    for team in (a, b):
        assert_follower_topics_are_the_graph(team, graphs[team.namespace])
        assert_leader_topics_are_the_team(team, graphs[team.namespace])
        # what each recorded until its stop is its simulation
        compared = assert_equals_simulation(team, stopped=True)
        assert compared >= round(STEPPED / team.sc.simulation.dt)
        assert topics_of(team) == {
            in_namespace(t, team.namespace) for t, _ in run_topics(team.sc, 'lockstep')
        }

    from multiagent_ptc.recorded_run import run_constants_of

    assert run_constants_of(a.bag)['namespace'] == '/team_a'
    cli = [sys.executable, '-m', 'multiagent_ptc.cli']
    env = child_env(ROS_DOMAIN_ID=str(fresh_domain()))
    res = subprocess.run(
        cli + ['bag', 'info', a.bag, '--json'], env=env, capture_output=True, text=True
    )
    assert res.returncode == 0 and all(
        t['name'].startswith('/team_a/') for t in json.loads(res.stdout)['topics']
    )
    res = subprocess.run(
        cli + ['analyze', a.bag, '--no-figures', '--out', str(tmp_path / 'an')],
        env=env,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert os.path.isfile(tmp_path / 'an' / 'metrics.json')
    res = subprocess.run(
        cli + ['rerun', b.bag, '--agent', '2'], env=env, capture_output=True, text=True
    )
    assert res.returncode == 0 and 'agrees' in res.stdout, res.stdout + res.stderr
    # replay: the recorded names, the recorded clock (no second one made for --clock)
    res = subprocess.run(
        cli + ['replay', a.bag, '--rate', '0', '--clock'],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    sent = {ln.split()[0] for ln in res.stdout.splitlines()[1:]}
    assert sent == topics_of(a)


def topics_of(team) -> set[str]:
    from multiagent_ptc.bag import bag_info

    return {t['name'] for t in bag_info(team.bag)['topics']}


# --- duplicate identities ------------------------------------------------------------------------


def follower_argv(scenario: str, agent: int, namespace: str | None = None) -> list[str]:
    argv = [sys.executable, '-m', 'multiagent_ptc.nodes.follower', '--ros-args']
    if namespace:
        argv += ['-r', f'__ns:={namespace}']
    return argv + [
        '-r',
        f'__node:=follower_{agent}',
        '-p',
        f'scenario:={scenario}',
        '-p',
        f'agent_id:={agent}',
        '-p',
        'record:=true',
    ]


@pytest.fixture(scope='module')
def clashes(tmp_path_factory):
    """
    Return a team (root namespace) stepping.

    Meanwhile a second follower_1 and a second whole team (the ``team`` command) start in its
    domain and namespace. Each must refuse while the first runs on.
    """
    tmp = tmp_path_factory.mktemp('clash')
    # longer than both newcomers' start-up and discovery take on a loaded machine: the team is
    # stopped once both have exited, so the horizon only bounds the wait
    path = short_scenario(tmp, 600.0)
    domain = fresh_domain()
    first = Team(path, str(tmp), domain=domain)
    first.start_stepping(sim_time=0.1)
    env = child_env(ROS_DOMAIN_ID=str(domain))
    dup = subprocess.Popen(
        follower_argv(path, 1), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    second = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.team',
            path,
            '--bags',
            str(tmp / 'bags'),
            '--name',
            'second',
            '--no-analyze',
            '--grace',
            '10',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    dup_out, dup_err = dup.communicate(timeout=240)
    second_out, second_err = second.communicate(timeout=240)
    running = {n: p.poll() is None for n, p in first.procs.items()}  # when both had gone
    codes = first.stop(signal.SIGINT, grace=60.0)
    yield {
        'first': first,
        'codes': codes,
        'running': running,
        'dup': (dup.returncode, dup_err),
        'second': (second.returncode, second_out, second_err),
    }


@pytest.mark.slow
def test_a_second_follower_1_is_refused_with_one_line(clashes):
    code, err = clashes['dup']
    lines = [ln for ln in err.splitlines() if 'error' in ln]
    assert code == 2 and len(lines) == 1, err[-3000:]
    line = lines[0]
    assert (
        '/follower_1/joint_states: already published by' in line and 'another follower_1' in line
    ), line
    assert 'ROS_DOMAIN_ID' in line and '--namespace' in line, line
    assert all(clashes['running'].values()), (
        'a node of the first team ended before the refusals',
        clashes['running'],
    )


@pytest.mark.slow
def test_a_second_team_in_the_same_namespace_is_refused(clashes):
    code, out, err = clashes['second']
    assert code == 2, out[-2000:] + err[-3000:]
    refusals = [ln for ln in err.splitlines() if 'already published by' in ln]
    assert refusals and all('ROS_DOMAIN_ID' in ln and '--namespace' in ln for ln in refusals), err[
        -3000:
    ]
    assert 'exit code 1)' not in err, err[-3000:]  # nothing of the second team failed otherwise


@pytest.mark.slow
def test_the_running_team_is_untouched(clashes):
    first = clashes['first']
    assert all(c == 0 for c in clashes['codes'].values()), {
        n: first.log(n)[-1500:] for n in first.procs
    }
    # stopped (SIGINT) once both newcomers had gone: what it recorded until then is the simulation
    assert assert_equals_simulation(first, stopped=True) > 100
    from multiagent_ptc.recorded_run import load_run

    diagnostics = load_run(first.bag).diagnostics
    assert all(int(d['repeated_inputs']) == 0 for d in diagnostics), diagnostics


@pytest.mark.slow
def test_a_listed_writer_that_is_not_alive_is_no_clash(tmp_path, monkeypatch):
    """
    A writer still in the graph whose process asserts no liveliness (stopped here.

    A killed one a discovery server still lists) is no clash, so a respawned follower starts; a
    live one is.
    """
    from multiagent_ptc.nodes.common import (
        IdentityCheck,
        IdentityClash,
        LIVELINESS_LEASE,
        qos_profile,
        state_topic,
    )
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    domain = fresh_domain()
    # UDP only, for both participants: a process stopped (SIGSTOP) inside Fast DDS's shared-memory
    # transport can leave one of its interprocess locks held, after SIGKILL too, and a later send
    # to its port then waits for ever (seen once: rclpy.shutdown here blocked in send_nts)
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    other = subprocess.Popen(
        [
            sys.executable,
            '-c',
            (
                'import rclpy, sys\nfrom sensor_msgs.msg import JointState\nfrom '
                'multiagent_ptc.nodes.common import LIVELINESS_LEASE, qos_profile, '
                "state_topic\nrclpy.init(); n = rclpy.create_node('follower_1')\np = "
                'n.create_publisher(JointState, state_topic(1), qos_profile(10, '
                "LIVELINESS_LEASE))\nprint('up', flush=True)\nrclpy.spin(n)\n"
            ),
        ],
        env=child_env(ROS_DOMAIN_ID=str(domain)),
        stdout=subprocess.PIPE,
        text=True,
    )
    context = Context()
    try:
        assert other.stdout.readline().strip() == 'up'
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node('follower_1', context=context)
        pub = node.create_publisher(JointState, state_topic(1), qos_profile(10, LIVELINESS_LEASE))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def settle(check, seconds=20.0):
            deadline = time.monotonic() + seconds
            while not (check.look(executor) and check.probe is not None):
                assert time.monotonic() < deadline, 'undecided'
                executor.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + 20
        while len(node.get_publishers_info_by_topic('/follower_1/joint_states')) < 2:
            assert time.monotonic() < deadline, 'the other writer was never discovered'
            executor.spin_once(timeout_sec=0.05)
        with pytest.raises(IdentityClash, match='another follower_1'):
            settle(IdentityCheck(node, pub, 'follower_1', LIVELINESS_LEASE))
        other.send_signal(signal.SIGSTOP)  # listed, silent: its liveliness lapses
        time.sleep(1.5 * LIVELINESS_LEASE)
        check = IdentityCheck(node, pub, 'follower_1', LIVELINESS_LEASE)
        t0 = time.monotonic()
        settle(check)  # no IdentityClash
        assert time.monotonic() - t0 >= 2 * LIVELINESS_LEASE
    finally:
        other.send_signal(signal.SIGCONT)
        other.kill()
        other.wait()
        if context.ok():
            rclpy.shutdown(context=context)
