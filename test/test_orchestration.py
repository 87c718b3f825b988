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
scripts/launch_team.sh end to end.

The ROS parameter conventions, and clean stops of single nodes.
"""

import os
import signal
import subprocess
import sys
import time

from conftest import child_env, PAPER, REPO
from multiagent_ptc.team import fresh_domain
import pytest
import yaml

SCRIPT = os.path.join(REPO, 'scripts', 'launch_team.sh')
VENV_BIN = os.path.dirname(sys.executable)

pytestmark = pytest.mark.slow  # every test starts launch_team.sh or a node process


def script_env(**extra):
    # the script runs the venv's entry points (or `ros2 run` on a ROS install)
    return child_env(VIRTUAL_ENV=os.path.dirname(VENV_BIN), ROS_DOMAIN_ID=fresh_domain(), **extra)


def wait_stepping(env, proc):
    """Wait until the paper team that ``proc`` started in ``env``'s domain is stepping."""
    from multiagent_ptc.team.launcher import wait_stepping as team_stepping

    try:
        team_stepping(int(env['ROS_DOMAIN_ID']), 3)
    except TimeoutError as exc:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f'{exc}; launch_team said: {proc.communicate()[1][-3000:]}')
    assert proc.poll() is None


def needs_entry_points():
    if not os.path.exists(os.path.join(VENV_BIN, 'follower')):
        pytest.skip("the package's entry points are not installed in this venv (run `make venv`)")


def short(tmp_path, horizon):
    data = yaml.safe_load(open(PAPER, encoding='utf-8'))
    data['simulation']['horizon'] = horizon
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


def communicate(proc, timeout):
    """
    proc.communicate, but on a timeout.

    Say which of the run's processes still live, then kill them.
    """
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        ps = subprocess.run(
            ['ps', '-o', 'pid,stat,etime,args', '-s', str(proc.pid)],
            capture_output=True,
            text=True,
        )
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(
            f'launch_team still running {timeout} s after the signal:\n{ps.stdout}\n{err[-3000:]}'
        )


def test_launch_team_runs_records_and_scores(tmp_path):
    from multiagent_ptc.team import domain as policy

    needs_entry_points()
    env = script_env()
    # a shared-memory port of this domain that a killed process never initialised, at a
    # participant index no node of this team takes: the launcher warns of it (and runs)
    stuck = policy.shm_port_file(policy.domain_ports(int(env['ROS_DOMAIN_ID']))[-1])
    open(stuck, 'wb').close()
    try:
        res = subprocess.run(
            [
                'bash',
                SCRIPT,
                short(tmp_path, 1.0),
                '--name',
                'run1',
                '--bags',
                str(tmp_path / 'bags'),
                '--out',
                str(tmp_path / 'out'),
            ],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        os.remove(stuck)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    warnings = [ln for ln in res.stderr.splitlines() if 'never initialised' in ln]
    assert len(warnings) == 1 and stuck in warnings[0], res.stderr[-2000:]
    assert 'all 5 nodes exited 0' in res.stdout
    assert os.path.isfile(tmp_path / 'bags' / 'run1' / 'metadata.yaml')
    assert os.path.isfile(tmp_path / 'bags' / 'run1' / 'run1_0.mcap')
    assert 'tau messages' in res.stdout and (tmp_path / 'out' / 'metrics.json').is_file()
    assert 'ROS_DOMAIN_ID=' in res.stdout and 'discovery LOCALHOST' in res.stdout


def test_launch_team_rejects_a_bad_scenario_with_exit_2(tmp_path):
    needs_entry_points()
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(PAPER, encoding='utf-8').read().replace('beta: 3.0', 'beta: 0.5'))
    res = subprocess.run(
        ['bash', SCRIPT, str(bad)],
        cwd=REPO,
        env=script_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and 'controller.beta' in res.stderr


def test_launch_team_ctrl_c_stops_every_node_cleanly(tmp_path):
    needs_entry_points()
    env = script_env()
    proc = subprocess.Popen(
        [
            'bash',
            SCRIPT,
            short(tmp_path, 60.0),
            '--name',
            'run2',
            '--bags',
            str(tmp_path / 'bags'),
            '--no-analyze',
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    wait_stepping(env, proc)  # mid-run: the recorder is recording
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    out, err = communicate(proc, timeout=60)
    assert proc.returncode == 130, out[-1500:] + err[-1500:]
    assert 'failed' not in err
    from multiagent_ptc.bag import bag_info

    assert bag_info(str(tmp_path / 'bags' / 'run2'))['complete']


def test_launch_team_kills_a_node_that_hangs_in_shutdown_and_names_it(tmp_path):
    needs_entry_points()
    env = script_env()
    proc = subprocess.Popen(
        ['bash', SCRIPT, short(tmp_path, 60.0), '--no-record', '--grace', '3'],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    wait_stepping(env, proc)  # mid-run
    hung = subprocess.run(
        ['pgrep', '-s', str(proc.pid), '-f', 'agent_id:=2'], capture_output=True, text=True
    )
    pids = [int(p) for p in hung.stdout.split()]
    assert pids, 'follower 2 not found'
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)  # a process that no longer reacts to SIGINT
    os.killpg(proc.pid, signal.SIGINT)
    out, err = communicate(proc, timeout=60)
    assert proc.returncode == 1, err[-1500:]
    assert 'follower_2 still running 3 s after the stop: killed' in err
    # on a loaded machine a healthy node's own teardown can outlast the 3 s too: it is killed and
    # named as well, in no set order
    (failed,) = [line for line in err.splitlines() if line.startswith('team: failed: ')]
    assert 'follower_2 (exit code 137)' in failed, failed


def test_params_file_with_a_wildcard_section_and_sigterm_exit_0(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text(
        yaml.safe_dump(
            {
                '/**': {
                    'ros__parameters': {'scenario': PAPER, 'agent_id': 2, 'startup_timeout': 60.0}
                }
            }
        )
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.nodes.follower',
            '--ros-args',
            '--params-file',
            str(params),
        ],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=(domain := fresh_domain())),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    from multiagent_ptc.nodes.graph_probe import GraphProbe

    probe = GraphProbe(domain)
    try:  # up under the name the file's agent_id gives it, and waiting for its peers
        probe.wait_for_nodes({'follower_2'}, timeout=120.0)
    finally:
        probe.close()
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err


def test_a_hanging_teardown_is_cut_short_with_the_nodes_exit_code():
    code = (
        'import time\nfrom multiagent_ptc.nodes.common import Teardown\n'
        "t = Teardown('follower'); t.LIMIT = 0.5; t.code = 3; t.arm()\ntime.sleep(30)\n"
    )
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, '-c', code],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=fresh_domain()),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 3 and time.monotonic() - t0 < 20
    assert 'follower: ROS teardown still running after 0.5 s; exiting (exit code 3)' in res.stderr


@pytest.mark.parametrize('code', [0, 1])
def test_a_teardown_that_hangs_holding_the_interpreter_lock_still_exits_with_the_code(code):
    # a hang in a C call that keeps the GIL (ctypes.PyDLL does not release it; pause() returns
    # only on a signal): no Python thread runs again
    program = (
        'import ctypes\nfrom multiagent_ptc.nodes.common import Teardown\n'
        f"t = Teardown('follower'); t.LIMIT = 0.5; t.arm(); t.code = {code}\n"
        'ctypes.PyDLL(None).pause()\n'
    )
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, '-c', program],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == code and time.monotonic() - t0 < 30, res.stderr
    assert 'most recent call first' in res.stderr  # where it hung
    assert 'exiting (exit code' not in res.stderr  # the Python deadline never ran


@pytest.mark.parametrize('hosts', [0, 2], ids=['one process per follower', 'two hosts'])
def test_launch_team_respawns_a_killed_follower_which_resumes_and_the_run_is_exact(
    tmp_path, hosts
):
    """
    --respawn: a follower killed with SIGKILL is started again and resumes.

    A follower (or the host of followers 2 and 3) resumes from its checkpoint(s), and the lockstep
    run still equals the in-process simulation (the checkpoints live under TMPDIR).
    """
    import glob
    import types

    from launching import assert_equals_simulation, wait_until
    from multiagent_ptc.core import scenario

    needs_entry_points()
    # lockstep: the team waits for the killed process, so the horizon need only pass the kill,
    # which follows the first checkpoints at once
    path = short(tmp_path, 3.0)
    tmp = tmp_path / 'tmp'
    tmp.mkdir()
    proc = subprocess.Popen(
        [
            'bash',
            SCRIPT,
            path,
            '--name',
            'resp',
            '--bags',
            str(tmp_path / 'bags'),
            '--respawn',
            '1',
            '--timeout',
            '60',
            '--no-analyze',
            '--hosts',
            str(hosts),
        ],
        cwd=REPO,
        env=script_env(TMPDIR=str(tmp)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # stepping: every follower has a checkpoint to resume from
    wait_until(
        lambda: len(glob.glob(str(tmp / 'multiagent_ptc_resp_*' / 'follower_*.ckpt'))) >= 3,
        120,
        lambda: None if proc.poll() is None else 'the team did not start',
    )
    if hosts:
        pattern, label, nodes = (
            f'follower_host --ros-args -p agents:=2-3 -p scenario:={path}',
            'host_2',
            4,
        )
    else:
        pattern, label, nodes = (
            f'__node:=follower_2 -p agent_id:=2 -p scenario:={path}',
            'follower_2',
            5,
        )
    assert subprocess.run(['pkill', '-KILL', '-f', pattern]).returncode == 0  # killed one process
    out, err = communicate(proc, 240)
    assert proc.returncode == 0, out[-2000:] + err[-3000:]
    assert f'{label} died (exit code 137); restarting it (respawn 1/1)' in err
    resumed = (out + err).count('resumed from')
    assert resumed == (2 if hosts else 1) and f'all {nodes} nodes exited 0' in out
    assert not glob.glob(str(tmp / 'multiagent_ptc_resp_*'))  # checkpoints removed at the end
    assert_equals_simulation(
        types.SimpleNamespace(sc=scenario.load(path), bag=str(tmp_path / 'bags' / 'resp'))
    )


def test_launch_team_hosts_the_followers_in_fewer_processes(tmp_path):
    needs_entry_points()
    res = subprocess.run(
        [
            'bash',
            SCRIPT,
            short(tmp_path, 1.0),
            '--name',
            'hosted',
            '--bags',
            str(tmp_path / 'bags'),
            '--hosts',
            '2',
        ],
        cwd=REPO,
        env=script_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert (
        'all 4 nodes exited 0' in res.stdout
    )  # leader, recorder, host_1 (follower 1), host_2 (followers 2, 3)
    assert '[host_2]' in res.stdout + res.stderr and 'tau messages' in res.stdout
    bad = subprocess.run(
        ['bash', SCRIPT, short(tmp_path, 1.0), '--hosts', '4'],
        cwd=REPO,
        env=script_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "at most the scenario's 3 followers" in bad.stderr
