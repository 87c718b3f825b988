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

"""A follower killed with SIGKILL mid-run and started again (real processes)."""

from __future__ import annotations

import re
import time

from conftest import NOT_TIMED
from launching import assert_equals_simulation, Team, wait_until
import numpy as np
import pytest
from test_launch import short_scenario

pytestmark = pytest.mark.slow  # every test starts ROS node processes


def _final_diagnostics(run, i):
    return run.diagnostics[i - 1]


def test_lockstep_restarted_follower_rejoins_and_the_run_equals_the_simulation(tmp_path):
    from multiagent_ptc.recorded_run import load_run

    # lockstep: the team waits for the killed follower, so the horizon need only pass the kill
    path = short_scenario(tmp_path, 3.0)
    ckpt = tmp_path / 'checkpoints'
    ckpt.mkdir()
    # checkpoints every 20 steps: the restarted follower recomputes up to 20 steps from its inputs'
    # history
    team = Team(
        path,
        str(tmp_path),
        params={
            'timeout': 40.0,
            'checkpoint_dir': str(ckpt),
            'checkpoint_every': 20,
            'resume': 'true',
        },
    )
    team.start_stepping(sim_time=1.0)
    team.procs[
        'follower_1'
    ].kill()  # upstream of followers 2 and 3: they (and the leader) must wait for it
    team.procs['follower_1'].wait()
    time.sleep(1.0)
    assert all(
        p.poll() is None for n, p in team.procs.items() if n != 'follower_1'
    )  # waiting, not failed
    team.start_node('follower_1_restarted', 'follower', {'agent_id': 1})  # the same command line
    codes = team.wait(timeout=180)
    assert codes.pop('follower_1') == -9
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    log = team.log('follower_1_restarted')
    assert 'resumed from' in log, log[-1500:]
    resumed = int(log.split('resumed from')[1].split('step ')[1].split(',')[0])
    # it went on from where it was (at most window + agents + 2 + checkpoint_every steps back), not
    # from the start
    assert resumed >= int(1.0 / team.sc.simulation.dt) - (50 + 3 + 2 + 20)
    # nothing was lost or rejected: the run is the in-process simulation's, to 1e-9
    assert_equals_simulation(team)
    run = load_run(team.bag)
    d1 = _final_diagnostics(run, 1)
    assert (
        int(d1['resumed_from']) == resumed and int(d1['history_skipped']) > 0
    )  # the leader's older history
    for i in (2, 3):
        d = _final_diagnostics(run, i)
        assert all(int(v) == 0 for k, v in d.items() if k.startswith('rejected_')), d
        assert int(d['held_inputs']) == 0


@pytest.mark.realtime
def test_realtime_neighbours_report_a_killed_follower_stale_and_the_team_tracks_again(tmp_path):
    from multiagent_ptc.nodes.common import state_topic
    from multiagent_ptc.nodes.graph_probe import GraphProbe
    from multiagent_ptc.recorded_run import load_run

    # 250 Hz (five processes at 1 kHz overrun this machine) and a slow leader: the restarted
    # follower's arm stood still for the seconds its process was down (a restart waits for DDS to
    # match it: 1-8 s, longer on a loaded machine), and at 250 Hz the law diverges for a large
    # share of initial errors above ~0.5 rad (README, Reliability); this leader moves < 0.5 rad in
    # any 10 s. The horizon only bounds the wait: the team is stopped once the restarted follower
    # has stepped TRACK seconds after it resumed, however long its start took
    TRACK = 8.0
    path = short_scenario(
        tmp_path,
        300.0,
        simulation={'dt': 0.004, 'torque_limit': 300.0},
        leader={'amplitude': [0.25, 0.25], 'frequency': [0.05, 0.05]},
    )
    ckpt = tmp_path / 'checkpoints'
    ckpt.mkdir()
    team = Team(
        path,
        str(tmp_path),
        mode='realtime',
        params={'checkpoint_dir': str(ckpt), 'resume': 'true', 'stale_after': 0.3, **NOT_TIMED},
    )
    # the leader's start barrier, then 3 s into the run: every follower published t >= 3 s
    t_kill = 3.0
    team.start_stepping(sim_time=t_kill)
    team.procs['follower_1'].kill()
    time.sleep(1.0)
    team.start_node('follower_1_restarted', 'follower', {'agent_id': 1})
    restarted = team.procs['follower_1_restarted']
    got = wait_until(
        lambda: re.search(r'resuming at step (\d+)', team.log('follower_1_restarted')),
        240,
        # every node's log: a restart that never matched a peer is about that peer too
        lambda: None
        if restarted.poll() is None
        else team.logs(codes={'follower_1_restarted': restarted.poll()}),
    )
    probe = GraphProbe(team.domain)
    try:  # it has stepped TRACK seconds since it resumed
        probe.wait_for_stamp(
            state_topic(1), int(got[1]) * team.sc.simulation.dt + TRACK, timeout=240
        )
    finally:
        probe.close()
    codes = team.stop()
    assert codes.pop('follower_1') == -9
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    for i in (2, 3):  # follower_1's out-neighbours: stale, then back
        log = team.log(f'follower_{i}')
        assert 'follower_1 is stale' in log and 'follower_1 is back' in log, log[-2000:]
    run = load_run(team.bag)
    for i in (2, 3):
        assert int(_final_diagnostics(run, i)['stale_events']) >= 1
        assert _final_diagnostics(run, i)['stale_inputs'] == ''  # back at the end
    d1 = _final_diagnostics(run, 1)
    back = int(d1['resumed_from']) * team.sc.simulation.dt
    assert t_kill < back < team.sc.simulation.horizon - 3.0, (
        t_kill,
        back,
    )  # resumed at the wall-clock step, mid-run
    # the gap: follower_1 published nothing while it was down
    k_states = np.flatnonzero(np.isfinite(run.q[:, 0, 0]))
    assert np.diff(k_states).max() * team.sc.simulation.dt > 0.5
    # and the team tracks again: the median error of the last second recorded (the team was
    # stopped) is within the tolerance band
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)
    end = run.times[k_states[-1]]
    last = (run.times >= end - 1.0) & (run.times <= end)
    assert (np.nanmedian(err[last], axis=0) < 2 * team.sc.metrics.nu).all(), np.nanmedian(
        err[last], axis=0
    )


def test_a_follower_resuming_from_a_checkpoint_of_another_run_fails_with_one_line_and_exit_2(
    tmp_path,
):
    import subprocess
    import sys

    from conftest import child_env, REPO

    path = short_scenario(tmp_path, 1.0)
    ckpt = tmp_path / 'checkpoints'
    ckpt.mkdir()
    (ckpt / 'follower_1.ckpt').write_bytes(b'not a checkpoint')
    base = [
        sys.executable,
        '-m',
        'multiagent_ptc.nodes.follower',
        '--ros-args',
        '-p',
        f'scenario:={path}',
        '-p',
        'agent_id:=1',
        '-p',
        f'checkpoint_dir:={ckpt}',
    ]
    for extra, needle in (
        (['-p', 'resume:=true'], 'checkpoint'),
        (['-p', 'checkpoint_every:=51'], 'checkpoint_every'),
    ):
        res = subprocess.run(
            base + extra,
            cwd=REPO,
            env=child_env(ROS_DOMAIN_ID=231),
            capture_output=True,
            text=True,
            timeout=60,
        )
        lines = [ln for ln in res.stderr.splitlines() if ln.strip() and '[INFO]' not in ln]
        assert res.returncode == 2 and len(lines) == 1 and needle in lines[0], res.stderr
