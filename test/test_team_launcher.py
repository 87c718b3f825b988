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
The package's team launcher (multiagent_ptc.team).

Argument errors before any node starts, the ROS-domain policy, and node processes that die with
their launcher (even by SIGKILL).
"""

import os
import signal
import socket
import subprocess
import sys
import time

from conftest import child_env, PAPER, REPO
from multiagent_ptc.team import domain as policy
from multiagent_ptc.team.launcher import agents_parameter, exit_code, host_blocks
import pytest
import yaml

SCRIPT = os.path.join(REPO, 'scripts', 'launch_team.sh')
VENV = os.path.dirname(os.path.dirname(sys.executable))


def launcher(*args) -> list[str]:
    return [sys.executable, '-m', 'multiagent_ptc.team', *map(str, args)]


def short(tmp_path, horizon: float) -> str:
    data = yaml.safe_load(open(PAPER, encoding='utf-8'))
    data['simulation']['horizon'] = horizon
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def alive(pid: int) -> bool:
    """Tell whether it runs (a zombie is gone: it waits only for its exit status to be read)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def session_pids(sid: int) -> list[int]:
    res = subprocess.run(['pgrep', '-s', str(sid)], capture_output=True, text=True)
    return [int(p) for p in res.stdout.split() if alive(int(p))]


@pytest.mark.slow
@pytest.mark.parametrize(
    'argv, needle',
    [
        (['--name'], 'argument --name: expected one argument'),
        (['--window'], 'argument --window: expected one argument'),
        (['--bogus'], 'unrecognized arguments: --bogus'),
        (['--grace', 'soon'], '--grace: must be an integer >= 0'),
        (['--respawn', '-1'], '--respawn'),
        (['--mode', 'fast'], '--mode: invalid choice'),
        (['--hosts', '4'], "--hosts: must be at most the scenario's 3 followers"),
        (['--bags', '/proc/x'], '--bags: cannot create the directory /proc/x'),
        (['--fastdds-profile', '/nonexistent.xml'], '--fastdds-profile: file not found'),
        (['--name', '../escape'], '--name: must be a file name, without a directory'),
        (['--name', '..'], '--name: must be a file name'),
        (['--namespace', 'n' * 235], '--namespace: must be at most 210 characters'),
        (['--namespace', 'n' * 300], '--namespace: must be at most 210 characters'),
        (['--set', 'simulation.dt=-1'], 'simulation.dt'),
        (['--set', 'horizon=2'], '--set: must look like section.key=value'),
    ],
    ids=lambda v: ' '.join(v) if isinstance(v, list) else None,
)
def test_bad_arguments_fail_with_one_line_and_exit_2_before_any_node_starts(argv, needle):
    for cmd in (launcher(PAPER, *argv), ['bash', SCRIPT, PAPER, *argv]):
        res = subprocess.run(
            cmd,
            cwd=REPO,
            env=child_env(VIRTUAL_ENV=VENV),
            capture_output=True,
            text=True,
            timeout=60,
        )
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], (cmd, res.stderr)
        assert 'followers, mode' not in res.stdout  # the line printed as the nodes start


@pytest.mark.slow
def test_a_bad_scenario_or_domain_fails_with_one_line_and_exit_2(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(PAPER, encoding='utf-8').read().replace('beta: 3.0', 'beta: 0.5'))
    for cmd, env, needle in (
        (launcher(bad), child_env(), 'controller.beta'),
        (launcher(tmp_path / 'missing.yaml'), child_env(), 'scenario: file not found'),
        (launcher(PAPER), child_env(ROS_DOMAIN_ID='x'), 'ROS_DOMAIN_ID: must be'),
    ):
        res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], res.stderr


@pytest.mark.slow
def test_set_changes_the_scenario_of_every_node_and_of_the_bag(tmp_path):
    """``team --set``: the run is the scenario so changed, and the bag holds that scenario."""
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.rerun import scenario_of_bag

    cmd = launcher(PAPER, '--set', 'simulation.horizon=0.05', '--set', 'trigger.rule=norm')
    cmd += ['--name', 'set', '--bags', tmp_path, '--no-analyze']
    res = subprocess.run(
        cmd, cwd=REPO, env=child_env(), capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stdout + res.stderr
    bag = str(tmp_path / 'set')
    sc = scenario_of_bag(bag)
    assert sc.simulation.horizon == 0.05 and sc.steps == 50 and sc.trigger.rule == 'norm'
    run = load_run(bag)
    assert run.q.shape[0] == 51 and not (run.q != run.q).any()  # every step, from every follower


def test_host_blocks_are_consecutive_and_differ_by_at_most_one():
    assert host_blocks(3, 2) == [[1], [2, 3]]
    assert host_blocks(7, 3) == [[1, 2], [3, 4], [5, 6, 7]]
    assert [agents_parameter(g) for g in host_blocks(3, 2)] == ['1', '2-3']
    assert agents_parameter([1, 2, 5]) == '1,2,5'
    assert exit_code(-9) == 137 and exit_code(1) == 1


def test_the_domain_policy():
    d = policy.fresh_domain()
    assert d in policy.SAFE_DOMAINS and d != int(os.environ['ROS_DOMAIN_ID'])
    assert policy.fresh_domain() != d  # never the same twice in one process
    assert policy.resolve_domain({'ROS_DOMAIN_ID': '7'}) == 7
    assert policy.resolve_domain({}) in policy.SAFE_DOMAINS
    with pytest.raises(ValueError):
        policy.resolve_domain({'ROS_DOMAIN_ID': '300'})
    assert policy.discovery_range({}) == 'LOCALHOST'
    assert policy.discovery_range({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}) == 'SUBNET'
    env = policy.node_env(
        5,
        base={
            'LD_LIBRARY_PATH': '/x',
            '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1',
            'A': 'b',
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
        },
        pythonpath='/repo',
    )
    assert env == {
        'A': 'b',
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'ROS_DOMAIN_ID': '5',
        'PYTHONPATH': '/repo' + os.pathsep,
    }


def test_a_domain_with_a_socket_on_its_ports_is_not_free():
    free = [d for d in policy.SAFE_DOMAINS if not policy.domain_in_use(d)]
    d = free[len(free) // 2]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', policy.domain_ports(d)[11]))
        assert policy.domain_in_use(d)
        assert not policy.domain_in_use(d + 1) or d + 1 not in free


def test_a_domain_with_an_uninitialised_shared_memory_port_is_never_handed_out(
    tmp_path, monkeypatch
):
    share = policy.domain_share()
    poisoned, other = share[0], share[1]
    ports = policy.domain_ports(poisoned)
    bad, busy, good = ports[11], ports[13], policy.domain_ports(other)[11]

    def segment(port):
        return tmp_path / os.path.basename(policy.shm_port_file(port))

    segment(bad).write_bytes(b'')  # its creator died before sizing it
    segment(busy).write_bytes(b'\x01\0\0\0' + bytes(60))  # being initialised
    segment(good).write_bytes(policy.SEGMENT_INITIALISED.to_bytes(4, sys.byteorder) + bytes(60))
    (tmp_path / (segment(good).name + '_el')).write_bytes(b'')  # not a port segment
    assert policy.unready_shm_ports(str(tmp_path)) == {bad, busy}
    here = policy.unready_shm_ports
    monkeypatch.setattr(policy, 'unready_shm_ports', lambda: here(str(tmp_path)))
    assert all(policy.fresh_domain() != poisoned for _ in range(4 * len(share)))


def test_a_child_dies_with_its_launcher_killed_by_sigkill():
    code = (
        'import subprocess, sys, time\n'
        'from multiagent_ptc.team.launcher import die_with_parent\n'
        "p = subprocess.Popen(['sleep', '300'], preexec_fn=die_with_parent())\n"
        'print(p.pid, flush=True)\ntime.sleep(300)\n'
    )
    parent = subprocess.Popen(
        [sys.executable, '-c', code], cwd=REPO, env=child_env(), stdout=subprocess.PIPE, text=True
    )
    child = int(parent.stdout.readline())
    assert alive(child)
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 5
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(child)


@pytest.mark.slow
def test_the_nodes_of_a_team_die_with_a_launcher_killed_by_sigkill(tmp_path):
    proc = subprocess.Popen(
        launcher(short(tmp_path, 60.0), '--no-record', '--timeout', '30'),
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=policy.fresh_domain()),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while (
            len([p for p in session_pids(proc.pid) if p != proc.pid]) < 4
        ):  # 3 followers and the leader
            assert time.monotonic() < deadline and proc.poll() is None, 'the team did not start'
            time.sleep(0.2)
        time.sleep(2.0)  # into their start-up (rclpy loaded, nodes created)
        nodes = [p for p in session_pids(proc.pid) if p != proc.pid]
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 15
        while any(alive(p) for p in nodes) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in nodes if alive(p)]
    finally:
        for p in session_pids(proc.pid):
            os.kill(p, signal.SIGKILL)
