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

"""Several followers in one process (nodes/host.py): the same graph, the same run."""

from __future__ import annotations

import subprocess
import sys

from conftest import child_env, NOT_TIMED, REPO
from launching import (
    assert_equals_simulation,
    assert_follower_topics_are_the_graph,
    Team,
    team_graphs,
)
import numpy as np
import pytest
from test_launch import short_scenario


@pytest.mark.slow
@pytest.mark.parametrize('hosts', [[[1, 2, 3]], [[2], [3, 1]]], ids=['one host', 'two hosts'])
def test_hosted_followers_have_the_graph_edges_and_the_run_equals_the_simulation(tmp_path, hosts):
    path = short_scenario(tmp_path, 5.0)
    team = Team(path, str(tmp_path), hosts=hosts)

    graph = team.start_ready(lambda probe: team_graphs(probe, team)[0])
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    assert len([n for n in codes if n.startswith('host_')]) == len(
        hosts
    )  # no follower process of its own
    assert_follower_topics_are_the_graph(
        team, graph
    )  # each hosted follower is its own node, its own topics
    assert_equals_simulation(team)


@pytest.mark.realtime
@pytest.mark.slow
def test_a_realtime_host_tracks_the_leader(tmp_path):
    from multiagent_ptc.recorded_run import load_run

    path = short_scenario(tmp_path, 3.0, simulation={'dt': 0.004, 'torque_limit': 300.0})
    team = Team(
        path,
        str(tmp_path),
        mode='realtime',
        hosts=[[1, 2, 3]],
        params=NOT_TIMED,
    )  # the leader's start barrier: every follower ready, then the start
    team.start()
    codes = team.wait(timeout=120)
    assert codes == dict.fromkeys(codes, 0), team.failures(codes)
    run = load_run(team.bag)
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)
    last = run.times >= run.times[-1] - 1.0
    assert (np.nanmedian(err[last], axis=0) < 2 * team.sc.metrics.nu).all(), np.nanmedian(
        err[last], axis=0
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    'agents, needle', [(None, 'agents'), ('1-4', '1..3'), ('x', 'follower numbers')]
)
def test_a_bad_agent_list_fails_with_one_line_and_exit_2(tmp_path, agents, needle):
    path = short_scenario(tmp_path, 1.0)
    extra = [] if agents is None else ['-p', f'agents:={agents}']
    res = subprocess.run(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.nodes.host',
            '--ros-args',
            '-p',
            f'scenario:={path}',
            *extra,
        ],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=231),
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert (
        res.returncode == 2
        and len(lines) == 1
        and needle in lines[0]
        and 'Traceback' not in res.stderr
    ), res.stderr


def test_parse_agents():
    from multiagent_ptc.nodes.host import parse_agents

    assert parse_agents('all', 4) == [1, 2, 3, 4]
    assert parse_agents('3,1-2', 4) == [3, 1, 2]
    assert parse_agents('[2, 2, 4]', 4) == [2, 4]
    assert parse_agents([1, 3], 4) == [1, 3]
