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
The team as real processes (launch_testing style).

Ready, active checks, shutdown, post-shutdown checks.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from conftest import child_env, cli_process, NOT_TIMED, PAPER, REPO
from launching import Team, team_graphs
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.slow  # every test starts ROS node processes


def short_scenario(tmp_path, horizon: float, **sections) -> str:
    with open(PAPER, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = horizon
    for sec, values in sections.items():
        data.setdefault(sec, {}).update(values)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture(scope='module')
def lockstep_team(tmp_path_factory):
    """
    Return the paper team (6 s) in lockstep with a recorder.

    The graph is probed while it runs.
    """
    tmp = tmp_path_factory.mktemp('lockstep')
    # long enough for discovery by the probe (~3.5 s at worst on a quiet machine)
    path = short_scenario(tmp, 6.0)
    team = Team(path, str(tmp))

    def inspect(probe):  # active checks, while the team runs
        alive = {n: p.poll() is None for n, p in team.procs.items()}
        return team_graphs(probe, team)[0], alive

    graph, alive = team.start_ready(inspect)
    codes = team.wait(timeout=120)
    yield {'team': team, 'graph': graph, 'alive': alive, 'codes': codes}


def test_every_node_was_ready_and_exited_0(lockstep_team):
    t = lockstep_team
    assert all(t['alive'].values()), t['alive']
    for name, code in t['codes'].items():
        assert code == 0, f'{name} exited {code}:\n{t["team"].log(name)[-2000:]}'


def test_subscriptions_are_exactly_the_graph_edges(lockstep_team):
    from launching import assert_follower_topics_are_the_graph, assert_leader_topics_are_the_team

    team, graph = lockstep_team['team'], lockstep_team['graph']
    assert_follower_topics_are_the_graph(team, graph)
    assert_leader_topics_are_the_team(team, graph)


def _read_rosbags(bag):
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_bag_opens_with_rosbags_and_counts_match(lockstep_team):
    team = lockstep_team['team']
    sc = team.sc
    msgs = _read_rosbags(team.bag)
    K = sc.steps
    assert len(msgs['/leader/reference']) == K + 1 and len(msgs['/clock']) == K + 1
    for i in range(1, sc.agents + 1):
        assert len(msgs[f'/follower_{i}/joint_states']) == K + 1
        final = msgs[f'/follower_{i}/diagnostics'][-1].status[0]
        values = {kv.key: kv.value for kv in final.values}
        assert int(values['step']) == K
        # every tau event the follower published is in the bag, and far fewer than steps
        assert len(msgs[f'/follower_{i}/tau']) == int(values['events'])
        assert int(values['events']) < 0.8 * K


def test_lockstep_run_equals_the_in_process_simulation(lockstep_team):
    from launching import assert_equals_simulation

    assert_equals_simulation(lockstep_team['team'])


@pytest.mark.realtime
def test_realtime_run_tracks_the_leader(tmp_path):
    # 250 Hz and a torque limit above the nominal run's max |tau|: five processes at 1 kHz overrun
    # this 2-core machine (more so a loaded CI box), and stale inputs can destabilise the high-gain
    # loop (the overruns and late inputs are counted in the diagnostics)
    path = short_scenario(tmp_path, 2.0, simulation={'dt': 0.004, 'torque_limit': 300.0})
    team = Team(path, str(tmp_path), mode='realtime', params=NOT_TIMED)  # the start barrier
    team.start()
    codes = team.wait(timeout=120)
    assert all(c == 0 for c in codes.values()), team.failures(codes)
    from multiagent_ptc.recorded_run import load_run

    run = load_run(team.bag)
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)
    after = run.times >= team.sc.controller.T_rho
    ok = np.isfinite(err[after]).all(axis=1)
    late = {
        i + 1: (d.get('late_inputs'), d.get('overruns')) for i, d in enumerate(run.diagnostics)
    }
    # how each follower kept time: in its last diagnostics and its last line
    for i, d in enumerate(run.diagnostics):
        p50, p99, top = (float(d[f'lateness_{q}']) for q in ('p50', 'p99', 'max'))
        assert 0 <= p50 <= p99 <= top and 0 <= float(d['missed_share']) <= 1, d
        assert int(d['input_age_p99']) <= int(d['input_age_max']), d
        assert f'lateness p50 {p50:.2f} / p99 {p99:.2f}' in team.log(f'follower_{i + 1}')
    res = cli_process('analyze', team.bag)  # analyze shows them for a realtime bag
    assert res.returncode == 0, res.stderr
    table = res.stdout.split('timekeeping (realtime')[1].splitlines()
    assert table[1].split()[:3] == ['agent', 'late', 'p50'] and len(table) == 3 + team.sc.agents
    assert ok.mean() > 0.95, late
    # close to the simulator's band, not equal: on a loaded machine overruns and late inputs
    # perturb it for a while (counted in the diagnostics), so most of the time and the median of
    # the last second
    inside = (err[after][ok] < 2 * team.sc.metrics.nu).all(axis=1)
    assert inside.mean() > 0.8, late
    last = run.times >= run.times[-1] - 1.0
    assert (np.nanmedian(err[last], axis=0) < 2 * team.sc.metrics.nu).all(), (
        late
    )  # the last second, per agent


def test_sigint_mid_run_every_node_exits_0_and_the_bag_is_complete(tmp_path):
    path = short_scenario(tmp_path, 30.0)
    team = Team(path, str(tmp_path))
    team.start_stepping()  # past start-up, which can take 10-20 s on a loaded machine
    time.sleep(3.0)  # mid-run
    assert all(p.poll() is None for p in team.procs.values())
    codes = team.stop(signal.SIGINT)
    assert codes == dict.fromkeys(team.procs, 0), team.logs()
    msgs = _read_rosbags(team.bag)
    assert len(msgs['/follower_1/joint_states']) > 10


@pytest.mark.parametrize(
    'params,needle',
    [
        ({'agent_id': 7}, 'agent_id'),
        ({'agent_id': 1, 'scenario': 'missing.yaml'}, 'scenario'),
        ({'agent_id': 1, 'realtime_priority': 100}, 'realtime_priority'),
    ],
)
def test_follower_with_bad_input_fails_at_once_with_one_line(tmp_path, params, needle):
    args = [
        sys.executable,
        '-m',
        'multiagent_ptc.nodes.follower',
        '--ros-args',
        '-p',
        f'scenario:={PAPER}',
    ]
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    t0 = time.monotonic()
    res = subprocess.run(
        args,
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=231),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and 'Traceback' not in res.stderr
    assert time.monotonic() - t0 < 30


def test_bad_scenario_file_fails_with_exit_2(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(open(PAPER, encoding='utf-8').read().replace('alpha: 0.5', 'alpha: 1.5'))
    res = subprocess.run(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.nodes.follower',
            '--ros-args',
            '-p',
            f'scenario:={bad}',
            '-p',
            'agent_id:=1',
        ],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=231),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'controller.alpha' in lines[0]


def test_a_vanished_follower_stops_the_run_with_a_clear_error_not_a_hang(tmp_path):
    path = short_scenario(tmp_path, 60.0)
    team = Team(path, str(tmp_path), record=False, params={'timeout': 3.0})
    # past start-up: a peer missing at start-up is the startup_timeout's case
    team.start_stepping()
    team.procs['follower_1'].kill()  # SIGKILL: no goodbye
    codes = team.wait(timeout=45)
    assert codes['follower_1'] == -9
    # its out-neighbours and the leader notice within the timeout and stop with exit code 1, naming
    # it
    for name in ('follower_2', 'follower_3', 'leader'):
        assert codes[name] == 1, team.log(name)[-1500:]
        assert 'follower_1' in team.log(name)
    # the leader tells the dead follower (its liveliness lapsed) from the ones blocked waiting for
    # it
    leader = team.log('leader')
    assert 'gone (no liveliness for 1 s): follower_1 (last at step' in leader, leader
    gone = leader.split('gone (no liveliness for 1 s): ')[1].split(';')[0]
    assert 'follower_2' not in gone and 'follower_3' not in gone, leader


def test_the_start_barrier_holds_the_team_for_a_slow_follower_past_timeout(tmp_path):
    """
    Lockstep: the team's first steps wait for its slowest node, not ``timeout``.

    follower_2 (a leaf: only the leader hears it) is a stand-in whose writer matches at once but
    whose first state comes 3 timeouts later, as a node slow to discover its peers on a loaded
    machine is. The leader holds the team at its window meanwhile; followers 1 and 3, waiting at
    step ``window`` for the leader, do not give up after ``timeout`` (the start-up bound applies up
    to ``RunAhead.startup_steps``), and the run goes on to the end once follower_2 reports.
    """
    from multiagent_ptc.core.runahead import RunAhead, topic_depth
    from multiagent_ptc.core.stamps import stamp_ns
    from multiagent_ptc.nodes.common import LIVELINESS_LEASE, qos_profile, set_stamp, state_topic
    from multiagent_ptc.nodes.graph_probe import GraphProbe
    from sensor_msgs.msg import JointState

    timeout, window = 2.0, 50
    path = short_scenario(tmp_path, 0.5)
    team = Team(path, str(tmp_path), record=False, params={'timeout': timeout, 'window': window})
    assert window < RunAhead(window, team.sc.agents).startup_steps
    probe = GraphProbe(team.domain)
    try:
        stand_in = probe.node.create_publisher(
            JointState, state_topic(2), qos_profile(topic_depth(window), LIVELINESS_LEASE)
        )
        for i in (1, 3):
            team.start_node(f'follower_{i}', 'follower', {'agent_id': i})
        team.start_leader()
        # followers 1 and 3 at the barrier: their states of step `window` are out
        for i in (1, 3):
            probe.wait_for_stamp(state_topic(i), window * team.sc.simulation.dt, 90)
        time.sleep(3 * timeout)
        assert all(p.poll() is None for p in team.procs.values()), team.logs()
        msg = JointState()  # the leader reads the stamp alone: follower_2 done
        set_stamp(msg.header.stamp, stamp_ns(team.sc.steps, team.sc.simulation.dt))
        stand_in.publish(msg)
        codes = team.wait(timeout=120)
    finally:
        probe.close()
    assert codes == dict.fromkeys(codes, 0), team.logs()


def test_the_leader_gives_up_a_recorder_that_stays_alive_but_reports_no_flush(tmp_path):
    """
    Lockstep, recorded: a recorder that holds the team back yet says nothing is given up.

    The recorder is a stand-in in the test process: it hears the team's topics and reports step 0
    flushed, once, and nothing more, while its writer's liveliness stays
    asserted (as Fast DDS can keep a killed peer's until the participant's own lease runs out).
    The leader takes it for gone after ``RECORDER_SILENCE`` seconds with states to flush beyond
    its report, says so, and the team runs to its end.
    """
    from multiagent_ptc.core.modes import LOCKSTEP
    from multiagent_ptc.nodes.common import (
        LIVELINESS_LEASE,
        message_class,
        qos_profile,
        RECORDER_PROGRESS_TOPIC,
        RECORDER_SILENCE,
    )
    from multiagent_ptc.nodes.graph_probe import GraphProbe
    from multiagent_ptc.nodes.recorder import run_topics
    from rosgraph_msgs.msg import Clock

    path = short_scenario(tmp_path, 0.5)
    team = Team(path, str(tmp_path), params={'timeout': 3 * RECORDER_SILENCE})
    probe = GraphProbe(team.domain)
    try:
        node = probe.node
        for topic, type_name in run_topics(team.sc, LOCKSTEP):  # what the recorder hears
            node.create_subscription(message_class(type_name), topic, print, qos_profile(1))
        progress = node.create_publisher(
            Clock, RECORDER_PROGRESS_TOPIC, qos_profile(1, LIVELINESS_LEASE)
        )
        progress.publish(Clock())  # step 0 flushed; transient local: the leader hears it late
        team.start_followers()
        team.start_leader()
        codes = team.wait(timeout=120)
    finally:
        probe.close()
    assert codes == dict.fromkeys(codes, 0), team.logs(codes=codes)
    leader = team.log('leader')
    assert (
        f'the recorder is gone (no newer flushed step for {RECORDER_SILENCE:g} s; its bag is '
        'flushed up to step 0)' in leader
    ), leader


def test_recorder_killed_leaves_a_recoverable_bag(tmp_path):
    from multiagent_ptc.bag import recover
    from multiagent_ptc.recorded_run import load_run

    path = short_scenario(tmp_path, 60.0)
    team = Team(path, str(tmp_path), params={'timeout': 3.0})
    team.start_stepping(sim_time=0.3)
    time.sleep(1.0)
    team.procs['recorder'].kill()
    t_kill = time.time_ns()
    team.stop(signal.SIGINT)
    result = recover(team.bag)
    assert result['action'] == 'rewritten'
    msgs = _read_rosbags(team.bag)  # rosbags reads the recovered bag
    assert len(msgs['/follower_1/joint_states']) > 100
    # at most the last flush period (0.1 s) plus one chunk's worth is lost before the kill
    from multiagent_ptc.bag import read_bag

    last = max(t for _, _, t, _ in read_bag(team.bag))
    assert t_kill - last < 0.5e9
    run = load_run(team.bag)
    assert np.isfinite(run.q[:100]).all()


def test_rerun_and_replay_work_on_a_freshly_recorded_bag(lockstep_team):
    from launching import fresh_domain
    from multiagent_ptc.bag import bag_info
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.rerun import rerun, scenario_of_bag

    team = lockstep_team['team']
    run = load_run(team.bag)
    rep = rerun(run, scenario_of_bag(team.bag), 3)
    assert rep.agrees, rep.summary()
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'replay', team.bag, '--rate', '0'],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=fresh_domain()),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    total = bag_info(team.bag)['message_count']
    assert total > 0 and f'sent {total} messages' in res.stdout


def test_lockstep_run_with_outages_equals_the_simulation(tmp_path):
    """
    Scenario outages.

    The followers drop what a cut link carries and hold its last sample, as the in-process
    simulator does, so the distributed run still equals it (and differs from the plain run).
    """
    from launching import assert_equals_simulation
    from multiagent_ptc.recorded_run import load_run

    path = short_scenario(tmp_path, 4.0)
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['outages'] = [
        {'start': 1.0, 'end': 1.3, 'links': 'all'},
        {'start': 2.0, 'end': 2.2, 'links': [[1, 3]]},
    ]
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    team = Team(path, str(tmp_path))
    team.start()
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    assert_equals_simulation(team)
    run = load_run(team.bag)
    cut = [int(d['cut_inputs']) for d in run.diagnostics]
    # 300 cut steps on every link (the leader's, 1->2, 1->3), 200 more on 1->3
    assert cut == [300, 300, 500], cut


@pytest.mark.realtime
def test_realtime_run_with_an_outage_holds_reports_stale_and_tracks_again(tmp_path):
    from multiagent_ptc.recorded_run import load_run

    path = short_scenario(tmp_path, 3.0, simulation={'dt': 0.004, 'torque_limit': 300.0})
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['outages'] = [
        {'start': 1.0, 'end': 1.3, 'links': [[1, 2], [1, 3]]}
    ]  # a short cut: the rejoin jump is small
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    team = Team(
        path,
        str(tmp_path),
        mode='realtime',
        params={'stale_after': 0.2, **NOT_TIMED},
    )
    team.start()
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    run = load_run(team.bag)
    cut = [int(d['cut_inputs']) for d in run.diagnostics]
    assert cut[0] == 0 and 60 <= cut[1] <= 76 and 60 <= cut[2] <= 76, (
        cut
    )  # 75 steps of 4 ms, as they arrived
    for i in (2, 3):
        log = team.log(f'follower_{i}')
        assert 'follower_1 is stale' in log and 'follower_1 is back' in log, log[-1500:]
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)
    last = run.times >= run.times[-1] - 1.0
    assert (np.nanmedian(err[last], axis=0) < 2 * team.sc.metrics.nu).all(), np.nanmedian(
        err[last], axis=0
    )


def test_lockstep_run_with_the_dynamic_trigger_and_the_practical_options_equals_the_simulation(
    tmp_path,
):
    """
    config/practical.yaml's options and the dynamic trigger: distributed equals in-process.

    The dynamic trigger's filter state eta lives in the trigger, inside AgentBatch.step: the
    distributed run equals the in-process simulation bit for bit.
    """
    from launching import assert_equals_simulation

    with open(f'{REPO}/config/practical.yaml', encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = 3.0
    data['trigger'].update(type='dynamic', dynamic_theta=0.002, dynamic_lambda=10.0)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    team = Team(str(path), str(tmp_path))
    team.start()
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    assert team.sc.controller.velocity_feedforward and team.sc.trigger.type == 'dynamic'
    assert_equals_simulation(team)


def test_lockstep_run_with_the_dwell_trigger_equals_the_simulation(tmp_path):
    """
    Check a lockstep run with the dwell trigger against the simulation.

    The dwell trigger (its rule reads the step of the last event, inside AgentBatch.step),
    tuned as in benchmarks/results/trigger_study_dwell.json: the distributed run equals the
    in-process simulation bit for bit.
    """
    from launching import assert_equals_simulation

    path = short_scenario(
        tmp_path,
        3.0,
        controller={'epsilon': 50.0},
        trigger={'type': 'dwell', 'dwell_steps': 10, 'n1': 2.0, 'n2': 3.0, 'D': 30.0},
    )
    team = Team(path, str(tmp_path))
    team.start()
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    assert team.sc.trigger.type == 'dwell' and team.sc.trigger.dwell_steps == 10
    assert_equals_simulation(team)
